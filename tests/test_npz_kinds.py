"""Tests of the .npz layout's data kinds (hybridvr.npz): round trips of curvilinear and
rectilinear grids and point clouds, the default kind, and errors naming the file and the key."""

import re

import numpy as np
import pytest

import hybridvr
from hybridvr.curvilinear import CurvilinearGrid
from hybridvr.demo import demo_curvilinear, demo_grid, demo_points, demo_tets
from hybridvr.errors import InvalidMeshError, InvalidParameterError, ReadError
from hybridvr.npz import load_npz, save_npz
from hybridvr.points import PointCloud
from hybridvr.rectilinear import RectilinearGrid


@pytest.fixture
def path(tmp_path):
    return tmp_path / "data.npz"


def test_curvilinear_round_trip(path):
    grid = demo_curvilinear((4, 7, 3), seed=2)
    rng = np.random.default_rng(0)
    vector = rng.normal(size=(grid.num_points, 3)).astype(np.float32)
    grid = CurvilinearGrid(grid.points, {**grid.point_data, "v": vector}, grid.cell_data)
    save_npz(path, grid)
    with np.load(path) as archive:
        assert str(archive["kind"]) == "curvilinear"
        assert archive["points"].shape == (4, 7, 3, 3)
        assert archive["point_data/v"].shape == (4, 7, 3, 3)
        assert archive["cell_data/region"].shape == (3, 6, 2)
    back = load_npz(path)
    assert isinstance(back, CurvilinearGrid) and back.dims == grid.dims
    np.testing.assert_array_equal(back.points, grid.points)
    for name in ("density", "v"):
        np.testing.assert_array_equal(back.point_data[name], grid.point_data[name])
        assert back.point_data[name].dtype == grid.point_data[name].dtype
    np.testing.assert_array_equal(back.cell_data["region"], grid.cell_data["region"])


def test_curvilinear_flat_fields(path):
    points = np.stack(np.meshgrid(*[np.arange(3.0)] * 3, indexing="ij"), axis=-1)
    np.savez(path, kind="curvilinear", points=points, **{"point_data/f": np.arange(27.0),
                                                         "cell_data/c": np.arange(8.0)})
    grid = load_npz(path)
    assert grid.field("f").values.tolist() == list(range(27))
    assert grid.cell_data["c"].tolist() == list(range(8))


@pytest.mark.parametrize("radius", [None, 0.05, "array"])
def test_points_round_trip(path, radius):
    cloud = demo_points(500, seed=1)
    r = np.random.default_rng(3).uniform(0.01, 0.1, 500) if radius == "array" else radius
    cloud = PointCloud(cloud.positions, cloud.point_data, r, radius_factor=1.5)
    save_npz(path, cloud)
    with np.load(path) as archive:
        assert str(archive["kind"]) == "points" and ("radius" in archive.files) == (radius is not None)
    back = load_npz(path)
    assert isinstance(back, PointCloud) and back.radius_factor == 1.5
    np.testing.assert_array_equal(back.positions, cloud.positions)
    np.testing.assert_array_equal(back.point_data["velocity"], cloud.point_data["velocity"])
    np.testing.assert_array_equal(back.point_data["density"], cloud.point_data["density"])
    if radius == "array":
        np.testing.assert_array_equal(back.radius, cloud.radius)
    else:
        assert back.radius == radius and (radius is None or type(back.radius) is float)


def test_points_minimal_file(path):
    np.savez(path, kind="points", positions=np.eye(3))
    cloud = load_npz(path)
    assert cloud.num_points == 3 and cloud.radius is None and cloud.radius_factor == 2.0 and cloud.point_data == {}


def test_unstructured_is_the_default_kind(path):
    d = demo_tets(3)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    save_npz(path, mesh)
    with np.load(path) as archive:
        assert "kind" not in archive.files  # the original layout, unchanged
    assert isinstance(load_npz(path), hybridvr.UnstructuredMesh)
    np.savez(path, kind="unstructured", points=d["points"], tetra=d["tetra"])
    assert load_npz(path).num_cells == len(d["tetra"])
    np.savez(path, kind=np.array(b"unstructured"), points=d["points"], tetra=d["tetra"])
    assert load_npz(path).num_cells == len(d["tetra"])


@pytest.mark.parametrize("kind, match", [
    ("voxels", r"'kind' = 'voxels', expected one of 'unstructured', 'curvilinear', 'points', 'rectilinear'$"),
    (np.array(["points"]), r"'kind' has shape \(1,\) dtype <U6, expected a 0-d string$"),
    (np.array(3), r"'kind' has shape \(\) dtype int64, expected a 0-d string$"),
])
def test_bad_kind(path, kind, match):
    where = re.escape(str(path))
    np.savez(path, kind=kind, positions=np.eye(3))
    with pytest.raises(ReadError, match=rf"^{where}: {match}"):
        load_npz(path)


@pytest.mark.parametrize("kind, key, arrays", [
    ("curvilinear", "points", {"positions": np.eye(3)}),
    ("points", "positions", {"points": np.eye(3)}),
    ("rectilinear", "x", {"points": np.eye(3)}),
    ("rectilinear", "z", {"x": [0.0, 1.0], "y": [0.0, 1.0]}),
    ("unstructured", "points", {"tetra": [[0, 1, 2, 3]]}),
])
def test_missing_array(path, kind, key, arrays):
    where = re.escape(str(path))
    np.savez(path, kind=kind, **arrays)
    with pytest.raises(ReadError, match=rf"^{where}: kind '{kind}' needs a '{key}' array \(has \[.*\]\)$"):
        load_npz(path)


