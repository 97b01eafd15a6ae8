"""What a user is told: content that does not match the extension names what it is and
the --format that reads it, an .npz of another program, misspelt field names, and the
default field (never an identifier column when a physical field exists)."""

import gzip
import shutil

import h5py
import meshio
import numpy as np
import pytest
import pyvista as pv

from _cli import messages

import hybridvr
from hybridvr.cli import main
from hybridvr.demo import demo_grid, demo_tets
from hybridvr.errors import FieldError, ReadError
from hybridvr.io._content import describe
from hybridvr.mesh import default_field, is_bookkeeping

KW = dict(width=24, height=20, samples=16)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("messages")
    grid = demo_grid(6)
    image = pv.ImageData(dimensions=grid.dims, spacing=(0.4,) * 3)
    image.point_data["density"] = grid.point_data["density"].ravel(order="F")
    image.save(folder / "grid.vti")  # VTK's writer: <VTKFile type="ImageData" ... header_type="UInt32">
    d = demo_tets(n=3)
    meshio.write(folder / "tets.vtk", meshio.Mesh(d["points"], [("tetra", d["tetra"])], point_data=d["point_data"]))
    np.save(folder / "rho.npy", grid.point_data["density"])
    with h5py.File(folder / "rho.h5", "w") as f:
        f["rho"] = grid.point_data["density"]
    return folder


def _renamed(files, name, new, tmp_path):
    shutil.copy(files / name, tmp_path / new)
    return tmp_path / new


@pytest.mark.parametrize("original, renamed, content, fmt", [
    ("grid.vti", "grid.vtu", r'a VTK XML ImageData file \(<VTKFile type="ImageData">\)', "vti"),
    ("grid.vti", "grid.vtr", r'a VTK XML ImageData file \(<VTKFile type="ImageData">\)', "vti"),
    ("tets.vtk", "tets.vtu", r"a legacy VTK file \('# vtk DataFile Version'\)", "vtk"),
    ("rho.npy", "rho.h5", r"a NumPy \.npy array", "npy"),
    ("rho.h5", "rho.npz", r"an HDF5 file", "hdf5"),
    ("rho.npy", "rho.nii", r"a NumPy \.npy array", "npy"),
    ("grid.vti", "grid.npy", r'a VTK XML ImageData file \(<VTKFile type="ImageData">\)', "vti"),
])
def test_content_of_another_format_is_named_with_the_format_that_reads_it(files, tmp_path, original, renamed,
                                                                         content, fmt):
    path = _renamed(files, original, renamed, tmp_path)
    with pytest.raises(ReadError, match=rf"{renamed.replace('.', '[.]')}: not .*: the content is {content}; "
                                        rf"read it with --format {fmt} \(format='{fmt}'\), or rename it to \.\w+$"):
        hybridvr.load(path)
    want = hybridvr.load(files / original)
    got = hybridvr.load(path, format=fmt)  # the suggestion works
    assert type(got) is type(want) and list(got.point_data) == list(want.point_data)


def test_a_renamed_vti_is_not_reported_by_its_header_type(files, tmp_path):
    path = _renamed(files, "grid.vti", "grid.vtu", tmp_path)
    assert b'header_type="UInt32"' in path.read_bytes()[:400]  # the attribute the old message named
    with pytest.raises(ReadError, match="ImageData") as caught:
        hybridvr.load(path)
    assert "UInt32" not in str(caught.value)


