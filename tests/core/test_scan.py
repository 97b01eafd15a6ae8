"""The slice-and-scan rules of the rasterizer against a plain Python restatement.

The reference below restates DESIGN "Which element writes a sample" point by point:
slices at integer depths with the half-open rule (a vertex at the plane counts as
below), edge crossings from lexicographically ordered endpoints, and a per-point
top-left test. The core computes row spans analytically and settles their ends
exactly, so it must give the very same set, ties included.
"""

import numpy as np
import pytest

from hybridvr import _core


def _crossing(p, q, level):
    a, b = (p, q) if tuple(p) < tuple(q) else (q, p)
    t = (level - a[2]) / (b[2] - a[2])
    return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))


def _slice(v, level):
    below = [i for i in range(4) if v[i][2] <= level]
    above = [i for i in range(4) if v[i][2] > level]
    if not below or not above:
        return []
    if len(below) == 1 or len(above) == 1:
        lone, others = (below[0], above) if len(below) == 1 else (above[0], below)
        return [_crossing(v[lone], v[o], level) for o in others]
    (b0, b1), (a0, a1) = below, above
    return [_crossing(v[b0], v[a0], level), _crossing(v[b0], v[a1], level),
            _crossing(v[b1], v[a1], level), _crossing(v[b1], v[a0], level)]


def _owned_points(poly):
    n = len(poly)
    area2 = sum(poly[i][0] * poly[(i + 1) % n][1] - poly[(i + 1) % n][0] * poly[i][1] for i in range(n))
    if area2 == 0:
        return []
    orientation = 1.0 if area2 > 0 else -1.0
    edges = []
    for i in range(n):
        p, q = poly[i], poly[(i + 1) % n]
        a, b = (p, q) if p < q else (q, p)
        dx, dy = b[0] - a[0], b[1] - a[1]
        sign = orientation if p < q else -orientation
        nudge = -dy if dy != 0 else dx  # the point nudged by (+eps, +eps^2)
        edges.append((a, dx, dy, sign, (dx == 0 and dy == 0) or sign * nudge > 0))
    xs, ys = [p[0] for p in poly], [p[1] for p in poly]
    owned = []
    for y in range(int(np.ceil(min(ys))), int(np.floor(max(ys))) + 1):
        for x in range(int(np.ceil(min(xs))), int(np.floor(max(xs))) + 1):
            if all((e > 0 or (e == 0 and tie)) for e, tie in
                   ((sign * (dx * (y - a[1]) - dy * (x - a[0])), tie) for a, dx, dy, sign, tie in edges)):
                owned.append((x, y))
    return owned


def reference_screen_tet(v):
    v = [tuple(map(float, p)) for p in v]
    zs = [p[2] for p in v]
    out = []
    for d in range(int(np.ceil(min(zs))) - 1, int(np.floor(max(zs))) + 2):
        poly = _slice(v, float(d))
        out += [(x, y, d) for x, y in _owned_points(poly)] if poly else []
    return sorted(out)


def core_screen_tet(v):
    return sorted(map(tuple, _core.rasterize_screen_tet(np.asarray(v, dtype=np.float64)).tolist()))


def test_paper_worked_example():
    tet = [(8.5, 6.5, 4.2), (12.5, 6.5, 4.2), (10.5, 11.1, 4.2), (10.5, 7.5, 6.8)]
    assert core_screen_tet(tet) == sorted([(10, 7, 5), (11, 7, 5), (10, 8, 5), (11, 8, 5)])


@pytest.mark.parametrize("kind", ["random", "half_integer", "nearly_horizontal"])
def test_core_scan_matches_the_reference_rule(kind):
    rng = np.random.default_rng({"random": 1, "half_integer": 2, "nearly_horizontal": 3}[kind])
    for _ in range(300):
        v = rng.uniform(0, 12, size=(4, 3))
        if kind == "half_integer":  # vertices and edges through lattice points: every tie rule
            v = np.round(v * 2) / 2
        if kind == "nearly_horizontal":
            v[1, 1] = v[0, 1] + 1e-15
        assert core_screen_tet(v) == reference_screen_tet(v), v.tolist()


def test_tets_sharing_a_face_claim_each_point_once():
    rng = np.random.default_rng(4)
    for _ in range(200):
        a, b, c = np.round(rng.uniform(0, 10, size=(3, 3)) * 2) / 2
        apex_above = (a + b + c) / 3 + rng.uniform(0.5, 3) * np.cross(b - a, c - a)
        apex_below = (a + b + c) / 3 - rng.uniform(0.5, 3) * np.cross(b - a, c - a)
        first = set(core_screen_tet([a, b, c, apex_above]))
        second = set(core_screen_tet([a, b, c, apex_below]))
        assert not first & second
