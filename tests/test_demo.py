"""Tests of hybridvr.demo: the built-in synthetic meshes."""

import doctest

import numpy as np
import pytest

import hybridvr.demo
from hybridvr.curvilinear import CurvilinearGrid
from hybridvr.demo import demo_curvilinear, demo_density, demo_grid, demo_hexes, demo_points, demo_tets, tet_volumes
from hybridvr.points import PointCloud
from hybridvr.rectilinear import RectilinearGrid
from hybridvr.errors import InvalidMeshError, InvalidParameterError

# The 6 quadrilateral faces of a VTK hexahedron.
HEX_FACES = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]


@pytest.fixture(scope="module")
def default_tets():
    return demo_tets()


def face_counts(cells, faces):
    """Each distinct face (as sorted node ids) and how many cells hold it."""
    all_faces = np.sort(cells[:, np.array(faces)].reshape(-1, len(faces[0])), axis=1)
    return np.unique(all_faces, axis=0, return_counts=True)


def on_box(points):
    return np.any(np.isclose(np.abs(points), 1.0, rtol=0, atol=1e-12), axis=1)


def test_doctests():
    assert doctest.testmod(hybridvr.demo).failed == 0


def test_arrays_and_dtypes(default_tets):
    m = default_tets
    assert set(m) == {"points", "tetra", "point_data", "cell_data"}
    assert m["points"].dtype == np.float64 and m["points"].shape[1] == 3
    assert m["tetra"].dtype == np.int64 and m["tetra"].shape[1] == 4
    assert m["tetra"].min() == 0 and m["tetra"].max() == len(m["points"]) - 1
    assert m["point_data"]["density"].shape == (len(m["points"]),)
    assert m["point_data"]["density"].dtype == np.float64
    region = m["cell_data"]["region"]
    assert region.shape == (len(m["tetra"]),) and region.dtype == np.float64
    np.testing.assert_array_equal(np.unique(region), np.arange(8.0))


def test_about_target_tets(default_tets):
    assert abs(len(default_tets["tetra"]) - 200_000) / 200_000 < 0.05
    for target in (6, 1000, 20_000, 50_000):
        count = len(demo_tets(target_tets=target)["tetra"])
        m = round((count / 6) ** (1 / 3))
        assert count == 6 * m**3  # the closest count a grid allows
        assert abs(count - target) <= min(abs(6 * k**3 - target) for k in (m - 1, m + 1))
        assert target < 10_000 or abs(count - target) / target < 0.1
    assert len(demo_tets(target_tets=1)["tetra"]) == 6
    assert len(demo_tets(5, target_tets=10**9)["tetra"]) == 6 * 4**3  # n wins


def test_deterministic():
    a, b = demo_tets(12, seed=3), demo_tets(12, seed=3)
    for key in ("points", "tetra"):
        np.testing.assert_array_equal(a[key], b[key])
    np.testing.assert_array_equal(a["point_data"]["density"], b["point_data"]["density"])
    np.testing.assert_array_equal(a["cell_data"]["region"], b["cell_data"]["region"])
    assert not np.array_equal(a["points"], demo_tets(12, seed=4)["points"])
    # Both meshes share one grid, so they can be compared cell for cell.
    np.testing.assert_array_equal(demo_hexes(12, seed=3)["points"], a["points"])


def test_grid_points_are_perturbed_by_at_most_jitter():
    n = 15
    regular = demo_tets(n, jitter=0.0)["points"]
    moved = demo_tets(n)["points"]
    axis = np.linspace(-1, 1, n)
    np.testing.assert_allclose(np.sort(np.unique(regular[:, 0])), axis)
    step = np.linalg.norm(moved - regular, axis=1)
    assert step.max() <= 0.3 * 2 / (n - 1) + 1e-12
    assert np.median(step[~on_box(regular)]) > 0.1 * 2 / (n - 1)


def test_boundary_nodes_stay_on_the_box(default_tets):
    pts = default_tets["points"]
    assert np.all(np.abs(pts) <= 1.0)
    n = round(len(pts) ** (1 / 3))
    axis = np.linspace(-1, 1, n)
    regular = np.stack(np.meshgrid(axis, axis, axis, indexing="ij")[::-1], -1).reshape(-1, 3)
    boundary = on_box(regular)
    assert boundary.sum() == n**3 - (n - 2) ** 3
    np.testing.assert_array_equal(pts[boundary], regular[boundary])
    assert not on_box(pts[~boundary]).any()


def test_all_tets_positive_and_fill_the_box(default_tets):
    v = tet_volumes(default_tets["points"], default_tets["tetra"])
    n = round(len(default_tets["points"]) ** (1 / 3))
    assert v.min() > 0.05 * (2 / (n - 1)) ** 3 / 6
    assert v.sum() == pytest.approx(8.0, rel=1e-12)