def test_gzip_content_says_gzip_and_how_to_name_it(files, tmp_path):
    packed = tmp_path / "tets.vtk"
    packed.write_bytes(gzip.compress((files / "tets.vtk").read_bytes()))
    with pytest.raises(ReadError, match=r"tets\.vtk: not a legacy VTK file .*: the content is gzip-compressed data "
                                        r"\(a legacy VTK file .* inside\); compressed files are read when their "
                                        r"name ends in \.gz: name it \*\.vtk\.gz$"):
        hybridvr.load(packed)
    shutil.move(packed, tmp_path / "tets.vtk.gz")
    assert hybridvr.load(tmp_path / "tets.vtk.gz").num_cells == hybridvr.load(files / "tets.vtk").num_cells
    bin_packed = tmp_path / "rho.npy"
    bin_packed.write_bytes(gzip.compress((files / "rho.npy").read_bytes()))
    with pytest.raises(ReadError, match=r"rho\.npy: not an \.npy file .*gzip-compressed data \(a NumPy \.npy array "
                                        r"inside\); .*decompress it \(gunzip\)$"):
        hybridvr.load(bin_packed)


def test_content_no_format_reads_is_described_without_a_suggestion(tmp_path):
    (tmp_path / "atoms.npy").write_text("x,y,z\n0,0,0\n")
    with pytest.raises(ReadError, match=r"atoms\.npy: not an \.npy file .*: the content is text starting with "
                                        r"'x,y,z\\n0,0,0\\n'$"):
        hybridvr.load(tmp_path / "atoms.npy")
    (tmp_path / "dump.lammpstrj").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    with pytest.raises(ReadError, match=r"dump\.lammpstrj: not a LAMMPS text dump .*: the content is a PNG image$"):
        hybridvr.load(tmp_path / "dump.lammpstrj")


def test_describe_names_each_kind_of_content():
    assert describe(b'<?xml version="1.0"?><VTKFile type="PUnstructuredGrid" version="1.0">') == \
        ('a VTK XML PUnstructuredGrid file (<VTKFile type="PUnstructuredGrid">)', "pvtu")
    assert describe(b"ITEM: TIMESTEP\n0\n")[1] == "lammps"
    assert describe(b"$MeshFormat\n4.1 0 8\n")[1] == "gmsh"
    assert describe(b"CDF\x01\x00")[1] == "exodus"
    assert describe(b"PK\x03\x04")[1] == "npz"
    assert describe(b"")[0] == "empty"


def test_cli_names_the_content_and_the_format_option(files, tmp_path, capsys):
    path = _renamed(files, "grid.vti", "grid.vtu", tmp_path)
    assert main(["render", str(path), "--size", "24x20", "-o", str(tmp_path / "x.png")]) == 2
    err = messages(capsys.readouterr().err)  # not the progress lines
    assert len(err) == 1 and 'a VTK XML ImageData file (<VTKFile type="ImageData">)' in err[0], err
    assert "read it with --format vti" in err[0]
    assert main(["render", str(path), "--format", "vti", "--size", "24x20", "-o", str(tmp_path / "x.png")]) == 0


# --------------------------------------------------------------------------------------
# .npz files of other programs
# --------------------------------------------------------------------------------------
def test_an_npz_without_kind_or_points_is_not_a_hybridvr_npz(tmp_path, capsys):
    np.savez(tmp_path / "weights.npz", w=np.zeros(3), b=np.ones(2))
    with pytest.raises(ReadError, match=r"weights\.npz is not a hybridvr \.npz file: it has no 'kind' entry and no "
                                        r"'points' array \(it holds 'b', 'w'\)"):
        hybridvr.load(tmp_path / "weights.npz")
    assert main(["render", str(tmp_path / "weights.npz")]) == 2
    assert "is not a hybridvr .npz file" in capsys.readouterr().err
    # the original layout (points and cell blocks, no kind) still reads
    d = demo_tets(n=2)
    np.savez(tmp_path / "mesh.npz", points=d["points"], tetra=d["tetra"])
    assert hybridvr.load(tmp_path / "mesh.npz").num_cells == len(d["tetra"])


# --------------------------------------------------------------------------------------
# Misspelt fields
# --------------------------------------------------------------------------------------
def _mesh():
    d = demo_tets(n=3)
    n = len(d["points"])
    return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]},
                                     point_data={"T": np.linspace(0, 1, n), "Temp": np.linspace(1, 2, n),
                                                 "rho": np.ones(n)})


