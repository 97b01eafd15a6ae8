"""Messages cut into rounds (hybridvr.parallel.mpi._cut/_join) and every message kind of
the scheme under real MPI with a tiny round size, against the serial image.

The kinds: the data pieces rank 0 sends after reading a file (one per data kind, with
their 0-d entries such as ``kind`` and ``radius_factor``), stage 2's samples and deferred
items of each sampler (mesh elements, grid bricks, kernel points), and the nearest
rule's replies and candidates."""

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import meshio
import nibabel as nib
import numpy as np
import pytest
import pyvista as pv

from _cli import messages

import hybridvr
from hybridvr.cli import main
from hybridvr.demo import demo_curvilinear, demo_grid, demo_points, demo_tets
from hybridvr.npz import save_npz
from hybridvr.parallel import SimulatedComm
from hybridvr.parallel.mpi import _cut, _join

HYBRIDVR = str(Path(sys.executable).parent / "hybridvr")  # the command a user types
SCRIPT = Path(__file__).parent / "scripts" / "render_cases.py"
#: The round size of these tests: every message above 1 KiB travels in several rounds.
ROUND_BYTES = 2048
KW = dict(width=40, height=32, samples=40)


# --------------------------------------------------------------------------------------
# _cut / _join
# --------------------------------------------------------------------------------------
def _messages():
    rng = np.random.default_rng(7)
    grid = rng.random((9, 7, 5))
    return {
        "scalars only": {"kind": np.array("points"), "radius_factor": np.array(2.5), "count": 3, "name": "x"},
        "mixed": {"kind": np.array("rectilinear"), "x": np.linspace(0, 1, 300), "values": rng.random((500, 3)),
                  "flags": rng.random(400) > 0.5, "empty": np.zeros((0, 3), np.int64), "radius": np.array(0.25),
                  "notes": np.array(["read by rank 0", "piece of 12 cells"]), "number": 7},
        "transposed field": {"field": grid.transpose(2, 1, 0), "ids": np.arange(1000, dtype=np.int32)},
        "empty arrays": {"runs": np.zeros((0, 3), np.int64), "values": np.zeros(0, np.float32)},
        "nothing": {},
    }


def _assert_same_message(got, want):
    assert list(got) == list(want)  # keys, in order
    for key, value in want.items():
        if isinstance(value, np.ndarray):
            assert isinstance(got[key], np.ndarray) and got[key].dtype == value.dtype, key
            assert got[key].shape == value.shape and np.array_equal(got[key], value), key
        else:
            assert type(got[key]) is type(value) and got[key] == value, key


@pytest.mark.parametrize("name", list(_messages()))
@pytest.mark.parametrize("limit", [1, 64, 1024, 1 << 30])
def test_cut_and_join_give_back_the_message(name, limit):
    message = _messages()[name]
    pieces = _cut(message, limit)
    _assert_same_message(_join(pieces), message)
    cut_keys = {key for key, value in message.items() if isinstance(value, np.ndarray) and value.ndim}
    for k, piece in enumerate(pieces):
        if k:  # only the first piece carries what is not cut, once
            assert set(piece) <= cut_keys
        rows_fit = all(v.nbytes // max(1, len(v)) <= limit // max(1, len(cut_keys)) for k_, v in message.items()
                       if k_ in cut_keys)
        if rows_fit:  # a piece's arrays stay within the limit whenever one row fits a key's share
            assert sum(piece[key].nbytes for key in cut_keys & set(piece)) <= limit
    if limit == 64 and name == "mixed":
        assert len(pieces) > 10


def test_cut_of_none_is_no_piece_and_join_of_none_is_none():
    assert _cut(None, 100) == [] and _join([]) is None


