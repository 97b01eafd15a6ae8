"""Per-rank reads (hybridvr.io.load_pieces): each rank gets only its piece, the pieces
make the whole, and the picture is the serial one (SimulatedComm and real MPI)."""
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import h5py
import meshio
import nibabel as nib
import numpy as np
import pytest

import hybridvr
from hybridvr.demo import demo_points, demo_tets
from hybridvr.io.pieces import load_pieces
from hybridvr.npz import save_npz
from hybridvr.parallel import SimulatedComm

KW = dict(width=40, height=32, samples=40)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pieces")
    d = demo_tets(n=6)
    vtu = folder / "tets.vtu"
    meshio.write(vtu, meshio.Mesh(d["points"], [("tetra", d["tetra"])], point_data=d["point_data"]))
    x = np.linspace(-1, 1, 9)
    rho = np.exp(-(x[:, None, None] ** 2 + x[None, :, None] ** 2 + x[None, None, :] ** 2))
    npy = folder / "rho.npy"
    np.save(npy, rho.astype(np.float32))
    points = folder / "atoms.npz"
    save_npz(points, demo_points(3000, seed=1))
    return {"vtu": vtu, "npy": npy, "points": points}


@pytest.mark.parametrize("kind", ["vtu", "npy", "points"])
@pytest.mark.parametrize("ranks", [1, 3])
def test_pieces_make_the_whole_and_the_same_picture(files, kind, ranks):
    whole = hybridvr.load(files[kind])
    pieces = load_pieces(files[kind], SimulatedComm(ranks))
    assert len(pieces) == ranks
    assert sum(p.num_cells for p in pieces) == whole.num_cells
    assert all("piece of" in p.read_notes[-1] or "memory-mapped" in p.read_notes[-1] for p in pieces)
    serial = hybridvr.render(whole, **KW)
    parallel = hybridvr.render(pieces, comm=SimulatedComm(ranks), **KW)
    if kind == "points":  # kernel totals add in another order across ranks
        assert np.abs(serial.rgba - parallel.rgba).max() <= 1 / 255
    else:
        assert np.array_equal(serial.rgba, parallel.rgba)


def test_load_with_comm_gives_the_pieces(files):
    pieces = hybridvr.load(files["vtu"], comm=SimulatedComm(2))
    assert [p.num_cells for p in pieces] == [p.num_cells for p in hybridvr.load(files["vtu"]).split(2)]
    assert hybridvr.load(files["npy"], comm=hybridvr.parallel.SerialComm()).dims == (9, 9, 9)


def test_mapped_pieces_are_views_of_the_file(files):
    (first, second) = load_pieces(files["npy"], SimulatedComm(2))
    values = first.point_data["rho"]
    while not isinstance(values, np.memmap) and values.base is not None:
        values = values.base
    assert isinstance(values, np.memmap)  # nothing was copied out of the file
    assert first.dims[0] + second.dims[0] == 9 + 1  # one shared node layer