@pytest.mark.parametrize("spec, hint", [("temp", "'Temp'"), ("t", "'T'"), ("rh0", "'rho'"), ("Rho:x", "'rho'")])
def test_render_suggests_the_closest_field_names(spec, hint):
    with pytest.raises(FieldError, match=rf"^field '{spec.partition(':')[0]}' not found \(did you mean {hint}\?\); "
                                         r"the data has 'T', 'Temp', 'rho'$"):
        hybridvr.render(_mesh(), spec, **KW)


def test_nothing_close_gives_no_suggestion():
    with pytest.raises(FieldError, match=r"^field 'velocity' not found; the data has 'T', 'Temp', 'rho'$"):
        hybridvr.render(_mesh(), "velocity", **KW)


def test_readers_suggest_the_closest_field_names(files, tmp_path):
    with pytest.raises(FieldError, match=r"grid\.vti: .*field 'densty' not found \(did you mean 'density'\?\); "
                                         r"the file has 'density'"):
        hybridvr.load(files / "grid.vti", field="densty")
    with pytest.raises(FieldError, match=r"tets\.vtk: field 'Density' not found \(did you mean 'density'\?\)"):
        hybridvr.load(files / "tets.vtk", field="Density")


# --------------------------------------------------------------------------------------
# The default field
# --------------------------------------------------------------------------------------
LAMMPS_DUMP = """ITEM: TIMESTEP
100
ITEM: NUMBER OF ATOMS
4
ITEM: BOX BOUNDS pp pp pp
0 2
0 2
0 2
ITEM: ATOMS id type mol x y z c_pe vx
1 1 1 0.5 0.5 0.5 -3.54 0.1
2 1 1 1.5 0.5 0.5 -3.51 -0.2
3 2 2 0.5 1.5 1.5 -3.47 0.3
4 2 2 1.5 1.5 1.5 -3.60 0.0
"""


def test_default_field_of_a_lammps_dump_is_the_first_physical_column(tmp_path):
    path = tmp_path / "atoms.lammpstrj"
    path.write_text(LAMMPS_DUMP)
    cloud = hybridvr.load(path)
    assert list(cloud.point_data)[:3] == ["id", "type", "mol"]  # what a first-field rule would take
    assert default_field(cloud.point_data) == "c_pe"
    assert cloud.field(None).name == "c_pe"
    default = hybridvr.render(cloud, **KW).rgba
    assert default.tobytes() == hybridvr.render(cloud, "c_pe", **KW).rgba.tobytes()
    assert default.tobytes() != hybridvr.render(cloud, "id", **KW).rgba.tobytes()


@pytest.mark.parametrize("point_data, cell_data, expected", [
    ({"vtkOriginalPointIds": 0, "vtkGhostType": 0, "pressure": 0}, {}, "pressure"),
    ({"GlobalNodeId": 0}, {"ObjectId": 0, "ElementBlockIds": 0, "stress": 0}, "stress"),
    ({}, {"gmsh:physical": 0, "gmsh:geometrical": 0, "medit:ref": 0, "heat": 0}, "heat"),
    ({"proc": 0, "ix": 0, "iy": 0, "iz": 0, "element_id": 0, "block_id": 0, "index": 0, "fluid": 0}, {}, "fluid"),
    ({}, {"volume_id": 0}, "volume_id"),  # nothing physical: the first field
    ({}, {}, None),
])
def test_default_field_skips_identifier_and_bookkeeping_columns(point_data, cell_data, expected):
    assert default_field(point_data, cell_data) == expected


def test_physical_names_that_end_like_ids_are_not_bookkeeping():
    assert not any(is_bookkeeping(n) for n in ("fluid", "void_fraction", "solid", "liquid", "T", "c_pe", "density"))
