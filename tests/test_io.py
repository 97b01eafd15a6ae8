"""Tests of hybridvr.io: every format round-trips a known synthetic data set exactly
(written with the library that owns the format, or by hand for text), renders like the
in-memory data, and damaged, cut-short or mislabelled files are ReadErrors naming the
file."""

import gzip
import os
import sys

import h5py
import meshio
import netCDF4  # noqa: F401 (the test extra; meshio's Exodus writer needs it)
import numpy as np
import pytest

import hybridvr
from hybridvr import io as hio
from hybridvr.curvilinear import CurvilinearGrid
from hybridvr.errors import FieldError, InvalidParameterError, MissingDependencyError, ReadError
from hybridvr.npz import save_npz
from hybridvr.points import PointCloud
from hybridvr.rectilinear import RectilinearGrid


TINY = dict(width=16, height=16, samples=16)
WEDGE_TO_MESHIO = [0, 2, 1, 3, 5, 4]  # VTK wedge -> meshio (Gmsh) wedge order; its own inverse


def _node(i, j, k):
    return i * 4 + j * 2 + k


def mixed_mesh():
    """A 4 x 2 x 2 lattice: cube 0 a hexahedron, cube 1 two wedges, cube 2 two pyramids
    and two tets (VTK node order), with a scalar, a vector and a cell field."""
    n = _node
    x, y, z = np.meshgrid(np.arange(4.0), np.arange(2.0), np.arange(2.0), indexing="ij")
    points = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    cells = [
        ("hexahedron", np.array([[n(0, 0, 0), n(1, 0, 0), n(1, 1, 0), n(0, 1, 0),
                                  n(0, 0, 1), n(1, 0, 1), n(1, 1, 1), n(0, 1, 1)]])),
        ("wedge", np.array([[n(1, 0, 0), n(1, 1, 0), n(1, 1, 1), n(2, 0, 0), n(2, 1, 0), n(2, 1, 1)],
                            [n(1, 0, 0), n(1, 1, 1), n(1, 0, 1), n(2, 0, 0), n(2, 1, 1), n(2, 0, 1)]])),
        ("pyramid", np.array([[n(2, 0, 0), n(2, 1, 0), n(2, 1, 1), n(2, 0, 1), n(3, 1, 1)],
                              [n(2, 0, 0), n(2, 0, 1), n(3, 0, 1), n(3, 0, 0), n(3, 1, 1)]])),
        ("tetra", np.array([[n(2, 0, 0), n(3, 0, 0), n(3, 1, 0), n(3, 1, 1)],
                            [n(2, 0, 0), n(3, 1, 0), n(2, 1, 0), n(3, 1, 1)]])),
    ]
    point_data = {"f": points @ [1.0, 2.0, 3.0],
                  "v": np.stack([points[:, 0], -points[:, 1], points[:, 2] ** 2], axis=1)}
    cell_data = {"c": np.arange(7.0)}
    return points, cells, point_data, cell_data


def expected_mesh():
    points, cells, point_data, cell_data = mixed_mesh()
    return hybridvr.UnstructuredMesh(points, dict(cells), point_data=point_data, cell_data=cell_data)


def to_meshio(points, cells, point_data, cell_data):
    """A meshio.Mesh of VTK-ordered blocks (wedges turned to meshio's order)."""
    blocks = [(name, c[:, WEDGE_TO_MESHIO] if name == "wedge" else c) for name, c in cells]
    sizes = np.cumsum([0] + [len(c) for _, c in cells])
    split = {k: [v[a:b] for a, b in zip(sizes[:-1], sizes[1:])] for k, v in cell_data.items()}
    return meshio.Mesh(points, blocks, point_data=point_data, cell_data=split)


def assert_same_mesh(got, want, fields=("f", "v"), cell_fields=("c",)):
    assert isinstance(got, hybridvr.UnstructuredMesh)
    np.testing.assert_array_equal(got.points, want.points)
    np.testing.assert_array_equal(got.connectivity, want.connectivity)
    np.testing.assert_array_equal(got.offsets, want.offsets)
    np.testing.assert_array_equal(got.cell_types, want.cell_types)
    for name in fields:
        np.testing.assert_array_equal(got.point_data[name], want.point_data[name])
    for name in cell_fields:
        np.testing.assert_array_equal(got.cell_data[name], want.cell_data[name])


def num(value):
    """A float as Python writes it (shortest repr that round-trips exactly)."""
    return repr(float(value))


def is_mapped(array):
    """True when `array` is a view of a memory-mapped file."""
    while array is not None:
        if isinstance(array, np.memmap) or type(array).__name__ == "mmap":
            return True
        array = getattr(array, "base", None)
    return False


