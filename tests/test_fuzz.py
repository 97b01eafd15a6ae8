"""Fuzzing the public boundary: the readers (``hybridvr.load``) and ``render`` with the
four data kinds, fed random and mutated input.

The rule every case checks: the call gives a data object (readers) or a finite image
with alpha in [0, 1] (render), or raises a ``hybridvr.errors.HybridVRError``. Any other
exception type fails the test; a crash kills the run and a hang ends at the
pytest-timeout. Examples are derandomized (the same ones every run, so CI is
reproducible) and nothing is stored between runs (``database=None``).
"""

import gzip
import io
import itertools
import os
import re

import h5py
import meshio
import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import hybridvr
from hybridvr import Camera, CurvilinearGrid, PointCloud, RectilinearGrid, UnstructuredMesh
from hybridvr.errors import HybridVRError, MissingDependencyError
from hybridvr.mesh import CELL_BLOCKS
from hybridvr.parallel import SimulatedComm
from hybridvr.npz import save_npz


# The thread method: a timeout ends the whole run with every thread's stack. The signal
# method raises inside the test, which Hypothesis takes for a failing example and shrinks.
# Absurd values (1e308, 1e-300) overflow in numpy on their way to a clear error: expected.
pytestmark = [pytest.mark.timeout(120, method="thread"), pytest.mark.filterwarnings("ignore::RuntimeWarning")]

#: Examples per test (more for a longer hunt); the whole file runs in well under a minute.
EXAMPLES = int(os.environ.get("HYBRIDVR_FUZZ_EXAMPLES", "40"))
#: Shrink failing examples (HYBRIDVR_FUZZ_SHRINK=0 reports the first one found, faster).
PHASES = [Phase.explicit, Phase.reuse, Phase.generate] + [Phase.shrink] * (os.environ.get("HYBRIDVR_FUZZ_SHRINK") != "0")


def fuzz(examples=EXAMPLES):
    return settings(derandomize=True, deadline=None, database=None, max_examples=examples, print_blob=True,
                    phases=PHASES, suppress_health_check=list(HealthCheck))


DATA_KINDS = (UnstructuredMesh, RectilinearGrid, CurvilinearGrid, PointCloud)


def check_image(result, width, height):
    rgba = result.rgba
    assert rgba.shape == (height, width, 4)
    assert np.isfinite(rgba).all(), "non-finite values in the image"
    alpha = rgba[..., 3]
    assert (alpha >= 0).all() and (alpha <= 1).all(), f"alpha outside [0, 1]: {alpha.min()} .. {alpha.max()}"


def render_or_error(make, **options):
    """Build the data with `make()` (may raise HybridVRError) and render it tiny; the
    result is a finite image, or the HybridVRError is returned."""
    width, height = options.setdefault("width", 4), options.setdefault("height", 3)
    options.setdefault("samples", 4)
    ranks = options.pop("comm", None)
    try:
        data = make()
        camera = options.pop("camera", None)
        if callable(camera):
            camera = camera(data)
        result = hybridvr.render(data, camera=camera, **options)
    except HybridVRError as exc:
        return exc
    check_image(result, width, height)
    if ranks is not None:  # split into pieces: the same image, or (too few elements to split) an error
        try:
            parallel = hybridvr.render(data, camera=camera, comm=SimulatedComm(ranks), **options)
        except HybridVRError:
            pass
        else:
            check_image(parallel, width, height)
            kernel = options.get("sampler") == "kernel" or isinstance(data, PointCloud)
            if kernel:  # sums of kernel weights in another order: the same within 1/255 (docs/architecture.md)
                def premultiplied(rgba):
                    return np.concatenate([rgba[..., :3] * rgba[..., 3:], rgba[..., 3:]], axis=-1)
                assert np.abs(premultiplied(parallel.rgba) - premultiplied(result.rgba)).max() <= 1 / 255
            else:  # raster and direct: byte-identical
                assert parallel.rgba.tobytes() == result.rgba.tobytes(), f"{ranks} ranks give another image"
    return result


# --------------------------------------------------------------------------------------
# Readers: valid files, written with the library that owns the format or by hand
# --------------------------------------------------------------------------------------
def _mesh():
    """Two unit cubes: a hexahedron and a split into a wedge, a pyramid and a tet
    (meshio node order), with a point scalar, a point vector and a cell field."""
    x, y, z = np.meshgrid(np.arange(3.0), np.arange(2.0), np.arange(2.0), indexing="ij")
    points = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)

    def n(i, j, k):
        return i * 4 + j * 2 + k

    cells = [("hexahedron", [[n(0, 0, 0), n(1, 0, 0), n(1, 1, 0), n(0, 1, 0),
                              n(0, 0, 1), n(1, 0, 1), n(1, 1, 1), n(0, 1, 1)]]),
             ("wedge", [[n(1, 0, 0), n(1, 1, 1), n(1, 1, 0), n(2, 0, 0), n(2, 1, 1), n(2, 1, 0)]]),
             ("pyramid", [[n(1, 0, 0), n(1, 0, 1), n(2, 0, 1), n(2, 0, 0), n(1, 1, 1)]]),
             ("tetra", [[n(2, 0, 0), n(2, 0, 1), n(2, 1, 1), n(1, 1, 1)]])]
    point_data = {"f": points @ [1.0, 2.0, 3.0], "v": points * [1.0, -1.0, 0.5]}
    cell_data = {"c": [[1.0], [2.0], [3.0], [4.0]]}
    return meshio.Mesh(points, cells, point_data=point_data, cell_data=cell_data)


