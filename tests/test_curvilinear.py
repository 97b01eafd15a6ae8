"""Tests of hybridvr.curvilinear.CurvilinearGrid: validation, the hexahedra it becomes,
orientation (left-handed grids), slabs, and rendering of inverted and collapsed cells
against the oracle (tests/_oracle.py through the helpers of tests/test_rasterize.py)."""

import itertools
import os
import sys

import numpy as np
import pytest

import hybridvr
from hybridvr import Camera, TransferFunction
from hybridvr.curvilinear import CurvilinearGrid
from hybridvr.demo import demo_curvilinear, tet_volumes
from hybridvr.errors import FieldError, InvalidMeshError

sys.path.insert(0, os.path.dirname(__file__))
import _fixtures as fx  # noqa: E402
from test_rasterize import camera_for, check_mesh_against_oracle, render_every_path, total_overlaps  # noqa: E402
from test_render import psnr  # noqa: E402

# Each hexahedron corner with its three edge neighbours, positive for a right-handed cell.
CORNER_TETS = np.array([(0, 1, 3, 4), (1, 2, 0, 5), (2, 3, 1, 6), (3, 0, 2, 7),
                        (4, 7, 5, 0), (5, 4, 6, 1), (6, 5, 7, 2), (7, 6, 4, 3)])


def lattice(dims, spacing=1.0):
    """(ni, nj, nk, 3) points at (i, j, k) * spacing: a right-handed regular grid."""
    return np.stack(np.meshgrid(*[np.arange(float(d)) for d in dims], indexing="ij"), axis=-1) * spacing


def warped_grid(dims=(5, 4, 6), amplitude=0.12):
    """A smoothly warped grid of [-1, 1]^3 (right-handed, no cell folded) with a smooth
    point field "f" and a cell field "c"."""
    u = np.stack(np.meshgrid(*[np.linspace(-1.0, 1.0, d) for d in dims], indexing="ij"), axis=-1)
    x, y, z = u[..., 0], u[..., 1], u[..., 2]
    points = u + amplitude * np.stack([np.sin(np.pi * y) * np.cos(0.5 * np.pi * z),
                                       np.sin(np.pi * z) * np.cos(0.5 * np.pi * x),
                                       np.sin(np.pi * x) * np.cos(0.5 * np.pi * y)], axis=-1)
    f = np.sin(2.0 * points[..., 0]) + points[..., 1] * points[..., 2] + 0.5 * points[..., 2]
    c = np.arange(np.prod([d - 1 for d in dims]), dtype=np.float64).reshape([d - 1 for d in dims])
    return CurvilinearGrid(points, point_data={"f": f}, cell_data={"c": c})


def reversed_grid(grid, axis):
    """The same solid and fields with one index axis reversed: every cell inverted."""
    dims = grid.dims
    cells = tuple(d - 1 for d in dims)
    point_data = {k: np.flip(v.reshape(dims + v.shape[1:]), axis) for k, v in grid.point_data.items()}
    cell_data = {k: np.flip(v.reshape(cells + v.shape[1:]), axis) for k, v in grid.cell_data.items()}
    return CurvilinearGrid(np.flip(grid.points, axis), point_data, cell_data)


def corner_volumes(grid):
    mesh = grid.to_unstructured()
    hexes = mesh.connectivity.reshape(-1, 8)
    return tet_volumes(mesh.points, hexes[:, CORNER_TETS].reshape(-1, 4)).reshape(-1, 8)


# --- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(3, 3, 3), (3, 3, 3, 2), (27, 3), (1, 3, 3, 3), (3, 3, 1, 3), (2, 2, 2, 2, 3)])
def test_points_wrong_shape(shape):
    shown = str(shape).replace("(", r"\(").replace(")", r"\)")
    with pytest.raises(InvalidMeshError, match=rf"^points: shape {shown}, expected \(ni, nj, nk, 3\) with "
                                                r"ni, nj, nk >= 2$") as info:
        CurvilinearGrid(np.zeros(shape))
    assert info.value.array == "points"


@pytest.mark.parametrize("bad, shown", [(np.nan, "nan"), (np.inf, "inf"), (-np.inf, "-inf")])
def test_points_not_finite(bad, shown):
    points = lattice((3, 3, 3))
    points[1, 2, 0, 1] = bad
    points[2, 0, 0, 0] = np.nan
    with pytest.raises(InvalidMeshError, match=rf"^points\[1, 2, 0, 1\] = {shown}, expected a finite coordinate$") as info:
        CurvilinearGrid(points)
    assert (info.value.array, info.value.index) == ("points", (1, 2, 0, 1))


