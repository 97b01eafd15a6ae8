"""Per-rank reads (hybridvr.io.load_pieces): each rank gets only its piece, the pieces
make the whole, and the picture is the serial one (SimulatedComm and real MPI)."""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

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
    meshio = pytest.importorskip("meshio")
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


pytest.importorskip("mpi4py")
MPIEXEC = shutil.which("mpiexec") or str(Path(sys.executable).parent / "mpiexec")


@pytest.mark.skipif(not os.path.exists(MPIEXEC), reason="no mpiexec")
@pytest.mark.parametrize("kind", ["vtu", "npy"])
def test_per_rank_reads_under_mpiexec(files, kind, tmp_path):
    out = tmp_path / "image.npy"
    script = Path(__file__).parent / "scripts" / "render_file.py"
    run = subprocess.run([MPIEXEC, "-n", "3", sys.executable, str(script), str(files[kind]), str(out)],
                         capture_output=True, text=True, timeout=120, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert run.returncode == 0, run.stderr
    whole = hybridvr.load(files[kind])
    assert np.load(out).tobytes() == hybridvr.render(whole, **KW).rgba.tobytes()
    ranks = json.loads(Path(str(out) + ".json").read_text())
    assert sum(r["cells"] for r in ranks) == whole.num_cells
    assert all(r["peak_rss_kb"] < 2_000_000 for r in ranks)  # small data: well under 2 GB per rank
