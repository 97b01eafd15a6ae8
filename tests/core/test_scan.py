"""The ownership rule of the rasterizer against an exact restatement.

DESIGN "Which element writes a sample": a sample belongs to a tetrahedron when it is
strictly inside every face plane; a sample exactly on a face belongs to the side a
point nudged by (+eps, +eps^2, +eps^3) in screen (X, Y, D) falls into (the top-left
rule in a slice, the far side in depth). The reference evaluates that rule in exact
rational arithmetic; the core estimates crossings along each column and settles the
samples near them with the floating-point test, which for the coordinates used here
(multiples of 1/2 up to 12) is exact as well, so the sets must be equal, ties included.
"""

from fractions import Fraction

import numpy as np
import pytest

from hybridvr import _core

FACES = [(1, 2, 3, 0), (0, 2, 3, 1), (0, 1, 3, 2), (0, 1, 2, 3)]  # three corners and the opposite one


def _orient(a, b, c, p):
    u, v, w = ([q[i] - a[i] for i in range(3)] for q in (b, c, p))
    return u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) + u[2] * (v[0] * w[1] - v[1] * w[0])


def _owns(tet, p):
    for i, j, k, opposite in FACES:
        a, b, c = sorted([tet[i], tet[j], tet[k]])
        inward = _orient(a, b, c, tet[opposite])
        if inward == 0:
            return False  # a flat tetrahedron owns nothing
        e = _orient(a, b, c, p) * (1 if inward > 0 else -1)
        if e < 0:
            return False
        if e == 0:  # on the face: where does p + (eps, eps^2, eps^3) go?
            u = [b[t] - a[t] for t in range(3)]
            w = [c[t] - a[t] for t in range(3)]
            normal = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]]
            nudge = next((n for n in normal if n != 0), 0)
            if not nudge * (1 if inward > 0 else -1) > 0:
                return False
    return True


def reference_screen_tet(vertices):
    tet = [[Fraction(float(x)) for x in p] for p in vertices]
    v = np.asarray(vertices, dtype=np.float64)
    lo, hi = np.ceil(v.min(axis=0)).astype(int), np.floor(v.max(axis=0)).astype(int)
    return sorted((x, y, d) for x in range(lo[0], hi[0] + 1) for y in range(lo[1], hi[1] + 1)
                  for d in range(lo[2], hi[2] + 1) if _owns(tet, [Fraction(x), Fraction(y), Fraction(d)]))


def core_screen_tet(vertices):
    return sorted(map(tuple, _core.rasterize_screen_tet(np.asarray(vertices, dtype=np.float64)).tolist()))


def test_paper_worked_example():
    tet = [(8.5, 6.5, 4.2), (12.5, 6.5, 4.2), (10.5, 11.1, 4.2), (10.5, 7.5, 6.8)]
    assert core_screen_tet(tet) == sorted([(10, 7, 5), (11, 7, 5), (10, 8, 5), (11, 8, 5)])


@pytest.mark.parametrize("kind", ["half_integer", "integer", "random"])
def test_core_matches_the_exact_rule(kind):
    rng = np.random.default_rng({"half_integer": 2, "integer": 3, "random": 1}[kind])
    for _ in range(80):
        v = rng.uniform(0, 8, size=(4, 3))
        if kind == "half_integer":  # faces, edges and corners through lattice points: every tie
            v = np.round(v * 2) / 2
        elif kind == "integer":
            v = np.round(v)
        assert core_screen_tet(v) == reference_screen_tet(v), v.tolist()


def test_tets_sharing_a_face_claim_each_point_once():
    rng = np.random.default_rng(4)
    for _ in range(60):
        a, b, c = np.round(rng.uniform(0, 8, size=(3, 3)) * 2) / 2
        normal = np.cross(b - a, c - a)
        if not normal.any():
            continue
        step = normal / np.linalg.norm(normal) * rng.uniform(1, 3)
        apex_above = np.round(((a + b + c) / 3 + step) * 2) / 2
        apex_below = np.round(((a + b + c) / 3 - step) * 2) / 2
        first = set(core_screen_tet([a, b, c, apex_above]))
        second = set(core_screen_tet([a, b, c, apex_below]))
        assert not first & second
        union = set(reference_screen_tet([a, b, c, apex_above])) | set(reference_screen_tet([a, b, c, apex_below]))
        assert first | second == union