def assert_same_image(got, want, field=None):
    a = hybridvr.render(got, field, **TINY).rgba
    b = hybridvr.render(want, field, **TINY).rgba
    assert np.array_equal(a, b)
    assert a[..., 3].max() > 0


# --------------------------------------------------------------------------------------
# Meshes through meshio
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name, kw", [("mesh.vtu", {}), ("mesh.vtk", {}), ("mesh_ascii.vtk", {"binary": False}),
                                      ("mesh.xdmf", {"data_format": "XML"})])
def test_mesh_round_trip(tmp_path, name, kw):
    path = tmp_path / name
    meshio.write(path, to_meshio(*mixed_mesh()), **kw)
    mesh = hio.load(path)
    want = expected_mesh()
    assert_same_mesh(mesh, want)
    assert mesh.read_notes == []
    assert_same_image(mesh, want, "f")


def test_vtu_stores_vtk_wedge_order(tmp_path):
    # meshio.write turns meshio-ordered wedges back to VTK order in the file.
    path = tmp_path / "w.vtu"
    points, cells, _, _ = mixed_mesh()
    meshio.write(path, to_meshio(points, cells, {}, {}), binary=False)
    text = path.read_text()
    wedge = " ".join(map(str, cells[1][1][0]))
    assert wedge in " ".join(text.split())
    loaded = hio.load(path)
    start = loaded.offsets[1]
    assert loaded.connectivity[start:start + 6].tolist() == cells[1][1][0].tolist()


def test_xdmf_hdf5(tmp_path):
    meshio.write(tmp_path / "m.xdmf", to_meshio(*mixed_mesh()))
    assert_same_mesh(hio.load(tmp_path / "m.xdmf"), expected_mesh())