def _meshio_bytes(folder, name, **options):
    path = folder / name
    mesh = _mesh()
    ascii_gmsh = name.endswith(".msh") and not options.get("binary", True)
    if name.endswith(".msh"):  # meshio's Gmsh writer and reader disagree on cell data of mixed blocks
        mesh.cell_data = {}
    if ascii_gmsh:  # and meshio 5.3 writes numpy 2 scalars' repr into ASCII node data: add it by hand
        values = mesh.point_data.pop("f")
        mesh.point_data.clear()
    meshio.write(path, mesh, **options)
    if ascii_gmsh:
        rows = "".join(f"{i + 1} {v!r}\n" for i, v in enumerate(values.tolist()))
        with open(path, "a") as stream:
            stream.write(f'$NodeData\n1\n"f"\n1\n0.0\n3\n0\n1\n{len(values)}\n{rows}$EndNodeData\n')
    return path.read_bytes()


_STRUCTURED_POINTS = """# vtk DataFile Version 3.0
grid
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


def _structured_grid():
    pts = np.stack(np.meshgrid([0.0, 1, 3], [0.0, 1], [0.0, 5], indexing="ij"), axis=-1).transpose(2, 1, 0, 3)
    points = "POINTS 12 double\n" + "\n".join(" ".join(map(str, p)) for p in pts.reshape(-1, 3)) + "\n"
    return _STRUCTURED_POINTS.replace("STRUCTURED_POINTS", "STRUCTURED_GRID").replace(
        "ORIGIN 1 2 3\nSPACING 0.5 1 2\n", points)


def _npy_bytes():
    buffer = io.BytesIO()
    np.save(buffer, np.random.default_rng(1).random((3, 4, 2)).astype(np.float32))
    return buffer.getvalue()


def _h5_bytes(folder, name, cloud):
    path = folder / name
    rng = np.random.default_rng(2)
    with h5py.File(path, "w") as f:
        if cloud:
            group = f.create_group("particles") if cloud == "group" else f
            group["positions"] = rng.random((6, 3))
            group["mass"] = rng.random(6)
            group["velocity"] = rng.random((6, 3))
        else:
            f["rho"] = rng.random((3, 2, 4))
            f["T"] = rng.random((3, 2, 4)).astype(np.float32)
            f["rho"].attrs["spacing"] = [0.5, 0.5, 0.25]
            f["rho"].attrs["origin"] = [1.0, 2.0, 3.0]
    return path.read_bytes()


def _lammps():
    frame = ("ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n4\nITEM: BOX BOUNDS pp pp pp\n0 2\n0 2\n0 2\n"
             "ITEM: ATOMS id type {c} q\n1 1 0.25 0.5 0.5 1.5\n2 2 0.75 0.5 0.5 -1\n3 1 0.5 0.25 0.75 0\n"
             "4 2 0.5 0.75 0.25 2\n")
    return frame.format(step=0, c="xs ys zs") + frame.format(step=10, c="x y z")


_XYZ = ("3\nwater\nO 0.0 0.0 0.0 1.5\nH 0.76 0.59 0.0 -1\nH -0.76 0.59 0.0 0.25\n"
        "3\nwater again\nO 0.0 0.0 0.1 1.5\nH 0.76 0.59 0.1 -1\nH -0.76 0.59 0.1 0.25\n")
_EXTXYZ = ('2\nLattice="5 0 0 0 5 0 0 0 5" Properties=species:S:1:pos:R:3:forces:R:3:fixed:L:1 pbc="T T T"\n'
           "Si 0 0 0 0.1 0.2 0.3 T\nO 1 2 3 -0.1 -0.2 -0.3 F\n")
_CSV = ('"T","Points:0","Points:1","Points:2","label"\n1.5,0,0,0,a\n2,1,0,0,b\n-3,0,1,0,c\n0.25,0,0,1,d\n'
        "7,1,1,1,e\n")


def _npz_bytes(folder, name, data):
    path = folder / name
    save_npz(path, data)
    return path.read_bytes()


def _base_files(folder):
    """name -> (extension, content, load options) of one valid file per format and variant."""
    rng = np.random.default_rng(3)
    raw = rng.random((2, 3, 4)).astype("<f4")  # x fastest: 4 x 3 x 2 nodes
    grid = RectilinearGrid([0.0, 1, 3], [0.0, 0.5], [0.0, 1, 2, 4], point_data={"g": rng.random((3, 2, 4))})
    cloud = PointCloud(rng.random((7, 3)), {"m": rng.random(7)}, radius=0.3)
    curvi = CurvilinearGrid(rng.random((2, 3, 2, 3)) * 0.2 + np.stack(np.meshgrid(
        np.arange(2.0), np.arange(3.0), np.arange(2.0), indexing="ij"), axis=-1), point_data={"p": np.arange(12.0)})
    mesh = hybridvr.io.from_meshio(_mesh())
    return {
        "vtu-binary": (".vtu", _meshio_bytes(folder, "b.vtu"), {}),
        "vtu-ascii": (".vtu", _meshio_bytes(folder, "a.vtu", binary=False), {}),
        "vtk-ascii": (".vtk", _meshio_bytes(folder, "a.vtk", binary=False), {}),
        "vtk-binary": (".vtk", _meshio_bytes(folder, "b.vtk"), {}),
        "vtk-structured-points": (".vtk", _STRUCTURED_POINTS.encode(), {}),
        "vtk-structured-grid": (".vtk", _structured_grid().encode(), {}),
        "msh-ascii": (".msh", _meshio_bytes(folder, "a.msh", file_format="gmsh22", binary=False), {}),
        "msh-binary": (".msh", _meshio_bytes(folder, "b.msh", file_format="gmsh22", binary=True), {}),
        "npy": (".npy", _npy_bytes(), {}),
        "raw": (".raw", raw.tobytes(), {"dims": (4, 3, 2), "dtype": "<f4"}),
        "h5-cloud": (".h5", _h5_bytes(folder, "c.h5", cloud=True), {}),
        "h5-volume": (".h5", _h5_bytes(folder, "v.h5", cloud=False), {}),
        "lammps": (".lammpstrj", _lammps().encode(), {}),
        "xyz": (".xyz", _XYZ.encode(), {}),
        "extxyz": (".extxyz", _EXTXYZ.encode(), {}),
        "csv": (".csv", _CSV.encode(), {}),
        "npz-unstructured": (".npz", _npz_bytes(folder, "u.npz", mesh), {}),
        "npz-rectilinear": (".npz", _npz_bytes(folder, "r.npz", grid), {}),
        "npz-points": (".npz", _npz_bytes(folder, "p.npz", cloud), {}),
        "npz-curvilinear": (".npz", _npz_bytes(folder, "c.npz", curvi), {}),
    }


EXTENSIONS = (".vtu", ".vtk", ".msh", ".xdmf", ".exo", ".npy", ".raw", ".npz", ".h5", ".lammpstrj", ".dump",
              ".xyz", ".extxyz", ".csv", ".vtk.gz", ".csv.gz", ".xyz.gz", ".lammpstrj.gz", ".msh.gz", ".vtu.gz")
RAW_OPTIONS = {"dims": (4, 3, 2), "dtype": "<f4"}

BASE_NAMES = ["vtu-binary", "vtu-ascii", "vtk-ascii", "vtk-binary", "vtk-structured-points", "vtk-structured-grid",
              "msh-ascii", "msh-binary", "npy", "raw", "h5-cloud", "h5-volume", "lammps", "xyz", "extxyz", "csv",
              "npz-unstructured", "npz-rectilinear", "npz-points", "npz-curvilinear"]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


class _Files(dict):
    def __repr__(self):  # hypothesis prints the arguments of a failing example: not the whole files
        return f"<{len(self)} base files>"


@pytest.fixture(scope="module")
def base_files(folder):
    made = folder / "made"
    made.mkdir()
    return _Files(_base_files(made))


_counter = itertools.count()


def write(folder, extension, content):
    """A new file (a fresh name each time: a grid read earlier may still map its file)."""
    path = folder / f"f{next(_counter)}{extension}"
    path.write_bytes(content)
    return path


def load_or_error(path, options):
    """hybridvr.load(path): a data object, or the HybridVRError it raised. A data object
    is also rendered tiny, which must give a finite image or a HybridVRError."""
    try:
        data = hybridvr.load(path, **options)
    except MissingDependencyError as exc:  # e.g. no netCDF4 for .exo: a clear error too, naming the package
        return exc
    except HybridVRError as exc:
        assert str(path.name) in str(exc), f"the error does not name the file: {exc}"
        return exc
    assert isinstance(data, DATA_KINDS), type(data)
    assert isinstance(data.read_notes, list)
    render_or_error(lambda: data, width=3, height=2, samples=3)
    return data


# --------------------------------------------------------------------------------------
# Mutations
# --------------------------------------------------------------------------------------
INTERESTING_NUMBERS = [b"0", b"1", b"-1", b"2", b"3", b"-7", b"1.5", b"2147483648", b"-2147483649", b"4294967297",
                       b"9223372036854775808", b"99999999999999", b"1e308", b"-1e308", b"1e-320", b"1e12",
                       b"1e-12", b"nan", b"inf", b"-inf", b"", b"0x10", b"1e", b"--1"]
GARBAGE_LINES = [b"", b"garbage", b"\x00\xff\xfe\x80", b"nan nan nan", b"1 2", b"1 2 3 4 5 6 7 8 9 10",
                 b"ITEM: ATOMS id x y z", b"ITEM: NUMBER OF ATOMS", b"ITEM: TIMESTEP", b"</DataArray>",
                 b'<Piece NumberOfPoints="-1" NumberOfCells="99999999999">', b"$EndElements", b"$Nodes",
                 b"CELLS 99999999 5", b"POINTS 3 float", b"CELL_TYPES 1", b"#", b"x,y,z", b",,,", b'"',
                 b"Properties=pos:R:3", b"0", b"-1", b"99999999999", b"DATASET POLYDATA", b"\xef\xbb\xbf"]
_NUMBER = re.compile(rb"[+-]?(?:\d+\.?\d*(?:[eE][+-]?\d+)?|\.\d+)")


@st.composite
def mutated(draw, content):
    """`content` with 1..3 random mutations: cut short, bytes replaced, a garbage line
    inserted, a number replaced by an interesting one, a range deleted or repeated."""
    data = bytearray(content)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["truncate", "flip", "line", "number", "delete", "repeat"]))
        if kind == "truncate":
            data = data[:draw(st.integers(0, max(len(data) - 1, 0)))]
        elif kind == "flip" and data:
            for _ in range(draw(st.integers(1, 8))):
                at = draw(st.integers(0, len(data) - 1))
                data[at] = draw(st.integers(0, 255))
        elif kind == "line":
            starts = [0] + [m.end() for m in re.finditer(rb"\n", bytes(data))]
            at = draw(st.sampled_from(starts))
            line = draw(st.one_of(st.sampled_from(GARBAGE_LINES), st.binary(max_size=24)))
            data[at:at] = line + b"\n"
        elif kind == "number":
            numbers = list(_NUMBER.finditer(bytes(data)))
            if numbers:
                found = numbers[draw(st.integers(0, len(numbers) - 1))]
                data[found.start():found.end()] = draw(st.sampled_from(INTERESTING_NUMBERS))
        elif kind in ("delete", "repeat") and data:
            a = draw(st.integers(0, len(data) - 1))
            b = draw(st.integers(a, min(len(data), a + 64)))
            data[a:b] = b"" if kind == "delete" else data[a:b] * 2
    return bytes(data)


@pytest.mark.parametrize("name", BASE_NAMES)
def test_valid_files_load_and_render(base_files, folder, name):
    extension, content, options = base_files[name]
    data = load_or_error(write(folder, extension, content), options)
    assert isinstance(data, DATA_KINDS), data


@pytest.mark.parametrize("name", BASE_NAMES)
@fuzz()
@given(data=st.data())
def test_mutated_files(base_files, folder, name, data):
    extension, content, options = base_files[name]
    load_or_error(write(folder, extension, data.draw(mutated(content), label="content")), options)


@pytest.mark.parametrize("name", [n for n in BASE_NAMES if n.split("-")[0] in ("vtu", "vtk", "msh", "lammps", "xyz",
                                                                                "extxyz", "csv")])
@fuzz(max(EXAMPLES // 4, 5))
@given(data=st.data())
def test_mutated_gzip_files(base_files, folder, name, data):
    """Mutations before compressing (damaged content) and after (a damaged gzip stream)."""
    extension, content, options = base_files[name]
    if data.draw(st.booleans(), label="mutate the gzip stream"):
        packed = data.draw(mutated(gzip.compress(content, mtime=0)), label="gzip")
    else:
        packed = gzip.compress(data.draw(mutated(content), label="content"), mtime=0)
    load_or_error(write(folder, extension + ".gz", packed), options)


@pytest.mark.parametrize("name", BASE_NAMES)
def test_content_under_another_extension(base_files, folder, name):
    extension, content, _ = base_files[name]
    for other in EXTENSIONS:
        if other == extension:
            continue
        packed = gzip.compress(content, mtime=0) if other.endswith(".gz") else content
        load_or_error(write(folder, other, packed), RAW_OPTIONS if other == ".raw" else {})


@pytest.mark.parametrize("extension", EXTENSIONS)
@fuzz()
@given(content=st.one_of(st.binary(max_size=600),
                         st.sampled_from([b"", b"\n", b"PK\x03\x04", b"PK\x05\x06" + bytes(18), b"\x93NUMPY",
                                          b"\x89HDF\r\n\x1a\n", b"CDF\x01", b"# vtk DataFile Version 2.0\n",
                                          b"<?xml", b"<VTKFile", b"$MeshFormat\n", b"ITEM: TIMESTEP\n",
                                          b"1\n\n", b"x,y,z\n"]).flatmap(
                             lambda head: st.binary(max_size=200).map(lambda tail: head + tail))))
def test_random_bytes(folder, extension, content):
    packed = gzip.compress(content, mtime=0) if extension.endswith(".gz") else content
    load_or_error(write(folder, extension, packed), RAW_OPTIONS if extension == ".raw" else {})


# --------------------------------------------------------------------------------------
# Bugs the fuzzers found, kept as plain regression tests
# --------------------------------------------------------------------------------------
def test_npy_with_a_garbled_header_is_a_read_error(folder):
    # numpy's header parser raised tokenize.TokenError (not a ValueError) through load
    content = _npy_bytes().replace(b"{'descr'", b"'descr'", 1)
    with pytest.raises(hybridvr.errors.ReadError, match=r"not a readable \.npy file \(TokenError"):
        hybridvr.load(write(folder, ".npy", content))


def test_npz_with_a_damaged_member_is_a_read_error(folder):
    # reading a member of a damaged archive raised zipfile.BadZipFile / OSError / zlib.error
    path = folder / "good.npz"
    save_npz(path, PointCloud(np.eye(3), {"m": [1.0, 2.0, 3.0]}, radius=0.5))
    content = bytearray(path.read_bytes())
    at = content.index(b"positions.npy") + 40  # inside the stored positions: the CRC no longer matches
    content[at] ^= 0xFF
    with pytest.raises(hybridvr.errors.ReadError, match=r"entry 'positions' cannot be read.*BadZipFile"):
        hybridvr.load(write(folder, ".npz", bytes(content)))


def test_lammps_header_cut_without_a_final_newline(folder):
    # the line number of an error past a last line without a newline raised ValueError
    content = b"ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n4\nITEM: BOX BOUNDS pp pp pp\n0 2\n0 2"
    with pytest.raises(hybridvr.errors.ReadError, match=r"line 7: the file ends, expected 2 numbers"):
        hybridvr.load(write(folder, ".lammpstrj", content))


@pytest.mark.timeout(20, method="thread")
@pytest.mark.parametrize("name", ["msh-ascii", "msh-binary"])
def test_gmsh_with_a_huge_tag_count_fails_instead_of_hanging(base_files, folder, name):
    # meshio looped "for _ in range(10**14): f.readline()" at the end of the file
    extension, content, _ = base_files[name]
    damaged = content.replace(b'$NodeData\n1\n"f"\n1\n', b'$NodeData\n1\n"f"\n99999999999999\n', 1)
    assert damaged != content
    with pytest.raises(hybridvr.errors.ReadError, match=r"promises more lines than it has"):
        hybridvr.load(write(folder, extension, damaged))


def test_damaged_hdf5_is_a_read_error(folder, base_files):
    # h5py on a damaged file gave None for a group member (AttributeError on .name) and
    # other kinds; each is a ReadError now. Damage every byte of the superblock's end.
    _, content, _ = base_files["h5-cloud"]
    for at in range(8, 96):
        damaged = bytearray(content)
        damaged[at] ^= 0x5A
        load_or_error(write(folder, ".h5", bytes(damaged)), {})


def _tet_and_wedge():
    """A big tet (deferred to stage 3) and a small wedge: 10 connectivity entries."""
    pts = np.array([[0.0, 0, 0], [4, 0, 0], [0, 4, 0], [0, 0, 4], [5, 5, 5], [5.1, 5, 5], [5, 5.1, 5], [5, 5, 5.1],
                    [5.1, 5, 5.1], [5, 5.1, 5.1]])
    return UnstructuredMesh(pts, {"tetra": [[0, 1, 2, 3]], "wedge": [[4, 5, 6, 7, 8, 9]]},
                            point_data={"f": np.arange(10.0)})


def test_partition_probe_of_deferred_tets_in_a_mixed_piece():
    # the probe rays of the image partition reshaped the whole piece's connectivity to
    # (-1, 4) when the deferred cells were all tets: ValueError with wedges beside them
    mesh = _tet_and_wedge()
    serial = hybridvr.render(mesh, width=16, height=16, samples=16)
    assert serial.stats["elements_deferred"] == 1
    parallel = hybridvr.render(mesh, width=16, height=16, samples=16, comm=SimulatedComm(2))
    assert parallel.rgba.tobytes() == serial.rgba.tobytes()


def test_unused_nodes_do_not_make_the_image_depend_on_ranks():
    # the serial render took the bounds and field ranges of nodes no cell uses, but the
    # pieces of split() kept only the nodes their cells use: another camera, another image
    used = _tet_and_wedge()
    extra = np.array([[8.0, -2, 1], [-3, 6, 9]])
    mesh = UnstructuredMesh(np.concatenate([used.points, extra]),
                            {"tetra": [[0, 1, 2, 3]], "wedge": [[4, 5, 6, 7, 8, 9]]},
                            point_data={"f": np.concatenate([used.point_data["f"], [-5.0, 20.0]])})
    pieces = mesh.split(2)
    assert [p.num_points for p in pieces] == [6, 6]  # the unused nodes go with piece 0
    assert np.array_equal(np.min([p.bounds for p in pieces], axis=0)[0::2], np.array(mesh.bounds[0::2]))
    assert np.array_equal(np.max([p.bounds for p in pieces], axis=0)[1::2], np.array(mesh.bounds[1::2]))
    kw = dict(width=16, height=16, samples=16)
    serial = hybridvr.render(mesh, **kw)
    assert serial.rgba[..., 3].max() > 0
    assert hybridvr.render(mesh, comm=SimulatedComm(2), **kw).rgba.tobytes() == serial.rgba.tobytes()
    assert hybridvr.render(pieces, comm=SimulatedComm(2), **kw).rgba.tobytes() == serial.rgba.tobytes()


def test_nearest_rule_with_overlapping_cells_does_not_depend_on_ranks():
    # Found by the fuzzer: an element whose samples another element had filled first
    # counted as sample-less, so it also sent a nearest candidate, depending on the
    # order of writes (and so on the rank count).
    pts = [[1.26, 2.78, 0.82], [0.18, 0.93, 2.15], [2.34, 1.62, 0.93], [2.75, 2.78, 1.31], [1.23, 1.84, 2.14],
           [1.86, 1.3, 1.33]]
    # cells 0 and 2 are the same tet (opposite orientations)
    mesh = UnstructuredMesh(pts, {"tetra": [[4, 2, 5, 1], [0, 3, 1, 2], [5, 2, 4, 1]]},
                            point_data={"p": [-0.29, 0.61, -1.29, 0.32, -1.18, -0.16]})
    kw = dict(width=3, height=2, samples=5, small_elements="nearest")
    serial = hybridvr.render(mesh, **kw)
    assert hybridvr.render(mesh, comm=SimulatedComm(2), **kw).rgba.tobytes() == serial.rgba.tobytes()


# --------------------------------------------------------------------------------------
# render: random data (valid, extreme but valid, or with one corruption)
# --------------------------------------------------------------------------------------
#: (scale, offset) of coordinates: tiny, huge, far from the origin.
FRAMES = [(1e-12, 0.0), (1.0, 1e12), (1e12, 0.0), (1e-12, 1e-12), (1.0, -1e12), (1e6, 1e12), (1e-3, 1e6),
          (1e-12, 1.0)]
UNIT_CELLS = {
    "tetra": [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)],
    "hexahedron": [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
    "wedge": [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (0, 1, 1)],
    "pyramid": [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0.5, 0.5, 1)],
}
ARRAY_CORRUPTIONS = ["value", "value", "dtype", "shape", "empty", "list"]


def one_of(draw, valid, corruptions, weight=5):
    """None (`weight` times as likely as each corruption) or one name from `corruptions`;
    `valid` is what the draw is called when nothing is corrupted."""
    choice = draw(st.sampled_from([valid] * weight + list(corruptions)))
    return None if choice == valid else choice


def corrupt(rng, array, draw, *, index=False):
    """`array` with one corruption of its values (NaN, inf, out-of-range indices ...),
    dtype, shape, size, or given as nested lists (which must work like the array)."""
    how = draw(st.sampled_from(ARRAY_CORRUPTIONS))
    array = np.asarray(array)
    if how == "value" and array.size:
        if index:
            bad = draw(st.sampled_from([-1, 2**31, 2**40, 10**6, -(2**63)]))
            if draw(st.booleans()):
                array = array.astype(np.float64)
                bad = draw(st.sampled_from([bad, 0.5, np.nan, np.inf]))
        else:
            array = array.astype(np.float64)
            bad = draw(st.sampled_from([np.nan, np.inf, -np.inf, 1e308, -1e308, 5e-324]))
        array = array.copy()
        array.flat[rng.integers(0, array.size)] = bad
    elif how == "dtype":
        dtype = draw(st.sampled_from([np.float32, np.int8, np.uint64, np.float16, np.complex128, bool, object, "U3"]))
        with np.errstate(all="ignore"):
            array = array.astype(dtype)
    elif how == "shape":
        array = draw(st.sampled_from([array.ravel(), array[..., :-1], array[None], array.T, array[:0], array[..., None]]))
    elif how == "empty":
        array = np.zeros((0,) + array.shape[1:], dtype=array.dtype)
    elif how == "list":
        array = array.tolist()
    return array


def field_values(rng, shape, draw):
    """Random values of `shape` (a trailing vector axis sometimes), sometimes with NaN or
    inf, all NaN, constant, integer, float32, or tiny/huge."""
    if draw(st.integers(0, 4)) == 0:
        shape = tuple(shape) + (draw(st.sampled_from([2, 3])),)
    values = rng.normal(size=shape) * draw(st.sampled_from([1.0] * 4 + [1e-300, 1e300]))
    spoil = draw(st.sampled_from(["none"] * 5 + ["nan", "inf", "all-nan", "constant", "int", "float32"]))
    with np.errstate(all="ignore"):
        if spoil == "nan" and values.size:
            values.flat[rng.integers(0, values.size, size=max(1, values.size // 3))] = np.nan
        elif spoil == "inf" and values.size:
            values.flat[rng.integers(0, values.size)] = np.inf
        elif spoil == "all-nan":
            values[...] = np.nan
        elif spoil == "constant":
            values[...] = 1.0
        elif spoil == "int":
            values = np.nan_to_num(values * 10).clip(-1e9, 1e9).astype(np.int32)
        elif spoil == "float32":
            values = values.astype(np.float32)
    return values


def coordinates(draw, array):
    """`array` as is, or scaled and moved (tiny cells far from the origin and the like)."""
    if draw(st.integers(0, 3)):
        return array
    scale, offset = draw(st.sampled_from(FRAMES))
    return array * scale + offset


@st.composite
def cameras(draw):
    """A function data -> Camera: fitted to the bounds, turned by a random azimuth and
    elevation, sometimes zoomed or in parallel projection; or None (the default camera)."""
    if draw(st.integers(0, 4)) == 0:
        return None
    direction = draw(st.sampled_from([(-1.0, -1.0, -1.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.3, -2.0, 0.1)]))
    azimuth = draw(st.floats(-360, 360, allow_nan=False))
    elevation = draw(st.floats(-89, 89, allow_nan=False))
    zoom = draw(st.sampled_from([1.0, 1.0, 0.5, 3.0]))
    parallel = draw(st.booleans())

    def make(data):
        return Camera.fit(data.bounds, direction=direction, parallel_projection=parallel) \
            .azimuth(azimuth).elevation(elevation).zoom(zoom)
    return make


@st.composite
def transfer_functions(draw):
    kind = draw(st.sampled_from(["default"] * 4 + ["unit", "range", "opacity"]))
    if kind == "unit":
        return hybridvr.TransferFunction(unit_distance=draw(st.sampled_from([1e-12, 1e12, 0.01])))
    if kind == "range":
        return hybridvr.TransferFunction(range=draw(st.sampled_from([(-1.0, 1.0), (0.0, 1e-300), (1e300, 1e301)])))
    if kind == "opacity":
        return hybridvr.TransferFunction(opacity=[(0.0, 0.0), (0.5, 1.0), (1.0, 0.2)])
    return None


@st.composite
def render_options(draw, samplers):
    options = dict(width=draw(st.integers(1, 12)), height=draw(st.integers(1, 12)), samples=draw(st.integers(1, 12)),
                   sampler=draw(st.sampled_from(samplers)), camera=draw(cameras()),
                   transfer_function=draw(transfer_functions()))
    if draw(st.booleans()):
        options["small_elements"] = draw(st.sampled_from(["drop", "nearest"]))
    if options["sampler"] in ("kernel", "auto"):
        options["kernel"] = draw(st.sampled_from(["paper", "inverse_square", "wendland"]))
        options["kernel_epsilon"] = draw(st.sampled_from([0.1, 0.1, 1e-9, 10.0]))
        options["kernel_boundary_weight"] = draw(st.sampled_from([0.5, 0.5, 0.0, 3.0]))
        options["kernel_min_radius"] = draw(st.sampled_from([None, None, 0.0, 1e-12, 1e6]))
    if draw(st.integers(0, 3)) == 0:
        options["large_element_samples"] = draw(st.sampled_from([0, 1, 100]))
    if draw(st.integers(0, 5)) == 0:
        options["threads"] = 1
    if draw(st.integers(0, 4)) == 0:
        options["comm"] = draw(st.integers(2, 4))  # SimulatedComm(P): the data split into P pieces
    return options


def with_fields(make, *fields):
    """`make`, tagged with the fields the data it builds has (for :func:`fields_to_render`)."""
    make.fields = [f for f in fields if f is not None]
    return make


@st.composite
def fields_to_render(draw, make):
    """field= and sometimes opacity_field= for render: one of the data's fields, the
    default (None), or a field it lacks."""
    names = [None] + make.fields * 3 + ["missing:x"]
    options = {"field": draw(st.sampled_from(names))}
    if draw(st.integers(0, 3)) == 0:
        options["opacity_field"] = draw(st.sampled_from(names))
    return options


@st.composite
def meshes(draw):
    """A function building an UnstructuredMesh of random blocks (jittered real cells,
    or random connectivity over random points), from meshio-style blocks or the VTK
    layout, extreme but valid (scaled, degenerate, duplicate or unused points) or
    with one corruption."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    names = draw(st.lists(st.sampled_from(list(CELL_BLOCKS)), min_size=1, max_size=4, unique=True))
    counts = {name: draw(st.integers(1 if i == 0 else 0, 3)) for i, name in enumerate(names)}
    if draw(st.integers(0, 3)) == 0:  # random connectivity: tangled, inverted and degenerate cells
        n = draw(st.integers(1, 14))
        points = rng.uniform(-1, 1, (n, 3))
        cells = {name: rng.integers(0, n, (m, CELL_BLOCKS[name][1])) for name, m in counts.items()}
    else:
        points, cells = [], {}
        for name, m in counts.items():
            block = []
            for _ in range(m):
                corners = np.array(UNIT_CELLS[name], float) + rng.integers(-1, 2, 3)
                first = sum(len(p) for p in points)
                block.append(np.arange(first, first + len(corners)))
                points.append(corners + rng.normal(scale=0.1, size=corners.shape))
            cells[name] = np.array(block, dtype=np.int64).reshape(m, CELL_BLOCKS[name][1])
        points = np.concatenate(points)
    extreme = one_of(draw, "plain", ["all-same", "flat", "duplicates", "collapsed-cells", "unused-nodes"])
    if extreme == "all-same":
        points[:] = points[0]
    elif extreme == "flat":
        points[:, draw(st.integers(0, 2))] = 0.0
    elif extreme == "duplicates":  # every point twice; cells use either copy
        n = len(points)
        points = np.concatenate([points, points])
        cells = {k: v + n * rng.integers(0, 2, v.shape) for k, v in cells.items()}
    elif extreme == "collapsed-cells":
        cells = {k: np.repeat(v[:, :1], v.shape[1], axis=1) for k, v in cells.items()}
    elif extreme == "unused-nodes":
        points = np.concatenate([points, rng.uniform(-50, 50, (3, 3))])
    points = coordinates(draw, points)
    num_cells = sum(len(v) for v in cells.values())
    point_data = {"p": field_values(rng, (len(points),), draw)} if draw(st.integers(0, 6)) else {}
    cell_data = {"c": field_values(rng, (num_cells,), draw)} if draw(st.booleans()) else {}
    what = one_of(draw, "valid", ["points", "cells", "point_data", "cell_data", "block"])
    if what == "points":
        points = corrupt(rng, points, draw)
    elif what == "cells":
        name = draw(st.sampled_from(list(cells)))
        cells[name] = corrupt(rng, cells[name], draw, index=True)
    elif what in ("point_data", "cell_data"):
        fields = point_data if what == "point_data" else cell_data
        key = "p" if what == "point_data" else "c"
        fields[key] = corrupt(rng, fields.get(key, np.zeros(len(points))), draw)
    elif what == "block":
        cells[draw(st.sampled_from(["triangle", "tetra10", ""]))] = np.zeros((1, 3), dtype=np.int64)
    vtk = draw(st.integers(0, 3)) == 0

    def make():
        if not vtk:
            return UnstructuredMesh(points, cells, point_data=point_data, cell_data=cell_data)
        types, blocks, sizes = [], [], []
        for name, block in cells.items():
            block = np.asarray(block)
            code, k = CELL_BLOCKS.get(name, (5, 3))
            types.append(np.full(len(block), code))
            blocks.append(block.ravel())
            sizes.append(np.full(len(block), k))
        offsets = np.concatenate([[0], np.cumsum(np.concatenate(sizes))])
        return UnstructuredMesh.from_vtk(points, np.concatenate(blocks), offsets, np.concatenate(types),
                                         point_data=point_data, cell_data=cell_data)
    return with_fields(make, "p" if point_data else None, "c" if cell_data else None)