@pytest.mark.parametrize("seed, jitter", [(0, 0.3), (7, 0.49), (1, 0.0)])
def test_tets_are_conforming(seed, jitter):
    m = demo_tets(9, seed=seed, jitter=jitter)
    faces, counts = face_counts(m["tetra"], [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)])
    assert set(np.unique(counts)) == {1, 2}
    # A face held once must lie on one side of the box, and all 12 (n-1)^2 of those do.
    corners = m["points"][faces[counts == 1]]
    same_side = np.any(np.all(np.isclose(np.abs(corners), 1.0) & (np.sign(corners) == np.sign(
        corners[:, :1])), axis=1), axis=1)
    assert same_side.all() and (counts == 1).sum() == 12 * 8**2
    assert tet_volumes(m["points"], m["tetra"]).min() > 0


def test_hexes():
    m = demo_hexes(10, seed=2)
    assert set(m) == {"points", "hexahedron", "point_data", "cell_data"}
    hexes = m["hexahedron"]
    assert hexes.shape == (9**3, 8) and hexes.dtype == np.int64
    assert len(demo_hexes()["hexahedron"]) == 39**3
    # VTK order on the regular grid: corner offsets (0,0,0), (1,0,0), (1,1,0), (0,1,0), then +z.
    p = demo_hexes(10, jitter=0.0)["points"][hexes[0]]
    h = 2 / 9
    expected = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
                         (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]) * h - 1
    np.testing.assert_allclose(p, expected, atol=1e-12)
    # Every corner tet (corner plus its three edge neighbours) is positive: no folded cell.
    corner_tets = [(0, 1, 3, 4), (1, 2, 0, 5), (2, 3, 1, 6), (3, 0, 2, 7),
                   (4, 7, 5, 0), (5, 4, 6, 1), (6, 5, 7, 2), (7, 6, 4, 3)]
    v = tet_volumes(m["points"], hexes[:, np.array(corner_tets)].reshape(-1, 4))
    assert v.min() > 0
    faces, counts = face_counts(hexes, HEX_FACES)
    assert set(np.unique(counts)) == {1, 2} and (counts == 1).sum() == 6 * 9**2
    assert m["point_data"]["density"].std() > 0.05
    np.testing.assert_array_equal(np.unique(m["cell_data"]["region"]), np.arange(8.0))


def test_density_is_finite_and_structured(default_tets):
    d = default_tets["point_data"]["density"]
    assert np.isfinite(d).all()
    assert d.std() > 0.05
    assert -1e-9 <= d.min() < 0.05 and 0.8 < d.max() <= 1.05
    # Smooth: neighbouring grid nodes differ far less than the field's spread.
    grid = demo_density(np.stack([np.linspace(-1, 1, 2001)] * 3, axis=1))
    assert np.abs(np.diff(grid)).max() < 0.05
    np.testing.assert_array_equal(demo_density(default_tets["points"]), d)


def test_tet_volumes():
    pts = np.array([[0, 0, 0], [2, 0, 0], [0, 3, 0], [0, 0, 4], [1, 1, 0]], float)
    np.testing.assert_allclose(tet_volumes(pts, [[0, 1, 2, 3], [1, 0, 2, 3], [0, 1, 4, 2]]),
                               [4.0, -4.0, 0.0])
    assert tet_volumes(pts, np.zeros((0, 4), np.int64)).shape == (0,)
    with pytest.raises(InvalidMeshError, match=r"tetra\[1, 2\] = 5, but there are only 5 points"):
        tet_volumes(pts, [[0, 1, 2, 3], [0, 1, 5, 2]])
    with pytest.raises(InvalidMeshError, match=r"tetra: expected \(M, 4\) integers"):
        tet_volumes(pts, [[0, 1, 2]])
    with pytest.raises(InvalidMeshError, match=r"points: expected shape \(N, 3\)"):
        tet_volumes(pts[:, :2], [[0, 1, 2, 3]])


@pytest.mark.parametrize("call, match", [
    (lambda: demo_tets(1), r"n = 1: must be an integer >= 2"),
    (lambda: demo_tets(4.0), r"n = 4\.0: must be an integer"),
    (lambda: demo_tets(target_tets=0), r"target_tets = 0: must be an integer >= 1"),
    (lambda: demo_hexes(3, jitter=0.5), r"jitter = 0\.5: must be in \[0, 0\.5\)"),
    (lambda: demo_hexes(3, jitter=-0.1), r"jitter = -0\.1"),
    (lambda: demo_density(np.zeros((3, 2))), r"points: expected shape \(N, 3\)"),
    (lambda: demo_curvilinear((2, 3, 2)), r"n = \(2, 3, 2\): must be \(nr, ntheta, nz\) integers with nr >= 2, "
                                          r"ntheta >= 4, nz >= 2"),
    (lambda: demo_curvilinear((1, 8, 2)), r"n = \(1, 8, 2\): must be"),
    (lambda: demo_curvilinear((4, 8)), r"n = \(4, 8\): must be"),
    (lambda: demo_curvilinear(8), r"n = 8: must be"),
    (lambda: demo_curvilinear((4, 8.0, 4)), r"n = \(4, 8\.0, 4\): must be"),
    (lambda: demo_points(0), r"n = 0: must be an integer >= 1"),
    (lambda: demo_grid(1), r"n = 1: must be an integer >= 2"),
    (lambda: demo_grid(8.0), r"n = 8\.0: must be an integer >= 2"),
    (lambda: demo_grid(4, seed=-1), r"seed = -1: must be an integer >= 0"),
    (lambda: demo_points(10.0), r"n = 10\.0: must be an integer"),
])
def test_bad_parameters(call, match):
    with pytest.raises(InvalidParameterError, match=match):
        call()


