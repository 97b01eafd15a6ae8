"""Self-checks for the numpy reference in _oracle.py."""
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from _oracle import (FACES, VTK_HEXAHEDRON, VTK_PYRAMID, VTK_TETRA, VTK_WEDGE,  # noqa: E402
                     cell_triangles, forward_map, interpolate_in_cell, linear_field,
                     locate_samples, split_quad, surface_triangles, winding_number)

UNIT = {
    VTK_TETRA: [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)],
    VTK_HEXAHEDRON: [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
                     (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
    VTK_WEDGE: [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (0, 1, 1)],
    VTK_PYRAMID: [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0.5, 0.5, 1)],
}
TYPES = list(UNIT)


def exact_inside(ctype, x):
    """Analytic containment for the unit cells above."""
    x, y, z = x
    if ctype == VTK_TETRA:
        return x > 0 and y > 0 and z > 0 and x + y + z < 1
    if ctype == VTK_HEXAHEDRON:
        return 0 < x < 1 and 0 < y < 1 and 0 < z < 1
    if ctype == VTK_WEDGE:
        return x > 0 and y > 0 and x + y < 1 and 0 < z < 1
    half = 0.5 * (1 - z)
    return 0 < z < 1 and abs(x - 0.5) < half and abs(y - 0.5) < half


def random_pcoords(ctype, rng, n, margin=0.02):
    """Parametric points strictly inside the reference cell."""
    out = []
    while len(out) < n:
        r, s, t = rng.uniform(margin, 1 - margin, 3)
        if ctype == VTK_TETRA and r + s + t > 1 - margin:
            continue
        if ctype == VTK_WEDGE and r + s > 1 - margin:
            continue
        if ctype == VTK_PYRAMID and t > 1 - margin:
            continue
        out.append((r, s, t))
    return np.array(out)


def single_cell(ctype, pts):
    n = len(pts)
    return (np.asarray(pts, float), np.arange(n), np.array([0, n]),
            np.array([ctype], np.uint8))


def random_affine(rng, mirror):
    while True:
        A = rng.normal(size=(3, 3)) + 2 * np.eye(3)
        if mirror:
            A = A @ np.diag([-1.0, 1.0, 1.0])
        if abs(np.linalg.det(A)) > 0.5 and (np.linalg.det(A) < 0) == mirror:
            return A, rng.normal(size=3)


@pytest.mark.parametrize("ctype", TYPES)
def test_face_tables_are_closed_and_oriented(ctype):
    # every directed edge must appear exactly once, and its reverse exactly once
    edges = []
    for f in FACES[ctype]:
        edges += [(f[i], f[(i + 1) % len(f)]) for i in range(len(f))]
    assert len(set(edges)) == len(edges)
    assert set(edges) == {(b, a) for a, b in edges}
    tris = cell_triangles(ctype, np.array(UNIT[ctype], float))
    assert abs(winding_number(tris, tris.mean(axis=(0, 1)))) == pytest.approx(1.0)


@pytest.mark.parametrize("ctype", TYPES)
def test_unit_cell_inside_outside(ctype):
    rng = np.random.default_rng(10 + ctype)
    known_in = {VTK_TETRA: [(0.1, 0.1, 0.1)], VTK_HEXAHEDRON: [(0.5, 0.5, 0.5)],
                VTK_WEDGE: [(0.2, 0.2, 0.5)], VTK_PYRAMID: [(0.5, 0.5, 0.5), (0.5, 0.5, 0.99)]}
    known_out = {VTK_TETRA: [(0.4, 0.4, 0.4), (-0.1, 0.1, 0.1)],
                 VTK_HEXAHEDRON: [(1.1, 0.5, 0.5), (0.5, 0.5, -0.01)],
                 VTK_WEDGE: [(0.6, 0.6, 0.5), (0.2, 0.2, 1.01)],
                 VTK_PYRAMID: [(0.1, 0.1, 0.8), (0.5, 0.5, 1.01)]}
    owner, _ = locate_samples(*single_cell(ctype, UNIT[ctype]), known_in[ctype] + known_out[ctype])
    assert list(owner) == [0] * len(known_in[ctype]) + [-1] * len(known_out[ctype])

    samples = rng.uniform(-0.2, 1.2, size=(400, 3))
    owner, _ = locate_samples(*single_cell(ctype, UNIT[ctype]), samples)
    expected = [0 if exact_inside(ctype, x) else -1 for x in samples]
    assert (owner == -3).sum() == 0
    assert list(owner) == expected
    assert 0 < sum(e == 0 for e in expected) < len(samples)