@fuzz(4 * EXAMPLES)
@given(make=meshes(), options=render_options(["auto", "raster", "kernel"]), data=st.data())
def test_render_random_meshes(make, options, data):
    render_or_error(make, **options, **data.draw(fields_to_render(make)))


@st.composite
def grids(draw):
    """A function building a RectilinearGrid (or RectilinearGrid.uniform): random axes
    and fields in every layout (xyz, zyx, flat, vector), extreme but valid (scaled,
    uneven spacing) or with one corruption (non-increasing or NaN axes, bad shapes ...)."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))

    def axis():
        n = draw(st.sampled_from([2, 2, 3, 4, 5]))
        kind = draw(st.sampled_from(["uniform", "uniform", "random", "uneven"]))
        if kind == "uniform":
            return np.arange(float(n))
        if kind == "uneven":
            return np.cumsum(np.concatenate([[0.0], 10.0 ** rng.uniform(-9, 3, n - 1)]))
        return np.cumsum(np.concatenate([[0.0], rng.uniform(0.1, 1.0, n - 1)]))

    axes = [coordinates(draw, axis()) for _ in "xyz"]
    order = draw(st.sampled_from(["xyz", "zyx"]))
    uniform = draw(st.integers(0, 3)) == 0
    spacing, origin = (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
    if uniform and not draw(st.integers(0, 2)):
        spacing = draw(st.sampled_from([(1e-12, 1.0, 1e12), (0.5, 0.5, 2.0), (1e-6, 1e-6, 1e-6)]))
        origin = draw(st.sampled_from([(1e12, -1e12, 1e-12), (0.5, 0.0, -3.0)]))
    what = one_of(draw, "valid", ["axis", "point_data", "cell_data", "order", "spacing", "origin", "dims"])
    if what == "axis":
        a = draw(st.integers(0, 2))
        how = draw(st.sampled_from(["short", "empty", "unsorted", "repeated", "decreasing", "nan", "2-d"]))
        bad = axes[a].copy()
        if how == "short":
            bad = bad[:1]
        elif how == "empty":
            bad = bad[:0]
        elif how == "unsorted":
            bad = bad[[1, 0] + list(range(2, len(bad)))]
        elif how == "repeated":
            bad[1] = bad[0]
        elif how == "decreasing":
            bad = bad[::-1]
        elif how == "nan":
            bad[rng.integers(0, len(bad))] = draw(st.sampled_from([np.nan, np.inf]))
        else:
            bad = bad[:, None]
        axes[a] = bad
    dims = tuple(len(a) for a in axes)
    cells = tuple(max(d - 1, 0) for d in dims)

    def layout(shape):
        values = field_values(rng, shape, draw)
        if draw(st.integers(0, 3)) == 0:  # flat, x fastest
            return values.transpose((2, 1, 0) + tuple(range(3, values.ndim))).reshape((-1,) + values.shape[3:])
        return values if order == "xyz" else values.transpose((2, 1, 0) + tuple(range(3, values.ndim)))

    point_data = {"p": layout(dims)} if draw(st.integers(0, 6)) else {}
    cell_data = {"c": layout(cells)} if draw(st.booleans()) else {}
    if what in ("point_data", "cell_data"):
        fields = point_data if what == "point_data" else cell_data
        key = "p" if what == "point_data" else "c"
        fields[key] = corrupt(rng, fields.get(key, np.zeros(dims if key == "p" else cells)), draw)
    elif what == "order":
        order = draw(st.sampled_from(["yxz", "XYZ", None, 3]))
    elif what == "spacing":
        uniform, spacing = True, draw(st.sampled_from([(0.0, 1.0, 1.0), (-1.0, 1.0, 1.0), (np.nan, 1, 1), (1.0, 1.0)]))
    elif what == "origin":
        uniform, origin = True, draw(st.sampled_from([(np.inf, 0.0, 0.0), (0.0, 0.0), "abc"]))
    elif what == "dims":
        uniform, dims = True, draw(st.sampled_from([(2, 2, 1), (2, 2, 0), (2.0, 2.0, 2.0), (2, 2), (-3, 2, 2)]))

    def make():
        if uniform:
            return RectilinearGrid.uniform(dims, origin=origin, spacing=spacing, point_data=point_data,
                                           cell_data=cell_data, order=order)
        return RectilinearGrid(*axes, point_data=point_data, cell_data=cell_data, order=order)
    return with_fields(make, "p" if point_data else None, "c" if cell_data else None)


@fuzz(4 * EXAMPLES)
@given(make=grids(), options=render_options(["auto", "direct", "raster", "kernel"]), data=st.data())
def test_render_random_grids(make, options, data):
    render_or_error(make, **options, **data.draw(fields_to_render(make)))


@st.composite
def clouds(draw):
    """A function building a PointCloud: random positions (duplicates, all in one place,
    on a line, scaled and moved), a radius (none, one, one per point), fields with NaN;
    or one corruption (bad positions, radius, radius_factor or field)."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(2, 30))
    positions = rng.uniform(-1, 1, (n, 3))
    extreme = one_of(draw, "plain", ["one point", "duplicates", "all-same", "line"])
    if extreme == "one point":
        positions = positions[:1]
    elif extreme == "duplicates":
        positions = np.concatenate([positions, positions[rng.integers(0, n, size=n)]])
    elif extreme == "all-same":
        positions[:] = positions[0]
    elif extreme == "line":
        positions[:, 1:] = 0.0
    positions = coordinates(draw, positions)
    n = len(positions)
    radius = draw(st.sampled_from(["none", "none", "scalar", "per-point"]))
    if radius == "scalar":
        radius = float(draw(st.sampled_from([0.3, 1e-12, 1e-300, 1e12, 2.0])))
    elif radius == "per-point":
        radius = rng.uniform(0.01, 1.0, n) * draw(st.sampled_from([1.0, 1e-9, 1e9]))
    else:
        radius = None
    factor = draw(st.sampled_from([2.0, 2.0, 0.5, 1e-9, 1e9]))
    point_data = {"m": field_values(rng, (n,), draw)} if draw(st.integers(0, 6)) else {}
    what = one_of(draw, "valid", ["positions", "radius", "radius_factor", "point_data"])
    if what == "positions":
        positions = corrupt(rng, positions, draw)
    elif what == "radius":
        radius = draw(st.sampled_from([0.0, -1.0, np.nan, np.inf, True, "big", np.ones(n + 1), np.zeros(n),
                                       np.full(n, np.nan), [1.0] * n]))
    elif what == "radius_factor":
        factor = draw(st.sampled_from([0.0, -1.0, np.nan, np.inf, "2", None]))
    elif what == "point_data":
        point_data = draw(st.sampled_from([{"m": corrupt(rng, point_data.get("m", np.zeros(n)), draw)},
                                           [np.zeros(n)], {"m": None}]))

    def make():
        return PointCloud(positions, point_data, radius, radius_factor=factor)
    return with_fields(make, "m" if isinstance(point_data, dict) and point_data else None)