def test_points_not_numeric():
    with pytest.raises(InvalidMeshError, match=r"^points: dtype complex128 is complex"):
        CurvilinearGrid(lattice((2, 2, 2)) + 0j)


@pytest.mark.parametrize("kind, shape, message", [
    ("point", (3, 4, 4), r"\(3, 4, 4\), expected \(3, 4, 5\) or \(3, 4, 5, k\), or flat \(60,\) or \(60, k\): "
                         r"one value per point$"),
    ("point", (59,), r"\(59,\), expected \(3, 4, 5\)"),
    ("point", (3, 4, 5, 2, 1), r"\(3, 4, 5, 2, 1\), expected"),
    ("cell", (3, 4, 5), r"\(3, 4, 5\), expected \(2, 3, 4\) or \(2, 3, 4, k\), or flat \(24,\) or \(24, k\): "
                        r"one value per cell$"),
    ("cell", (60,), r"\(60,\), expected \(2, 3, 4\)"),
])
def test_field_wrong_shape(kind, shape, message):
    with pytest.raises(InvalidMeshError, match=rf"^{kind}_data\['f'\]: shape {message}") as info:
        CurvilinearGrid(lattice((3, 4, 5)), **{f"{kind}_data": {"f": np.zeros(shape)}})
    assert info.value.array == f"{kind}_data['f']"
    with pytest.raises(InvalidMeshError, match=rf"^{kind}_data: expected a dict of name -> array, got list$"):
        CurvilinearGrid(lattice((3, 4, 5)), **{f"{kind}_data": [np.zeros(shape)]})


def test_fields_on_the_grid_or_flat():
    rng = np.random.default_rng(2)
    dims = (3, 4, 5)
    s, v = rng.normal(size=dims), rng.normal(size=dims + (3,))
    c = rng.normal(size=(2, 3, 4))
    grid = CurvilinearGrid(lattice(dims), point_data={"s": s, "v": v, "i": np.arange(60)},
                           cell_data={"c": c, "flat": c.ravel().astype(np.float32)})
    np.testing.assert_array_equal(grid.point_data["s"], s.ravel())
    np.testing.assert_array_equal(grid.point_data["v"], v.reshape(60, 3))
    assert grid.point_data["i"].dtype == np.float64
    np.testing.assert_array_equal(grid.cell_data["c"], c.ravel())
    np.testing.assert_array_equal(grid.cell_data["flat"], c.ravel().astype(np.float32))
    assert grid.cell_data["flat"].dtype == np.float32
    # Flat node index (i * nj + j) * nk + k holds the value at (i, j, k).
    assert grid.point_data["s"][(2 * 4 + 1) * 5 + 3] == s[2, 1, 3]
    assert (grid.field().name, grid.field().per_node) == ("s", True)
    np.testing.assert_allclose(grid.field("v").values, np.linalg.norm(v.reshape(60, 3), axis=1), rtol=1e-15)
    assert not grid.field("c").per_node
    with pytest.raises(FieldError, match=r"^field 'x' not found; the data has 's', 'v', 'i', 'c', 'flat'$"):
        grid.field("x")
    with pytest.raises(FieldError, match=r"^the data has no point or cell field to render$"):
        CurvilinearGrid(lattice(dims)).field()


def test_properties():
    grid = CurvilinearGrid(lattice((3, 4, 5), 0.5).astype(np.float32))
    assert grid.dims == (3, 4, 5) and grid.num_points == 60 and grid.num_cells == 24
    assert grid.bounds == (0.0, 1.0, 0.0, 1.5, 0.0, 2.0)
    assert grid.points.dtype == np.float64 and grid.points.shape == (3, 4, 5, 3) and grid.points.flags.c_contiguous
    assert repr(warped_grid()) == "CurvilinearGrid(5 x 4 x 6 points, 60 cells, fields=['f', 'c'])"


# --- hexahedra -------------------------------------------------------------------------------