@pytest.mark.parametrize("ctype", TYPES)
def test_node_values_reproduced_at_nodes(ctype):
    rng = np.random.default_rng(20 + ctype)
    pts = np.array(UNIT[ctype], float) + rng.uniform(-0.1, 0.1, (len(UNIT[ctype]), 3))
    vals = rng.normal(size=len(pts))
    for k in range(len(pts)):
        assert interpolate_in_cell(ctype, pts, vals, pts[k]) == pytest.approx(vals[k], abs=1e-10)


@pytest.mark.parametrize("ctype", TYPES)
@pytest.mark.parametrize("kind", ["unit", "affine", "mirror", "perturbed"])
def test_linear_field_reproduced(ctype, kind):
    rng = np.random.default_rng(100 * ctype + len(kind))
    pts = np.array(UNIT[ctype], float)
    if kind in ("affine", "mirror"):
        A, c = random_affine(rng, mirror=(kind == "mirror"))
        pts = pts @ A.T + c
    elif kind == "perturbed":
        pts = pts + rng.uniform(-0.12, 0.12, pts.shape)
    b = rng.normal(size=3)
    a = rng.normal()
    vals = linear_field(pts, a, b)
    samples = np.array([forward_map(ctype, pts, p) for p in random_pcoords(ctype, rng, 40)])
    for x in samples:
        assert interpolate_in_cell(ctype, pts, vals, x) == pytest.approx(
            linear_field(x, a, b), abs=1e-10)
    if kind != "perturbed":  # planar faces: parametric interior == geometric interior
        owner, values = locate_samples(*single_cell(ctype, pts), samples, point_values=vals)
        assert np.all(owner == 0)
        np.testing.assert_allclose(values, linear_field(samples, a, b), atol=1e-10)


def test_cell_values_constant_and_outside_nan():
    owner, values = locate_samples(*single_cell(VTK_HEXAHEDRON, UNIT[VTK_HEXAHEDRON]),
                                   [(0.5, 0.5, 0.5), (2, 2, 2)], cell_values=[7.5])
    assert list(owner) == [0, -1]
    assert values[0] == 7.5 and np.isnan(values[1])


def test_overlap_boundary_and_degenerate():
    tet = np.array(UNIT[VTK_TETRA], float)
    pts = np.vstack([tet, tet])
    conn, offs = np.arange(8), np.array([0, 4, 8])
    types = np.array([VTK_TETRA] * 2, np.uint8)
    owner, _ = locate_samples(pts, conn, offs, types, [(0.1, 0.1, 0.1), (0.2, 0.2, 0.0)])
    assert list(owner) == [-2, -3]
    flat = np.array(UNIT[VTK_HEXAHEDRON], float) * (1, 1, 0)
    owner, _ = locate_samples(*single_cell(VTK_HEXAHEDRON, flat), [(0.5, 0.5, 0.0)])
    assert list(owner) == [-1]


def two_hexes(rng):
    grid = np.array([(x, y, z) for z in (0, 1) for y in (0, 1) for x in (0, 1, 2)], float)
    grid += rng.uniform(-0.15, 0.15, grid.shape)
    gid = lambda x, y, z: x + 3 * y + 6 * z  # noqa: E731
    cells = [[gid(x0 + int(dx), int(dy), int(dz)) for (dx, dy, dz) in UNIT[VTK_HEXAHEDRON]]
             for x0 in (0, 1)]
    return grid, np.array(cells)