@fuzz(4 * EXAMPLES)
@given(make=clouds(), options=render_options(["auto", "kernel"]), data=st.data())
def test_render_random_clouds(make, options, data):
    render_or_error(make, **options, **data.draw(fields_to_render(make)))


@st.composite
def curvilinear_grids(draw):
    """A function building a CurvilinearGrid: a jittered, sometimes collapsed,
    left-handed or scaled lattice; or one corruption (a flat axis, NaN nodes, bad fields)."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    dims = tuple(draw(st.integers(2, 4)) for _ in range(3))
    lattice = np.stack(np.meshgrid(*[np.arange(float(d)) for d in dims], indexing="ij"), axis=-1)
    points = lattice + rng.normal(scale=draw(st.sampled_from([0.0, 0.1, 2.0])), size=lattice.shape)
    extreme = one_of(draw, "plain", ["collapsed", "left-handed", "all-same"])
    if extreme == "collapsed":
        points[:, :, 0] = points[:, :1, 0]
    elif extreme == "left-handed":
        points = points[::-1].copy()
    elif extreme == "all-same":
        points[...] = 1.0
    points = coordinates(draw, points)
    point_data = {"p": field_values(rng, dims, draw)} if draw(st.integers(0, 5)) else {}
    what = one_of(draw, "valid", ["points", "flat-axis", "point_data"])
    if what == "points":
        points = corrupt(rng, points, draw)
    elif what == "flat-axis":
        points = points[:, :1]
    elif what == "point_data":
        point_data = {"p": corrupt(rng, point_data.get("p", np.zeros(dims)), draw)}

    def make():
        return CurvilinearGrid(points, point_data=point_data)
    return with_fields(make, "p" if point_data else None)


@fuzz(2 * EXAMPLES)
@given(make=curvilinear_grids(), options=render_options(["auto", "raster", "kernel"]), data=st.data())
def test_render_random_curvilinear_grids(make, options, data):
    render_or_error(make, **options, **data.draw(fields_to_render(make)))