def test_to_unstructured_3x3x3_connectivity():
    grid = CurvilinearGrid(lattice((3, 3, 3)), point_data={"p": np.arange(27.0)}, cell_data={"c": np.arange(8.0)})
    mesh = grid.to_unstructured()
    assert isinstance(mesh, hybridvr.UnstructuredMesh)
    assert mesh.num_cells == 8 and mesh.num_points == 27 and set(mesh.cell_types.tolist()) == {12}
    hexes = mesh.connectivity.reshape(8, 8)
    # Cell (1, 0, 1) is cell 5 in C order; node (i, j, k) is (i * 3 + j) * 3 + k.
    assert hexes[5].tolist() == [10, 19, 22, 13, 11, 20, 23, 14]
    np.testing.assert_array_equal(mesh.points, lattice((3, 3, 3)).reshape(-1, 3))
    np.testing.assert_array_equal(mesh.point_data["p"], np.arange(27.0))
    np.testing.assert_array_equal(mesh.cell_data["c"], np.arange(8.0))


def test_to_unstructured_matches_a_loop_reference():
    dims = (3, 4, 2)
    grid = CurvilinearGrid(lattice(dims))
    ni, nj, nk = dims
    node = {(i, j, k): (i * nj + j) * nk + k for i, j, k in itertools.product(range(ni), range(nj), range(nk))}
    want = [[node[(i + a, j + b, k + c)] for a, b, c in fx.HEX_CORNERS.tolist()]
            for i, j, k in itertools.product(range(ni - 1), range(nj - 1), range(nk - 1))]
    assert grid.hexahedra().tolist() == want
    assert grid.to_unstructured().connectivity.tolist() == sum(want, [])


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_orientation(axis):
    right = warped_grid()
    assert (corner_volumes(right) > 0).all()
    left = reversed_grid(right, axis)
    assert (corner_volumes(left) < 0).all()
    # Same solid: the same total volume.
    assert corner_volumes(left).sum() == pytest.approx(-corner_volumes(right).sum(), rel=1e-12)


def test_demo_grid_is_left_handed_and_collapses_onto_the_axis():
    grid = demo_curvilinear((5, 9, 4))
    v = corner_volumes(grid).reshape(grid.dims[0] - 1, -1, 8)
    scale = np.abs(v).max()
    assert (v[1:] < 0).all()  # away from the axis every corner is inverted
    # Cells on the axis: corners 0, 3, 4, 7 are collapsed (zero), the others inverted.
    np.testing.assert_allclose(v[0][:, [0, 3, 4, 7]], 0.0, atol=1e-12 * scale)
    assert (v[0][:, [1, 2, 5, 6]] < 0).all()


# --- split -----------------------------------------------------------------------------------


def cell_coordinates(piece):
    mesh = piece.to_unstructured() if isinstance(piece, CurvilinearGrid) else piece
    return mesh.points[mesh.connectivity.reshape(-1, 8)]


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 60])
def test_split_concatenates_to_the_grid(n):
    grid = warped_grid()  # 4 cell layers along axis 0, 60 cells
    pieces = grid.split(n)
    assert len(pieces) == n
    whole = grid.to_unstructured()
    if n <= 4:
        assert all(isinstance(p, CurvilinearGrid) for p in pieces)
        layers = np.diff(np.linspace(0, 4, n + 1).astype(int))
        assert [p.dims for p in pieces] == [(k + 1, 4, 6) for k in layers]
        for a, b in zip(pieces[:-1], pieces[1:]):  # the shared (ghost) node layer
            np.testing.assert_array_equal(a.points[-1], b.points[0])
    else:
        assert all(isinstance(p, hybridvr.UnstructuredMesh) for p in pieces)
        assert [p.num_cells for p in pieces] == [p.num_cells for p in whole.split(n)]
    np.testing.assert_array_equal(np.concatenate([cell_coordinates(p) for p in pieces]), cell_coordinates(whole))
    np.testing.assert_array_equal(np.concatenate([p.cell_data["c"] for p in pieces]), whole.cell_data["c"])
    for p in pieces:  # node values travel with their nodes
        mesh = p.to_unstructured() if isinstance(p, CurvilinearGrid) else p
        np.testing.assert_array_equal(mesh.point_data["f"], np.sin(2 * mesh.points[:, 0])
                                      + mesh.points[:, 1] * mesh.points[:, 2] + 0.5 * mesh.points[:, 2])