def test_curvilinear():
    grid = demo_curvilinear()
    assert isinstance(grid, CurvilinearGrid) and grid.dims == (24, 48, 24)
    assert set(grid.point_data) == {"density"} and set(grid.cell_data) == {"region"}
    np.testing.assert_array_equal(grid.point_data["density"], demo_density(grid.points.reshape(-1, 3)))
    np.testing.assert_array_equal(np.unique(grid.cell_data["region"]), np.arange(8.0))
    p = grid.points
    assert (p[0, ..., :2] == 0).all() and not np.signbit(p[0, ..., :2]).any()  # the axis, +0.0
    np.testing.assert_array_equal(p[:, -1], p[:, 0])  # the seam repeats the first layer exactly
    r = np.linalg.norm(p[..., :2], axis=-1)
    assert (np.diff(r, axis=0) > 0).all()  # radii increase outward
    assert (np.diff(p[..., 2], axis=2) < 0).all()  # z decreases with k: left-handed
    assert np.allclose(p[..., 2], p[:1, :1, :, 2])  # z depends on k only
    assert max(abs(b) for b in grid.bounds) <= 1.0
    # Seeded: the same arrays for a seed, others for another.
    again = demo_curvilinear(seed=0)
    np.testing.assert_array_equal(again.points, p)
    assert not np.array_equal(demo_curvilinear(seed=1).points, p)
    assert demo_curvilinear((2, 4, 2)).num_cells == 3


def test_points():
    cloud = demo_points()
    assert isinstance(cloud, PointCloud) and cloud.num_points == 100_000 and cloud.radius is None
    assert set(cloud.point_data) == {"density", "velocity"}
    density, velocity = cloud.point_data["density"], cloud.point_data["velocity"]
    assert density.shape == (100_000,) and velocity.shape == (100_000, 3)
    assert np.isfinite(density).all() and np.isfinite(velocity).all()
    assert 0 < density.min() and 0.5 < density.max() <= 1.05
    assert np.abs(cloud.positions).max() <= 1.0
    # Clustered: half the points lie within 0.25 of a cluster centre (3% of the box's volume).
    centres = np.array([(-0.35, -0.30, 0.10), (0.40, 0.25, -0.20), (0.10, 0.45, 0.50), (0.05, -0.35, -0.50)])
    nearest = np.min(np.linalg.norm(cloud.positions[:, None] - centres[None], axis=2), axis=1)
    assert np.median(nearest) < 0.25
    # Density is a smooth function of position: highest near the centres.
    assert density[nearest < 0.02].mean() > 5 * density[nearest > 0.3].mean()
    a, b = demo_points(2000, seed=5), demo_points(2000, seed=5)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.point_data["velocity"], b.point_data["velocity"])
    assert not np.array_equal(demo_points(2000, seed=6).positions, a.positions)
    assert demo_points(1).num_points == 1


def test_grid():
    grid = demo_grid()
    assert isinstance(grid, RectilinearGrid) and grid.dims == (64, 64, 64) and grid.num_cells == 63**3
    assert grid.bounds == (-1.0, 1.0, -1.0, 1.0, -1.0, 1.0)
    for axis in grid.axes:  # uniform: the unperturbed nodes of demo_tets
        np.testing.assert_array_equal(axis, np.linspace(-1.0, 1.0, 64))
    assert set(grid.point_data) == {"density"} and set(grid.cell_data) == {"region"}
    density, region = grid.point_data["density"], grid.cell_data["region"]
    assert density.shape == (64, 64, 64) and density.dtype == np.float64
    i, j, k = 5, 40, 17  # [i, j, k] is the node at (x_i, y_j, z_k)
    node = [[grid.axes[0][i], grid.axes[1][j], grid.axes[2][k]]]
    assert density[i, j, k] == demo_density(node)[0]
    # The same field as the tets: equal at the nodes demo_tets(jitter=0) shares with the grid.
    tets = demo_tets(8, jitter=0.0)
    small = demo_grid(8)
    np.testing.assert_array_equal(small.point_data["density"].transpose(2, 1, 0).ravel(), tets["point_data"]["density"])
    assert region.shape == (63, 63, 63) and region.dtype == np.float64
    np.testing.assert_array_equal(np.unique(region), np.arange(8.0))
    assert region[0, 0, 0] == 0 and region[-1, 0, 0] == 1 and region[0, -1, 0] == 2 and region[-1, -1, -1] == 7
    np.testing.assert_array_equal(demo_grid(9, seed=3).point_data["density"], demo_grid(9).point_data["density"])