def test_malformed_arrays_name_the_file(path):
    where = re.escape(str(path))
    points = np.zeros((2, 2, 2, 3))
    points[1, 0, 1, 2] = np.nan
    np.savez(path, kind="curvilinear", points=points)
    with pytest.raises(InvalidMeshError, match=rf"^{where}: points\[1, 0, 1, 2\] = nan, expected a finite") as info:
        load_npz(path)
    assert info.value.index == (1, 0, 1, 2)
    np.savez(path, kind="curvilinear", points=np.zeros((2, 2, 2, 3)), **{"cell_data/c": np.zeros(2)})
    with pytest.raises(InvalidMeshError, match=rf"^{where}: cell_data\['c'\]: shape \(2,\), expected \(1, 1, 1\)"):
        load_npz(path)
    np.savez(path, kind="points", positions=np.eye(3), radius=[1.0, -1.0, 1.0])
    with pytest.raises(InvalidMeshError, match=rf"^{where}: radius\[1\] = -1\.0, expected a positive finite radius$"):
        load_npz(path)
    np.savez(path, kind="points", positions=np.eye(3), radius_factor=-1.0)
    with pytest.raises(ReadError, match=rf"^{where}: radius_factor = -1\.0, expected a positive finite number$"):
        load_npz(path)
    np.savez(path, kind="points", positions=np.eye(3), radius_factor=[2.0])
    with pytest.raises(ReadError, match=rf"^{where}: 'radius_factor' has shape \(1,\) dtype float64, expected a 0-d"):
        load_npz(path)


def test_save_rejects_other_objects(path):
    with pytest.raises(InvalidParameterError, match=r"^data: dict is not a kind the \.npz layout stores "
                                                     r"\(UnstructuredMesh, CurvilinearGrid, PointCloud, RectilinearGrid\)$"):
        save_npz(path, demo_tets(3))


def test_rectilinear_round_trip(path):
    grid = demo_grid(6)
    x = np.array([-1.0, -0.2, 0.0, 0.5, 2.0])  # non-uniform axes round-trip too
    y, z = np.array([0.0, 1.0, 3.0]), np.array([0.0, 0.25])
    vector = np.random.default_rng(1).normal(size=(5, 3, 2, 3)).astype(np.float32)
    cells = np.arange(4 * 2 * 1, dtype=np.float64).reshape(4, 2, 1)
    for data in (grid, RectilinearGrid(x, y, z, {"v": vector}, {"c": cells})):
        save_npz(path, data)
        with np.load(path) as archive:
            assert str(archive["kind"]) == "rectilinear"
            assert [archive[a].shape for a in "xyz"] == [(n,) for n in data.dims]
            for name, values in data.point_data.items():
                assert archive[f"point_data/{name}"].shape == values.shape
        back = load_npz(path)
        assert isinstance(back, RectilinearGrid) and back.dims == data.dims and back.bounds == data.bounds
        for a, b in zip(back.axes, data.axes):
            np.testing.assert_array_equal(a, b)
        for mine, theirs in ((back.point_data, data.point_data), (back.cell_data, data.cell_data)):
            assert set(mine) == set(theirs)
            for name in mine:
                np.testing.assert_array_equal(mine[name], theirs[name])
                assert mine[name].dtype == theirs[name].dtype


def test_rectilinear_zyx_and_flat_fields(path):
    x, y, z = np.arange(4.0), np.arange(3.0), np.arange(2.0)
    f = np.arange(24.0).reshape(4, 3, 2)  # [i, j, k]
    grid = RectilinearGrid(x, y, z, {"f": f.transpose(2, 1, 0).copy()}, order="zyx")
    save_npz(path, grid)  # written in (x, y, z) order whatever order the grid was made with
    np.testing.assert_array_equal(load_npz(path).point_data["f"], f)
    flat = f.transpose(2, 1, 0).ravel()  # x fastest
    np.savez(path, kind="rectilinear", x=x, y=y, z=z, **{"point_data/f": flat, "cell_data/c": np.arange(6.0)})
    back = load_npz(path)
    np.testing.assert_array_equal(back.point_data["f"], f)
    assert back.cell_data["c"].shape == (3, 2, 1)


def test_rectilinear_malformed_arrays_name_the_file(path):
    where = re.escape(str(path))
    np.savez(path, kind="rectilinear", x=[0.0, 1.0, 1.0], y=[0.0, 1.0], z=[0.0, 1.0])
    with pytest.raises(InvalidMeshError, match=rf"^{where}: x\[2\] = 1\.0 <= x\[1\] = 1\.0: coordinates must be "
                                               r"strictly increasing$") as info:
        load_npz(path)
    assert info.value.array == "x" and info.value.index == 2
    np.savez(path, kind="rectilinear", x=[0.0, 1.0], y=[0.0, 1.0], z=[0.0, 1.0],
             **{"point_data/f": np.zeros((3, 2, 2))})
    with pytest.raises(InvalidMeshError, match=rf"^{where}: point_data\['f'\]: shape \(3, 2, 2\), expected \(2, 2, 2\)"):
        load_npz(path)