@pytest.mark.parametrize("n, shown", [(0, "0"), (61, "61"), (2.0, "2.0"), (None, "None")])
def test_split_bad_n(n, shown):
    with pytest.raises(InvalidMeshError, match=rf"^split: n = {shown}, expected an integer with 1 <= n <= 60 "
                                                r"\(the number of cells\)$"):
        warped_grid().split(n)


# --- rendering -------------------------------------------------------------------------------

CAMERA = Camera.fit((-1.2, 1.2, -1.2, 1.2, -1.2, 1.2), direction=(-1.0, -0.6, -0.35)).zoom(1.2)
KW = dict(camera=CAMERA, width=40, height=32, samples=48)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_left_handed_grid_renders_identically(axis):
    grid = warped_grid()
    tf = TransferFunction(range=grid.field("f").finite_range(), unit_distance=0.3)
    right = hybridvr.render(grid.to_unstructured(), "f", transfer_function=tf, **KW)
    left = hybridvr.render(reversed_grid(grid, axis).to_unstructured(), "f", transfer_function=tf, **KW)
    assert right.rgba[..., 3].max() > 0.3
    assert right.stats["elements_skipped_degenerate"] == left.stats["elements_skipped_degenerate"] == 0
    assert np.array_equal(right.rgba, left.rgba)


def test_collapsed_axis_renders_like_a_tiny_hole():
    grid = demo_curvilinear((3, 13, 6))  # the axis cells fill half the radius
    hole = grid.points.copy()
    direction = grid.points[1, :, :, :2] / np.linalg.norm(grid.points[1, :, :, :2], axis=-1, keepdims=True)
    hole[0, :, :, :2] = 1e-6 * direction
    open_grid = CurvilinearGrid(hole, grid.point_data, grid.cell_data)
    tf = TransferFunction(range=(0.0, 0.8), unit_distance=0.2)
    camera = Camera.fit(grid.bounds, direction=(-1.0, -0.3, -0.5))
    kw = dict(camera=camera, transfer_function=tf, width=48, height=40, samples=64)
    solid = hybridvr.render(grid.to_unstructured(), "density", **kw)
    assert np.isfinite(solid.rgba).all() and solid.rgba[..., 3].max() > 0.2
    assert solid.stats["elements_skipped_degenerate"] == 0
    assert psnr(solid.image(), hybridvr.render(open_grid.to_unstructured(), "density", **kw).image()) >= 35.0
    # The comparison can tell: leaving the axis cells out entirely costs more than that.
    mesh = grid.to_unstructured()
    outer = mesh.connectivity.reshape(2, -1, 8)[1]
    without = hybridvr.UnstructuredMesh(mesh.points, {"hexahedron": outer}, point_data=mesh.point_data)
    assert psnr(solid.image(), hybridvr.render(without, "density", **kw).image()) < 35.0


ORACLE_GRIDS = {
    "warped": lambda: warped_grid((4, 3, 4), amplitude=0.15),
    "warped-left": lambda: reversed_grid(warped_grid((4, 3, 4), amplitude=0.15), 2),
    "revolution": lambda: demo_curvilinear((3, 7, 3), seed=4),
}


@pytest.mark.parametrize("perspective", [True, False])
@pytest.mark.parametrize("name", sorted(ORACLE_GRIDS))
def test_grid_hexes_match_oracle(name, perspective):
    grid = ORACLE_GRIDS[name]()
    unstructured = grid.to_unstructured()
    mesh = fx.Mesh(unstructured.points, unstructured.connectivity, unstructured.offsets, unstructured.cell_types)
    rng = np.random.default_rng(31 + perspective)
    frame = camera_for(mesh.bounds, rng, perspective, zoom=1.2).frame(mesh.bounds, 16, 12, 14)
    node_values = np.sin(2.0 * mesh.points[:, 0]) + mesh.points[:, 1] * mesh.points[:, 2]
    cells = np.arange(mesh.num_cells, dtype=np.float64)
    r = render_every_path(frame, mesh, [cells, node_values], [False, True])
    assert r.stats1["elements_skipped_degenerate"] == 0 and total_overlaps(r) == 0
    owner = check_mesh_against_oracle(frame, mesh, r, node_values)
    assert (owner >= 0).sum() > 200
    if name == "revolution":  # every cell collapsed onto the axis was sampled and checked
        assert np.isin(np.arange(grid.num_cells // 2), owner).all()