# --------------------------------------------------------------------------------------
# Every message kind under mpiexec, in tiny rounds
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def data_files(tmp_path_factory):
    """One small file per per-rank read path and data kind."""
    folder = tmp_path_factory.mktemp("messages")
    d = demo_tets(n=7)
    files = {"vtu": folder / "tets.vtu"}
    meshio.write(files["vtu"], meshio.Mesh(d["points"], [("tetra", d["tetra"])], point_data=d["point_data"]))
    grid = demo_grid(14)
    files["grid_npz"] = folder / "grid.npz"
    save_npz(files["grid_npz"], grid)
    image = pv.ImageData(dimensions=grid.dims, spacing=(2 / 13,) * 3, origin=(-1, -1, -1))
    image.point_data["density"] = grid.point_data["density"].ravel(order="F")
    files["vti"] = folder / "grid.vti"
    image.save(files["vti"])
    files["curvilinear_npz"] = folder / "bulb.npz"
    save_npz(files["curvilinear_npz"], demo_curvilinear((6, 10, 6)))
    files["points_npz"] = folder / "atoms.npz"
    save_npz(files["points_npz"], demo_points(1500, seed=3))
    files["npy"] = folder / "rho.npy"
    np.save(files["npy"], grid.point_data["density"].astype(np.float32))
    files["h5"] = folder / "grid.h5"
    with h5py.File(files["h5"], "w") as f:
        f["rho"] = grid.point_data["density"]
    files["nifti"] = folder / "head.nii"
    nib.save(nib.Nifti1Image(np.round(1000 * grid.point_data["density"]).astype(np.int16), np.eye(4)), files["nifti"])
    mesh = pv.UnstructuredGrid({pv.CellType.TETRA: d["tetra"]}, d["points"])
    mesh.point_data["density"] = d["point_data"]["density"]
    files["pvtu"] = _write_pvtu(mesh, folder / "tets.pvtu", 3)
    return files


def _write_pvtu(mesh, path, pieces):
    from vtkmodules.vtkFiltersParallel import vtkExtractUnstructuredGridPiece
    from vtkmodules.vtkIOParallelXML import vtkXMLPUnstructuredGridWriter

    source = vtkExtractUnstructuredGridPiece()
    source.SetInputData(mesh)
    writer = vtkXMLPUnstructuredGridWriter()
    writer.SetFileName(str(path))
    writer.SetInputConnection(source.GetOutputPort())
    writer.SetNumberOfPieces(pieces)
    writer.SetStartPiece(0)
    writer.SetEndPiece(pieces - 1)
    assert writer.Write() == 1
    return path


#: name -> (file, read path, render options, what stage 2 must send). "samples": stage-1
#: samples; "items": deferred items (mesh elements, grid bricks or kernel points, as the
#: sampler packs them); "nearest": the nearest rule's replies and candidates as well.
#: large_element_samples is chosen so that both samples and items travel.
CASES = {
    "unstructured_raster": ("vtu", "load", {"large_element_samples": 40}, {"samples", "items"}),
    "unstructured_nearest": ("vtu", "load", {"small_elements": "nearest", "large_element_samples": 40,
                                             "width": 24, "height": 20}, {"samples", "items", "nearest"}),
    "unstructured_kernel": ("vtu", "load", {"sampler": "kernel", "large_element_samples": 4}, {"items"}),
    "rectilinear_direct": ("grid_npz", "load", {}, {"items"}),
    "rectilinear_direct_split": ("grid_npz", "split", {}, {"items"}),
    "rectilinear_vti": ("vti", "load", {}, {"items"}),
    "rectilinear_raster": ("grid_npz", "load", {"sampler": "raster", "large_element_samples": 20}, {"samples", "items"}),
    "curvilinear": ("curvilinear_npz", "load", {"large_element_samples": 40}, {"samples", "items"}),
    "points_kernel": ("points_npz", "load", {"large_element_samples": 40}, {"samples", "items"}),
    "mapped_npy": ("npy", "load", {}, {"items"}),
    "hdf5_blocks": ("h5", "load", {}, {"items"}),
    "nifti_blocks": ("nifti", "load", {}, {"items"}),
    "pvtu_pieces": ("pvtu", "load", {"large_element_samples": 40}, {"samples", "items"}),
}
#: Files rank 0 reads whole and sends piece by piece (the other formats are read per rank).
SENT_BY_ROOT = {"vtu", "grid_npz", "vti", "curvilinear_npz", "points_npz"}