def test_two_hexes_sharing_a_face():
    rng = np.random.default_rng(7)
    grid, cells = two_hexes(rng)
    shared = set(cells[0]) & set(cells[1])
    assert len(shared) == 4
    # the union's surface: all cell faces except the shared one
    outer = [tuple(c[list(f)]) for c in cells for f in FACES[VTK_HEXAHEDRON]
             if set(c[list(f)]) != shared]
    assert len(outer) == 10
    union = surface_triangles(outer, grid)

    samples = rng.uniform(grid.min(axis=0) - 0.05, grid.max(axis=0) + 0.05, size=(600, 3))
    # add points close to the (non-planar) shared face
    face_pts = grid[sorted(shared)]
    w = rng.dirichlet(np.ones(4), size=200)
    samples = np.vstack([samples, w @ face_pts + rng.normal(scale=0.02, size=(200, 3))])
    owner, _ = locate_samples(grid, cells.ravel(), np.array([0, 8, 16]),
                              np.array([VTK_HEXAHEDRON] * 2, np.uint8), samples)
    assert not np.any(owner == -2)
    keep = owner != -3
    in_union = np.array([abs(winding_number(union, x)) > 0.5 for x in samples])
    assert np.array_equal(owner[keep] >= 0, in_union[keep])
    assert (owner == 0).sum() > 50 and (owner == 1).sum() > 50


def test_split_quad_lexicographic_rule():
    # smallest vertex decided by x, then y, then z
    coords = np.array([(1, 0, 0), (0, 5, 5), (1, 1, 0), (2, 0, 0)], float)
    assert split_quad((0, 1, 2, 3), coords) == [(0, 1, 3), (1, 2, 3)]  # node 1 smallest
    coords = np.array([(0, 1, 0), (0, 1, 1), (0, 0, 9), (1, 0, 0)], float)
    assert split_quad((0, 1, 2, 3), coords) == [(0, 1, 2), (0, 2, 3)]  # node 2 (y ties x)
    coords = np.array([(0, 0, 1), (0, 0, 0), (1, 0, 0), (1, 1, 1)], float)
    assert split_quad((0, 1, 2, 3), coords) == [(0, 1, 3), (1, 2, 3)]  # node 1 (z decides)


@pytest.mark.parametrize("mirror,expected", [(False, 0), (True, -1)])
def test_non_planar_face_follows_lexicographic_split(mirror, expected):
    # Unit cube with node 6 lifted: the top face (4,5,6,7) is non-planar.
    # Split along 4-6 (ridge, z = 1.2 at the centre): centre point at z=1.1 inside.
    # Split along 5-7 (valley, z = 1.0 at the centre): that point is outside.
    pts = np.array(UNIT[VTK_HEXAHEDRON], float)
    pts[6] = (1, 1, 1.4)
    x = np.array([0.5, 0.5, 1.1])
    if mirror:  # x -> -x makes node 5 the lexicographically smallest top vertex
        pts[:, 0] *= -1
        x[0] *= -1
    top = (4, 5, 6, 7)
    smallest = min(top, key=lambda i: tuple(pts[i]))
    assert smallest == (5 if mirror else 4)
    owner, _ = locate_samples(*single_cell(VTK_HEXAHEDRON, pts), [x])
    assert list(owner) == [expected]
    # and the point really sits between the two possible splits
    other = [f for f in FACES[VTK_HEXAHEDRON] if f != top]
    ridge = surface_triangles(other, pts).tolist() + [pts[[4, 5, 6]], pts[[4, 6, 7]]]
    valley = surface_triangles(other, pts).tolist() + [pts[[4, 5, 7]], pts[[5, 6, 7]]]
    assert abs(winding_number(np.array(ridge), x)) > 0.5
    assert abs(winding_number(np.array(valley), x)) < 0.5