def test_xdmf_time_series(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # meshio's TimeSeriesWriter puts HDF5 data in the working directory
    points, cells, point_data, _ = mixed_mesh()
    blocks = to_meshio(points, cells, {}, {}).cells
    with meshio.xdmf.TimeSeriesWriter(tmp_path / "ts.xdmf", data_format="XML") as writer:
        writer.write_points_cells(points, blocks)
        for t in (0.0, 0.5, 1.0):
            writer.write_data(t, point_data={"f": point_data["f"] + t})
    mesh = hio.load(tmp_path / "ts.xdmf", frame=2)
    np.testing.assert_array_equal(mesh.point_data["f"], point_data["f"] + 1.0)
    assert mesh.read_notes[0] == "frame 2 of 3 (time 1.0)"
    with pytest.raises(ReadError, match=r"ts\.xdmf: frame 3 out of range; the file has 3 frames \(0\.\.2\)"):
        hio.load(tmp_path / "ts.xdmf", frame=3)


def test_gmsh_skips_boundary_blocks(tmp_path):
    points, cells, _, _ = mixed_mesh()
    boundary = ("triangle", np.array([[_node(0, 0, 0), _node(1, 0, 0), _node(0, 1, 0)]]))
    blocks = [boundary] + [(n, c[:, WEDGE_TO_MESHIO] if n == "wedge" else c) for n, c in cells]
    tags = [np.full(len(c), i + 1, dtype=np.int32) for i, (_, c) in enumerate(blocks)]
    mesh = meshio.Mesh(points, blocks, cell_data={"gmsh:physical": tags, "gmsh:geometrical": tags})
    for fmt, binary in (("gmsh22", False), ("gmsh22", True)):
        path = tmp_path / f"m_{binary}.msh"
        meshio.write(path, mesh, file_format=fmt, binary=binary)
        got = hio.load(path)
        assert_same_mesh(got, expected_mesh(), fields=(), cell_fields=())
        assert got.cell_data["gmsh:physical"].tolist() == [2, 3, 3, 4, 4, 5, 5]
        assert "skipped 1 triangle cells (lower-dimensional)" in got.read_notes
        want = expected_mesh()
        want.cell_data["gmsh:physical"] = np.array([2.0, 3, 3, 4, 4, 5, 5])
        assert_same_image(got, want, "gmsh:physical")


def test_exodus_round_trip(tmp_path):
    points, cells, point_data, _ = mixed_mesh()
    path = tmp_path / "m.exo"
    meshio.write(path, to_meshio(points, cells, {"f": point_data["f"]}, {}), file_format="exodus")
    got = hio.load(path)
    assert_same_mesh(got, expected_mesh(), fields=("f",), cell_fields=())
    with pytest.raises(ReadError, match=r"m\.exo: frame 1 out of range; the file has 1 frame \(0\.\.0\)"):
        hio.load(path, frame=1)


def test_gzip_meshes(tmp_path):
    for name in ("m.vtk", "m.vtu"):
        meshio.write(tmp_path / name, to_meshio(*mixed_mesh()))
        compressed = tmp_path / (name + ".GZ")
        compressed.write_bytes(gzip.compress((tmp_path / name).read_bytes()))
        assert_same_mesh(hio.load(compressed), expected_mesh())


def test_quadratic_cells_linearized(tmp_path):
    points = np.vstack([np.eye(4, 3), np.random.default_rng(0).random((6, 3)) + 2])
    tetra10 = [list(range(10))]
    path = tmp_path / "q.vtu"
    meshio.write(path, meshio.Mesh(points, [("tetra10", tetra10)], point_data={"f": np.arange(10.0)}))
    mesh = hio.load(path)
    assert mesh.connectivity.tolist() == [0, 1, 2, 3] and mesh.cell_types.tolist() == [10]
    assert mesh.point_data["f"].tolist() == [0.0, 1.0, 2.0, 3.0]  # the 6 edge nodes are unused
    assert mesh.read_notes == ["1 tetra10 cells linearized on their 4 corner nodes",
                               "dropped 6 points that no 3-D cell uses"]
    hexes = meshio.Mesh(np.random.default_rng(1).random((20, 3)), [("hexahedron20", [list(range(20))])])
    assert hio.from_meshio(hexes).connectivity.tolist() == list(range(8))


VOXEL_VTK = """# vtk DataFile Version 4.2
voxels
ASCII
DATASET UNSTRUCTURED_GRID
POINTS 12 double
0 0 0 1 0 0 0 1 0 1 1 0 0 0 1 1 0 1 0 1 1 1 1 1 2 0 0 2 1 0 2 0 1 2 1 1
CELLS 2 18
8 0 1 2 3 4 5 6 7
8 1 8 3 9 5 10 7 11
CELL_TYPES 2
11
11
POINT_DATA 12
SCALARS f double 1
LOOKUP_TABLE default
0 1 2 3 4 5 6 7 8 9 10 11
"""


def test_voxels_become_hexahedra(tmp_path):
    path = tmp_path / "vox.vtk"
    path.write_text(VOXEL_VTK)
    mesh = hio.load(path)
    assert mesh.cell_types.tolist() == [12, 12]
    assert mesh.connectivity[:8].tolist() == [0, 1, 3, 2, 4, 5, 7, 6]
    assert mesh.read_notes == ["2 voxel cells converted to hexahedra (nodes reordered 0,1,3,2,4,5,7,6)"]
    assert 11 not in meshio._vtk_common.vtk_to_meshio_type  # the registration is undone after the read
    x, y, z = np.meshgrid(np.arange(3.0), np.arange(2.0), np.arange(2.0), indexing="ij")
    grid = RectilinearGrid(np.arange(3.0), np.arange(2.0), np.arange(2.0),
                           point_data={"f": mesh.point_data["f"][[0, 1, 8, 2, 3, 9, 4, 5, 10, 6, 7, 11]]
                                       .reshape(2, 2, 3).transpose(2, 1, 0)})
    assert_same_image(mesh, grid.to_unstructured(), "f")


def test_ghost_cells_dropped(tmp_path):
    points, cells, point_data, cell_data = mixed_mesh()
    ghost = np.array([0, 0, 0, 1, 1, 0, 0], dtype=np.uint8)
    path = tmp_path / "g.vtu"
    meshio.write(path, to_meshio(points, cells, point_data, {**cell_data, "vtkGhostType": ghost}))
    mesh = hio.load(path)
    assert mesh.num_cells == 5 and "vtkGhostType" not in mesh.cell_data
    assert mesh.cell_data["c"].tolist() == [0.0, 1.0, 2.0, 5.0, 6.0]
    assert "dropped 2 ghost cells (vtkGhostType != 0)" in mesh.read_notes


def test_no_3d_cells_and_unsupported_cells(tmp_path):
    path = tmp_path / "surface.vtu"
    meshio.write(path, meshio.Mesh(np.eye(3), [("triangle", [[0, 1, 2]])]))
    with pytest.raises(ReadError, match=r"surface\.vtu: no 3-D cells to render \(it has triangle: 1\)"):
        hio.load(path)
    higher = meshio.Mesh(np.random.default_rng(2).random((20, 3)), [("tetra20", [list(range(20))])])
    with pytest.raises(ReadError, match=r"mesh: cells\[0\]: 1 cells of type 'tetra20', a kind of 3-D cell"):
        hio.from_meshio(higher)


STRUCTURED_POINTS = """# vtk DataFile Version 3.0
image
ASCII
DATASET STRUCTURED_POINTS
DIMENSIONS 3 2 2
ORIGIN 1 2 3
SPACING 0.5 1 2
POINT_DATA 12
SCALARS f double 1
LOOKUP_TABLE default
0 1 2 3 4 5 6 7 8 9 10 11
CELL_DATA 2
SCALARS c double 1
LOOKUP_TABLE default
7 8
"""


def test_legacy_structured_points_is_a_grid(tmp_path):
    path = tmp_path / "img.vtk"
    path.write_text(STRUCTURED_POINTS)
    grid = hio.load(path)
    want = RectilinearGrid.uniform((3, 2, 2), origin=(1, 2, 3), spacing=(0.5, 1, 2),
                                   point_data={"f": np.arange(12.0)}, cell_data={"c": [7.0, 8.0]})
    assert isinstance(grid, RectilinearGrid) and grid.dims == (3, 2, 2)
    for a, b in zip(grid.axes, want.axes):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(grid.point_data["f"], want.point_data["f"])
    assert grid.point_data["f"][1, 0, 0] == 1.0 and grid.point_data["f"][0, 1, 0] == 3.0  # x fastest
    np.testing.assert_array_equal(grid.cell_data["c"], want.cell_data["c"])
    assert_same_image(grid, want, "f")


def test_legacy_rectilinear_and_structured_grid(tmp_path):
    rect = STRUCTURED_POINTS.replace("STRUCTURED_POINTS", "RECTILINEAR_GRID").replace(
        "ORIGIN 1 2 3\nSPACING 0.5 1 2\n", "X_COORDINATES 3 double\n0 1 3\nY_COORDINATES 2 double\n0 1\n"
        "Z_COORDINATES 2 double\n0 5\n")
    (tmp_path / "r.vtk").write_text(rect)
    grid = hio.load(tmp_path / "r.vtk")
    assert [a.tolist() for a in grid.axes] == [[0, 1, 3], [0, 1], [0, 5]]
    pts = np.stack(np.meshgrid([0.0, 1, 3], [0.0, 1], [0.0, 5], indexing="ij"), axis=-1)
    flat = pts.transpose(2, 1, 0, 3).reshape(-1, 3)
    points = "POINTS 12 double\n" + "\n".join(" ".join(map(str, p)) for p in flat) + "\n"
    curvi = STRUCTURED_POINTS.replace("STRUCTURED_POINTS", "STRUCTURED_GRID").replace(
        "ORIGIN 1 2 3\nSPACING 0.5 1 2\n", points)
    (tmp_path / "s.vtk").write_text(curvi)
    back = hio.load(tmp_path / "s.vtk")
    assert isinstance(back, CurvilinearGrid) and back.dims == (3, 2, 2)
    np.testing.assert_array_equal(back.points, pts)
    want = CurvilinearGrid(pts, point_data={"f": grid.point_data["f"]}, cell_data={"c": grid.cell_data["c"]})
    np.testing.assert_array_equal(back.point_data["f"], want.point_data["f"])
    assert_same_image(back, want, "f")


# --------------------------------------------------------------------------------------
# Arrays
# --------------------------------------------------------------------------------------
def volume():
    return np.random.default_rng(3).random((5, 4, 3)).astype(np.float32)


def test_npy_is_memory_mapped_grid(tmp_path):
    path = tmp_path / "density.npy"
    np.save(path, volume())
    grid = hio.load(path, spacing=(0.5, 1, 2), origin=(1, 0, 0))
    want = RectilinearGrid.uniform((5, 4, 3), origin=(1, 0, 0), spacing=(0.5, 1, 2), point_data={"density": volume()})
    assert is_mapped(grid.point_data["density"])
    np.testing.assert_array_equal(grid.point_data["density"], volume())
    assert_same_image(grid, want)
    zyx = hio.load(path, order="zyx", field="rho")
    assert zyx.dims == (3, 4, 5) and zyx.point_data["rho"][2, 1, 0] == volume()[0, 1, 2]
    np.save(tmp_path / "vec.npy", np.zeros((2, 3, 4, 3)))
    assert hio.load(tmp_path / "vec.npy").point_data["vec"].shape == (2, 3, 4, 3)


def test_npy_point_list_is_not_a_grid(tmp_path):
    np.save(tmp_path / "pts.npy", np.zeros((100, 3)))
    with pytest.raises(ReadError, match=r"pts\.npy: array of shape \(100, 3\) is not a volume"):
        hio.load(tmp_path / "pts.npy")
    np.save(tmp_path / "thin.npy", np.zeros((1, 4, 4)))
    with pytest.raises(ReadError, match=r"thin\.npy: .* an axis of 1 node"):
        hio.load(tmp_path / "thin.npy")


def test_raw_volume(tmp_path):
    data = volume()  # (nz, ny, nx) = (5, 4, 3): x fastest on disk
    path = tmp_path / "ct.raw"
    data.astype(">f4").tofile(path)
    grid = hio.load(path, dims=(3, 4, 5), dtype=">f4")
    assert grid.dims == (3, 4, 5) and is_mapped(grid.point_data["ct"])
    np.testing.assert_array_equal(grid.point_data["ct"], data.transpose(2, 1, 0))
    want = RectilinearGrid.uniform((3, 4, 5), point_data={"ct": data}, order="zyx")
    assert_same_image(grid, want)
    xyz = hio.load(path, dims=(5, 4, 3), dtype=">f4", order="xyz")
    np.testing.assert_array_equal(xyz.point_data["ct"], data)
    with pytest.raises(ReadError, match=r"ct\.raw: 240 bytes, expected 3 x 4 x 4 x 4 = 192 bytes"):
        hio.load(path, dims=(3, 4, 4), dtype="f4")
    with pytest.raises(InvalidParameterError, match=r"dims = None: a \.raw file has no header"):
        hio.load(path, dtype="f4")
    with pytest.raises(InvalidParameterError, match=r"dtype = None"):
        hio.load(path, dims=(3, 4, 5))


# --------------------------------------------------------------------------------------
# Point clouds
# --------------------------------------------------------------------------------------
def cloud_data():
    rng = np.random.default_rng(4)
    positions = np.round(rng.random((40, 3)) * 8, 3)
    return positions, np.round(rng.random(40), 3)


def lammps_frame(step, positions, values, *, columns="id type x y z q", box="pp pp pp",
                 bounds=("0 8", "0 8", "0 8"), coords=None):
    coords = positions if coords is None else coords
    rows = "".join(f"{i + 1} {1 + i % 2} {num(p[0])} {num(p[1])} {num(p[2])} {num(v)}\n"
                   for i, (p, v) in enumerate(zip(coords, values)))
    return (f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{len(positions)}\nITEM: BOX BOUNDS {box}\n"
            + "\n".join(bounds) + f"\nITEM: ATOMS {columns}\n" + rows)


def test_lammps_frames(tmp_path):
    positions, q = cloud_data()
    path = tmp_path / "run.lammpstrj"
    path.write_text(lammps_frame(0, positions, q) + lammps_frame(100, positions + 1, q * 2))
    first = hio.load(path)
    np.testing.assert_array_equal(first.positions, positions)
    assert sorted(first.point_data) == ["id", "q", "type"]
    np.testing.assert_array_equal(first.point_data["q"], q)
    np.testing.assert_array_equal(first.point_data["id"], np.arange(1.0, 41.0))
    last = hio.load(path, frame=-1)
    np.testing.assert_array_equal(last.positions, positions + 1)
    assert last.read_notes == ["frame 1 of 2 (timestep 100)"]
    with pytest.raises(ReadError, match=r"run\.lammpstrj: frame 2 out of range; the file has 2 frames \(0\.\.1\)"):
        hio.load(path, frame=2)
    want = PointCloud(positions, {"id": np.arange(1.0, 41.0), "type": 1.0 + np.arange(40) % 2, "q": q})
    assert_same_image(first, want, "q")
    gz = tmp_path / "run.lammpstrj.gz"
    gz.write_bytes(gzip.compress(path.read_bytes()))
    np.testing.assert_array_equal(hio.load(gz, frame=1).positions, positions + 1)


def test_lammps_scaled_orthogonal_and_triclinic(tmp_path):
    positions, q = cloud_data()
    scaled = positions / 8
    path = tmp_path / "s.dump"
    path.write_text(lammps_frame(0, positions, q, columns="id type xs ys zs q", bounds=("0 8", "-1 7", "2 10"),
                                 coords=scaled))
    cloud = hio.load(path)
    np.testing.assert_allclose(cloud.positions, scaled * 8 + [0, -1, 2], rtol=0, atol=1e-12)
    assert "positions from the scaled columns xs ys zs and the orthogonal box" in cloud.read_notes
    # triclinic: xy = 1, xz = -2, yz = 0.5 on the cell [0, 8] x [0, 6] x [0, 4]; LAMMPS writes the bounding box
    xy, xz, yz = 1.0, -2.0, 0.5
    bounds = (f"{0 + min(0, xy, xz, xy + xz)} {8 + max(0, xy, xz, xy + xz)} {xy}",
              f"{0 + min(0, yz)} {6 + max(0, yz)} {xz}", f"0 4 {yz}")
    path.write_text(lammps_frame(0, positions, q, columns="id type xs ys zs q", box="xy xz yz pp pp pp",
                                 bounds=bounds, coords=scaled))
    s, t, u = scaled.T
    expected = np.stack([s * 8 + t * xy + u * xz, t * 6 + u * yz, u * 4], axis=1)
    np.testing.assert_allclose(hio.load(path).positions, expected, rtol=0, atol=1e-12)


def test_lammps_unwrapped_and_text_columns(tmp_path):
    path = tmp_path / "u.lammpstrj"
    path.write_text("ITEM: UNITS\nreal\nITEM: TIMESTEP\n5\nITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS pp pp pp\n"
                    "0 1\n0 1\n0 1\nITEM: ATOMS id element xu yu zu\n1 C 0 0 0\n2 O 1 0 0\n3 C 0 1 0\n")
    cloud = hio.load(path)
    assert cloud.point_data["element"].tolist() == [0.0, 1.0, 0.0]
    assert cloud.read_notes == ["frame 0 of 1 (timestep 5)", "positions from the columns xu yu zu",
                                "text column 'element' stored as codes 0..1 for C, O"]


def test_lammps_strict(tmp_path):
    positions, q = cloud_data()
    text = lammps_frame(0, positions, q)
    lines = text.splitlines(keepends=True)
    path = tmp_path / "bad.lammpstrj"
    path.write_text("".join(lines[:12]) + "13 1 0.5 0.5\n" + "".join(lines[13:]))
    with pytest.raises(ReadError, match=r"bad\.lammpstrj: line 13: 4 columns, expected 6 \(id type x y z q\)"):
        hio.load(path)
    path.write_text("".join(lines[:12]) + "13 1 0.5 0.5 abc 1\n" + "".join(lines[13:]))
    with pytest.raises(ReadError, match=r"line 13: column 'z' = 'abc', expected a number"):
        hio.load(path)
    path.write_text("".join(lines[:20]))
    with pytest.raises(ReadError, match=r"bad\.lammpstrj: expected 40 rows from line 10, found 11"):
        hio.load(path)


def test_xyz_plain_and_frames(tmp_path):
    positions, q = cloud_data()
    elements = np.where(np.arange(40) % 3, "H", "O")

    def frame(p):
        rows = (f"{e} {num(a)} {num(b)} {num(c)} {num(v)}\n" for e, (a, b, c), v in zip(elements, p, q))
        return "40\nframe\n" + "".join(rows)

    path = tmp_path / "traj.xyz"
    path.write_text(frame(positions) + frame(positions * 2))
    cloud = hio.load(path, frame=1)
    np.testing.assert_array_equal(cloud.positions, positions * 2)
    np.testing.assert_array_equal(cloud.point_data["column5"], q)
    assert cloud.point_data["element"].tolist() == [1.0 if e == "O" else 0.0 for e in elements]
    assert cloud.read_notes == ["frame 1 of 2", "text column 'element' stored as codes 0..1 for H, O"]
    want = PointCloud(positions * 2, {"element": cloud.point_data["element"], "column5": q})
    assert_same_image(cloud, want, "column5")
    path.write_text(frame(positions)[:-30])
    with pytest.raises(ReadError, match=r"traj\.xyz: frame 0 \(line 1\) has 40 atoms, but the file ends at line 41"):
        hio.load(path)


def test_extended_xyz(tmp_path):
    path = tmp_path / "a.extxyz"
    path.write_text('2\nLattice="5 0 0 0 5 0 0 0 5" Properties=species:S:1:pos:R:3:forces:R:3:fixed:L:1 pbc="T T T"\n'
                    "Si 0 0 0 0.1 0.2 0.3 T\nO 1 2 3 -0.1 -0.2 -0.3 F\n")
    cloud = hio.load(path)
    assert cloud.positions.tolist() == [[0, 0, 0], [1, 2, 3]]
    assert cloud.point_data["forces"].tolist() == [[0.1, 0.2, 0.3], [-0.1, -0.2, -0.3]]
    assert cloud.point_data["fixed"].tolist() == [1.0, 0.0]
    assert cloud.point_data["species"].tolist() == [1.0, 0.0]
    path.write_text("2\nProperties=species:S:1:pos:R:3\nSi 0 0 0\nO 1 2\n")
    with pytest.raises(ReadError, match=r"a\.extxyz: line 4: 3 columns, expected 4"):
        hio.load(path)


def test_csv(tmp_path):
    positions, q = cloud_data()
    path = tmp_path / "probe.csv"
    rows = "".join(f"{num(v)},{num(a)},{num(b)},{num(c)},n{i}\n" for i, ((a, b, c), v) in enumerate(zip(positions, q)))
    path.write_text('"T","Points:0","Points:1","Points:2","label"\n' + rows)
    cloud = hio.load(path)
    np.testing.assert_array_equal(cloud.positions, positions)
    np.testing.assert_array_equal(cloud.point_data["T"], q)
    assert cloud.read_notes == ["text column 'label' skipped"]
    assert_same_image(cloud, PointCloud(positions, {"T": q}))
    named = tmp_path / "named.csv.gz"
    named.write_bytes(gzip.compress(("A,B,C,T\n" + "".join(f"{num(a)},{num(b)},{num(c)},{num(v)}\n" for (a, b, c), v in
                                                           zip(positions, q))).encode()))
    cloud = hio.load(named, columns={"x": "C", "y": "B", "z": "A"})
    np.testing.assert_array_equal(cloud.positions, positions[:, ::-1])
    with pytest.raises(ReadError, match=r"named\.csv\.gz: line 1: no x, y, z \(or Points:0\.\.2\) columns"):
        hio.load(named)
    path.write_text("x,y,z,T\n0,0,0,1\n1,1,oops,2\n")
    with pytest.raises(ReadError, match=r"probe\.csv: line 3: column 'z' = 'oops', expected a number"):
        hio.load(path)


# --------------------------------------------------------------------------------------
# HDF5 and .npz
# --------------------------------------------------------------------------------------
def test_hdf5_grid_and_cloud(tmp_path):
    path = tmp_path / "sim.h5"
    positions, q = cloud_data()
    with h5py.File(path, "w") as f:
        f["rho"] = volume()
        f["T"] = volume() * 2
        f["rho"].attrs["spacing"] = [0.5, 0.5, 0.25]
        f["rho"].attrs["origin"] = [1.0, 2.0, 3.0]
        group = f.create_group("particles")
        group["pos"] = positions
        group["q"] = q
        group["box"] = [8.0, 8.0]
    grid = hio.load(path)
    want = RectilinearGrid.uniform((5, 4, 3), origin=(1, 2, 3), spacing=(0.5, 0.5, 0.25),
                                   point_data={"rho": volume(), "T": volume() * 2})
    assert sorted(grid.point_data) == ["T", "rho"] and grid.bounds == want.bounds
    np.testing.assert_array_equal(grid.point_data["rho"], volume())
    assert_same_image(grid, want, "rho")
    one = hio.load(path, dataset="/T", field="temperature", spacing=(1, 1, 1))
    assert list(one.point_data) == ["temperature"] and one.bounds == (0.0, 4.0, 0.0, 3.0, 0.0, 2.0)
    cloud = hio.load(path, dataset="particles")
    np.testing.assert_array_equal(cloud.positions, positions)
    np.testing.assert_array_equal(cloud.point_data["q"], q)
    assert cloud.read_notes == ["/particles/box (shape (2,) dtype float64) is not a per-point field of the 40 "
                                "points: skipped"]
    with pytest.raises(ReadError, match=r"sim\.h5: no dataset or group 'nope'"):
        hio.load(path, dataset="nope")


def test_hdf5_without_convention(tmp_path):
    path = tmp_path / "odd.h5"
    with h5py.File(path, "w") as f:
        f["table"] = np.zeros((4, 5))
    with pytest.raises(ReadError, match=r"odd\.h5: / has no \(N, 3\) positions dataset .* holds table \(4, 5\)"):
        hio.load(path)


def test_npz_delegates_and_filters_fields(tmp_path):
    path = tmp_path / "m.npz"
    save_npz(path, expected_mesh())
    mesh = hio.load(path, field="v")
    assert list(mesh.point_data) == ["v"] and mesh.cell_data == {} and mesh.read_notes == []
    with pytest.raises(FieldError, match=r"m\.npz: field 'T' not found; the file has 'f', 'v', 'c'"):
        hio.load(path, field="T")


# --------------------------------------------------------------------------------------
# Dispatch, options and damaged files
# --------------------------------------------------------------------------------------
def test_dispatch_errors(tmp_path):
    (tmp_path / "a.txt").write_text("x")
    with pytest.raises(ReadError, match=r"a\.txt: unknown file extension \.txt; hybridvr reads \.vtu"):
        hio.load(tmp_path / "a.txt")
    with pytest.raises(ReadError, match=r"nothere\.vtu: no such file"):
        hio.load(tmp_path / "nothere.vtu")
    (tmp_path / "a.npy.gz").write_bytes(b"")
    with pytest.raises(ReadError, match=r"compressed npy files are not supported"):
        hio.load(tmp_path / "a.npy.gz")
    np.save(tmp_path / "a.npy", volume())
    with pytest.raises(InvalidParameterError, match=r"columns= does not apply to npy files \(a\.npy\)"):
        hio.load(tmp_path / "a.npy", columns=("a", "b", "c"))
    with pytest.raises(ReadError, match=r"a\.npy: frame 1 out of range; the file has 1 frame \(0\.\.0\)"):
        hio.load(tmp_path / "a.npy", frame=1)
    (tmp_path / "data.txt").write_text("x,y,z\n0,0,0\n")
    assert hio.load(tmp_path / "data.txt", format="csv").num_points == 1
    assert hio.format_of("A.VTU").name == "vtu"


def test_field_selection(tmp_path):
    path = tmp_path / "m.vtu"
    meshio.write(path, to_meshio(*mixed_mesh()))
    mesh = hio.load(path, field="v:x")
    assert list(mesh.point_data) == ["v"] and mesh.cell_data == {}
    assert list(hio.load(path, field=["f", "c"]).cell_data) == ["c"]
    with pytest.raises(FieldError, match=r"m\.vtu: field 'T' not found; the file has 'f', 'v', 'c'"):
        hio.load(path, field="T")


def _write_all(folder):
    """One good file of every format, by the library that owns it: name -> extra load options."""
    positions, q = cloud_data()
    points, cells, point_data, cell_data = mixed_mesh()
    mesh = to_meshio(points, cells, point_data, cell_data)
    meshio.write(folder / "m.vtu", mesh)
    meshio.write(folder / "m.vtk", mesh)
    meshio.write(folder / "m.msh", to_meshio(points, cells, {}, {}), file_format="gmsh22", binary=False)
    np.save(folder / "v.npy", volume())
    save_npz(folder / "m.npz", expected_mesh())
    (folder / "c.lammpstrj").write_text(lammps_frame(0, positions, q))
    (folder / "c.xyz").write_text("40\n\n" + "".join(f"C {num(a)} {num(b)} {num(c)}\n" for a, b, c in positions))
    (folder / "c.csv").write_text("x,y,z,q\n" + "".join(f"{num(a)},{num(b)},{num(c)},{num(v)}\n" for (a, b, c), v in
                                                        zip(positions, q)))
    written = {name: {} for name in ("m.vtu", "m.vtk", "m.msh", "v.npy", "m.npz", "c.lammpstrj", "c.xyz", "c.csv")}
    try:
        import h5py
    except ImportError:
        return written
    with h5py.File(folder / "v.h5", "w") as f:
        f["rho"] = np.random.default_rng(5).random((20, 20, 20))
    meshio.write(folder / "m.xdmf", mesh, data_format="XML")
    written.update({"v.h5": {}, "m.xdmf": {}})
    return written


def test_truncated_files_are_read_errors(tmp_path):
    for name, options in _write_all(tmp_path).items():
        path = tmp_path / name
        hio.load(path, **options)  # the good file reads
        data = path.read_bytes()
        cut = len(data) // 2
        if name == "c.csv":  # a CSV cut at a line end is a valid, shorter table: cut inside a line
            cut = data.rfind(b",", 0, cut)
        path.write_bytes(data[:cut])
        with pytest.raises(ReadError, match=rf"{name.replace('.', '[.]')}"):
            hio.load(path, **options)


def test_random_bytes_are_read_errors(tmp_path):
    rng = np.random.default_rng(6)
    for name in ("r.vtu", "r.vtk", "r.msh", "r.xdmf", "r.exo", "r.npy", "r.npz", "r.h5", "r.lammpstrj",
                 "r.xyz", "r.csv", "r.csv.gz", "r.vtk.gz"):
        path = tmp_path / name
        path.write_bytes(rng.integers(0, 256, 3000, dtype=np.uint8).tobytes())
        try:
            hio.load(path)
        except MissingDependencyError:
            continue
        except ReadError as exc:
            assert str(exc).startswith(str(path)), str(exc)
        else:
            raise AssertionError(f"{name}: random bytes were read")


def test_content_must_match_extension(tmp_path):
    meshio.write(tmp_path / "real.vtk", to_meshio(*mixed_mesh()))
    os.replace(tmp_path / "real.vtk", tmp_path / "fake.vtu")
    with pytest.raises(ReadError, match=r"fake\.vtu: not a VTK XML unstructured grid .*: the content is a legacy VTK "
                                        r"file .*; read it with --format vtk \(format='vtk'\), or rename it to \.vtk$"):
        hio.load(tmp_path / "fake.vtu")
    (tmp_path / "fake.lammpstrj").write_text("3\ncomment\nC 0 0 0\n")
    with pytest.raises(ReadError, match=r"fake\.lammpstrj: does not start with 'ITEM: TIMESTEP'"):
        hio.load(tmp_path / "fake.lammpstrj")


def test_missing_meshio_names_the_extra(tmp_path, monkeypatch):
    path = tmp_path / "m.vtu"
    meshio.write(path, to_meshio(*mixed_mesh()))
    monkeypatch.setitem(sys.modules, "meshio", None)
    with pytest.raises(MissingDependencyError, match=r'needs the meshio package.*pip install "hybridvr\[io\]"'):
        hio.load(path)


def test_missing_h5py_names_the_extra(tmp_path, monkeypatch):
    path = tmp_path / "v.h5"
    path.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes(100))
    monkeypatch.setitem(sys.modules, "h5py", None)
    with pytest.raises(MissingDependencyError, match=r'HDF5 files needs the h5py package.*"hybridvr\[io\]"'):
        hio.load(path)