def render_file_under_mpiexec(mpiexec, path, out, ranks=3):
    """Runs tests/scripts/render_file.py on `path` under mpiexec; the image goes to `out`."""
    script = Path(__file__).parent / "scripts" / "render_file.py"
    run = subprocess.run([mpiexec, "-n", str(ranks), sys.executable, str(script), str(path), str(out)],
                         capture_output=True, text=True, timeout=120, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert run.returncode == 0, run.stderr


@pytest.mark.parametrize("kind", ["vtu", "npy"])
def test_per_rank_reads_under_mpiexec(mpiexec, files, kind, tmp_path):
    out = tmp_path / "image.npy"
    render_file_under_mpiexec(mpiexec, files[kind], out)
    whole = hybridvr.load(files[kind])
    assert np.load(out).tobytes() == hybridvr.render(whole, **KW).rgba.tobytes()
    ranks = json.loads(Path(str(out) + ".json").read_text())
    assert sum(r["cells"] for r in ranks) == whole.num_cells
    assert all(r["peak_rss_kb"] < 2_000_000 for r in ranks)  # small data: well under 2 GB per rank


# --------------------------------------------------------------------------------------
# HDF5 and NIfTI: each rank reads only its own block (hyperslab) or rows
# --------------------------------------------------------------------------------------
NOTE_BYTES = re.compile(r"block .*: ([\d,]+) bytes of ([\d,]+)|rows .*: ([\d,]+) bytes of ([\d,]+)")


def _note_bytes(notes):
    """(bytes of the piece, bytes of the whole) from a piece's block/rows note, and the
    bytes the process read for it (None where /proc/self/io is missing)."""
    found = [m for m in map(NOTE_BYTES.search, notes) if m]
    assert len(found) == 1, notes
    got, whole = [int(v.replace(",", "")) for v in found[0].groups() if v is not None]
    measured = [int(n.split()[0].replace(",", "")) for n in notes if "read from the file for it" in n]
    return got, whole, measured[0] if measured else None


@pytest.fixture(scope="module")
def block_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("blocks")
    # 61 x 25 x 25 nodes: split(3) cuts x-slabs, each one contiguous run of a C-order dataset
    x, y, z = np.meshgrid(np.linspace(-1, 1, 61), np.linspace(-1, 1, 25), np.linspace(-1, 1, 25), indexing="ij")
    rho = np.exp(-3.0 * ((x - 0.2) ** 2 + y ** 2 + 2 * z ** 2))
    with h5py.File(folder / "grid.h5", "w") as f:
        f["rho"] = rho  # contiguous float64
        f.create_dataset("T", data=np.round(rho * 1000).astype(np.int16), chunks=(8, 8, 8), compression="gzip")
        f.attrs["spacing"] = [0.05, 0.0625, 0.07]
    cloud = demo_points(20000, seed=1)
    with h5py.File(folder / "cloud.h5", "w") as f:
        f["positions"] = cloud.positions
        for name, values in cloud.point_data.items():
            f[name] = values
    with h5py.File(folder / "thirty.h5", "w") as f:
        f["positions"] = np.random.default_rng(2).random((30, 3))
    return {"grid": folder / "grid.h5", "cloud": folder / "cloud.h5", "thirty": folder / "thirty.h5"}


def _assert_read_only_its_part(got, measured, datasets):
    """What the process read for a piece (where measured): the piece's bytes (compressed
    chunks count less) plus at most HDF5's 64 KiB sieve buffer per dataset and metadata."""
    if measured is not None:
        assert measured <= got + datasets * 65536 + 16384


def _spy_on_reads(monkeypatch, h5py):
    """Record (dataset, values returned, dataset size) for every h5py dataset read."""
    reads = []
    original = h5py.Dataset.__getitem__

    def spy(self, key):
        out = original(self, key)
        reads.append((self.name, int(np.size(out)), int(self.size)))
        return out

    monkeypatch.setattr(h5py.Dataset, "__getitem__", spy)
    return reads


def test_hdf5_grid_ranks_read_only_their_hyperslab(block_files, monkeypatch):
    reads = _spy_on_reads(monkeypatch, h5py)
    pieces = load_pieces(block_files["grid"], SimulatedComm(3))
    monkeypatch.undo()
    assert {name for name, _, _ in reads} == {"/rho", "/T"}
    assert all(got < size for _, got, size in reads)  # no rank read a whole dataset
    whole = hybridvr.load(block_files["grid"])
    assert sum(p.num_cells for p in pieces) == whole.num_cells
    for piece, want in zip(pieces, whole.split(3)):
        assert all(np.array_equal(a, b) for a, b in zip(piece.axes, want.axes))
        for name in ("rho", "T"):
            assert np.array_equal(piece.point_data[name], want.point_data[name])
        got, total, measured = _note_bytes(piece.read_notes)
        assert got == piece.num_points * (8 + 2) and total == whole.num_points * (8 + 2)
        assert got < 0.6 * total
        _assert_read_only_its_part(got, measured, 2)
    serial = hybridvr.render(whole, "rho", **KW)
    assert np.array_equal(hybridvr.render(pieces, "rho", comm=SimulatedComm(3), **KW).rgba, serial.rgba)


def test_hdf5_cloud_ranks_read_only_their_rows(block_files, monkeypatch):
    reads = _spy_on_reads(monkeypatch, h5py)
    pieces = load_pieces(block_files["cloud"], SimulatedComm(3))
    monkeypatch.undo()
    assert all(got < size for _, got, size in reads) and len(reads) == 3 * 3
    whole = hybridvr.load(block_files["cloud"])
    for piece, want in zip(pieces, whole.split(3)):
        assert np.array_equal(piece.positions, want.positions)
        assert all(np.array_equal(piece.point_data[k], want.point_data[k]) for k in ("density", "velocity"))
        got, total, measured = _note_bytes(piece.read_notes)
        assert got == piece.num_points * 7 * 8 and total == 20000 * 7 * 8
        _assert_read_only_its_part(got, measured, 3)
    parallel = hybridvr.render(pieces, comm=SimulatedComm(3), **KW).rgba
    assert np.array_equal(parallel, hybridvr.render(whole.split(3), comm=SimulatedComm(3), **KW).rgba)
    assert np.abs(parallel - hybridvr.render(whole, **KW).rgba).max() <= 1 / 255  # kernel totals' order


def test_hdf5_cloud_rows_are_split_s_not_floor_of_n_r_over_p(block_files):
    # for 30 points on 22 ranks, floor(30 r / 22) and PointCloud.split's linspace differ (rank 11)
    whole = hybridvr.load(block_files["thirty"])
    sizes = [p.num_points for p in load_pieces(block_files["thirty"], SimulatedComm(22))]
    assert sizes == [p.num_points for p in whole.split(22)]
    assert sizes != [30 * (r + 1) // 22 - 30 * r // 22 for r in range(22)]


def test_nifti_ranks_read_only_their_block(tmp_path):
    x, y, z = np.meshgrid(np.linspace(-1, 1, 30), np.linspace(-1, 1, 26), np.linspace(-1, 1, 34), indexing="ij")
    stored = np.round(1000 * np.exp(-3.0 * ((x - 0.2) ** 2 + y ** 2 + 2 * z ** 2))).astype(np.int16)
    affine = np.diag([-0.8, 0.8, 1.2, 1.0])
    oblique = affine.copy()
    oblique[0, 1] = 0.3
    for name, matrix in (("head.nii", affine), ("head.nii.gz", affine), ("tilt.nii", oblique)):
        image = nib.Nifti1Image(stored, matrix)
        image.header.set_slope_inter(0.5, -2.0)
        nib.save(image, tmp_path / name)
        whole = hybridvr.load(tmp_path / name)
        pieces = load_pieces(tmp_path / name, SimulatedComm(3))
        assert sum(p.num_cells for p in pieces) == whole.num_cells
        field = name.split(".")[0]
        for piece, want in zip(pieces, whole.split(3)):
            assert np.array_equal(piece.point_data[field], want.point_data[field])
            got, total, _ = _note_bytes(piece.read_notes)
            assert got == piece.num_points * 2 and total == stored.size * 2 and got < 0.6 * total
        assert ("read block" if name.endswith(".gz") else "scaled the memory-mapped block") in pieces[0].read_notes[-2 + (
            not name.endswith(".gz"))]
        serial = hybridvr.render(whole, **KW)
        assert np.array_equal(hybridvr.render(pieces, comm=SimulatedComm(3), **KW).rgba, serial.rgba), name


@pytest.mark.parametrize("kind", ["grid", "cloud"])
def test_hdf5_per_rank_reads_under_mpiexec(mpiexec, block_files, kind, tmp_path):
    out = tmp_path / "image.npy"
    render_file_under_mpiexec(mpiexec, block_files[kind], out)
    whole = hybridvr.load(block_files[kind])
    serial = hybridvr.render(whole, **KW).rgba
    if kind == "grid":
        assert np.load(out).tobytes() == serial.tobytes()
    else:  # kernel totals add in another order across ranks
        assert np.abs(np.load(out) - serial).max() <= 1 / 255
    ranks = json.loads(Path(str(out) + ".json").read_text())
    assert sum(r["cells"] for r in ranks) == whole.num_cells
    for rank, want in zip(ranks, whole.split(3)):
        got, total, measured = _note_bytes(rank["notes"])
        assert rank["cells"] == want.num_cells and got < 0.6 * total
        _assert_read_only_its_part(got, measured, 2 if kind == "grid" else 3)