def _run(command, env=None, timeout=240):
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True, env={**os.environ, "OMP_NUM_THREADS": "1", **(env or {})})
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        out, err = process.communicate()
        pytest.fail(f"{' '.join(map(str, command))} hung for {timeout} s:\n{err}")
    return process.returncode, out, err


@pytest.mark.parametrize("ranks", [2, 3])
def test_every_message_kind_in_tiny_rounds_gives_the_serial_image(data_files, ranks, tmp_path, mpiexec):
    cases = [{"name": name, "path": str(data_files[file]), "read": read, "options": {**KW, **options}}
             for name, (file, read, options, _) in CASES.items()]
    (tmp_path / "cases.json").write_text(json.dumps(cases))
    code, _, err = _run([mpiexec, "-n", str(ranks), sys.executable, str(SCRIPT), tmp_path / "cases.json", tmp_path],
                        env={"HYBRIDVR_MPI_ROUND_BYTES": str(ROUND_BYTES)})
    assert code == 0, err
    wrong = []
    for case in cases:
        name = case["name"]
        file, read, _, sends = CASES[name]
        got = np.load(tmp_path / f"{name}.npy")
        whole = hybridvr.load(data_files[file])
        serial = hybridvr.render(whole, **case["options"]).rgba
        if isinstance(whole, hybridvr.PointCloud) or case["options"].get("sampler") == "kernel":
            # Kernel totals add in another order across ranks (DESIGN): within 1/255 of
            # the serial image, and the bytes of P simulated ranks.
            simulated = hybridvr.render(whole, comm=SimulatedComm(ranks), **case["options"]).rgba
            same = got.tobytes() == simulated.tobytes() and np.abs(got - serial).max() <= 1 / 255
        else:
            same = got.tobytes() == serial.tobytes()
        if not same:
            wrong.append(f"{name}: differs from the serial image")
        # The case really sent what it is meant to exercise, in many rounds.
        report = json.loads((tmp_path / f"{name}.json").read_text())
        stats = report["stats"]
        sent = {"samples": stats["samples_sent"] > 0, "items": stats["elements_sent"] > 0,
                "nearest": stats["samples_nearest"] > 0}
        if {what for what, yes in sent.items() if yes} != sends or stats["bytes_sent"] <= 2 * ROUND_BYTES:
            wrong.append(f"{name}: the exchange sent {stats}, expected {sorted(sends)} in several rounds")
        if file in SENT_BY_ROOT and read == "load":
            received = [int(re.search(r"(\d+) bytes received from rank 0", notes[-1]).group(1))
                        for notes in report["notes"][1:]]
            if min(received) <= 2 * ROUND_BYTES:
                wrong.append(f"{name}: rank 0 sent pieces of only {received} bytes")
    assert not wrong, "\n".join(wrong)


def test_cli_render_in_small_rounds_writes_the_serial_png(data_files, tmp_path, mpiexec):
    # The reproduction: HYBRIDVR_MPI_ROUND_BYTES=20000 mpiexec -n 2 hybridvr render FILE
    code, _, err = _run([mpiexec, "-n", "2", HYBRIDVR, "render", data_files["vti"],
                         "--size", "64x48", "-o", tmp_path / "mpi.png"], env={"HYBRIDVR_MPI_ROUND_BYTES": "20000"})
    assert code == 0, err
    assert main(["render", str(data_files["vti"]), "--size", "64x48", "-o", str(tmp_path / "serial.png")]) == 0
    assert (tmp_path / "mpi.png").read_bytes() == (tmp_path / "serial.png").read_bytes()


def test_a_read_failing_on_one_rank_ends_the_job_with_one_line(tmp_path, mpiexec):
    np.savez(tmp_path / "other.npz", a=np.zeros(3))  # an .npz, but not one hybridvr wrote
    code, out, err = _run([mpiexec, "-n", "2", HYBRIDVR, "render",
                           tmp_path / "other.npz", "-o", tmp_path / "x.png"], timeout=120)
    assert code != 0
    lines = [line for line in messages(err) if line.startswith("hybridvr:")]  # not the progress lines
    assert len(lines) == 1 and lines[0].startswith("hybridvr: rank 0 of 2: ReadError: "), err
    assert "other.npz" in lines[0] and "Traceback" not in err
