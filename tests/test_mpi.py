"""The hybrid scheme under real MPI (mpiexec -n K, oversubscribed), compared with the
serial image; and a failing rank ending the job. Each test skips without the `mpi` extra
(the `mpiexec` fixture, tests/conftest.py)."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import hybridvr
from hybridvr.demo import demo_tets
from test_stats import assert_stats_consistent

SCRIPT = Path(__file__).parent / "scripts" / "render_piece.py"


def mpirun(mpiexec, ranks, *args, timeout=120, env=None):
    process = subprocess.Popen([mpiexec, "-n", str(ranks), sys.executable, str(SCRIPT), *map(str, args)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                               env={**os.environ, "OMP_NUM_THREADS": "1", **(env or {})})
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        out, err = process.communicate()
        pytest.fail(f"mpiexec -n {ranks} hung for {timeout} s:\n{err}")
    return process.returncode, out, err


def serial_image(small_elements, camera_kind="outside"):
    d = demo_tets(n=9)
    mesh = hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])
    camera = (hybridvr.Camera.inside if camera_kind == "inside" else hybridvr.Camera.fit)(mesh.bounds)
    return hybridvr.render(mesh, "density", camera=camera, width=48, height=40, samples=48,
                           small_elements=small_elements).rgba


@pytest.mark.parametrize("ranks, small_elements, camera", [(1, "drop", "outside"), (2, "drop", "outside"),
                                                           (3, "nearest", "outside"), (4, "drop", "inside")])
def test_mpi_image_equals_serial(mpiexec, tmp_path, ranks, small_elements, camera):
    out = tmp_path / "image.npy"
    code, _, err = mpirun(mpiexec, ranks, out, small_elements, -1, camera)
    assert code == 0, err
    assert np.load(out).tobytes() == serial_image(small_elements, camera).tobytes()
    stats = json.loads(Path(str(out) + ".json").read_text())
    assert_stats_consistent(stats, ranks)  # the top level sums the ranks' dicts, as under SimulatedComm
    assert (stats["samples_sent"] + stats["elements_sent"] > 0) == (ranks > 1)


def test_exchange_in_many_small_rounds_gives_the_same_image(mpiexec, tmp_path):
    # A tiny round size makes every message travel in many pieces, as one over 2 GiB would.
    out = tmp_path / "image.npy"
    code, _, err = mpirun(mpiexec, 3, out, "drop", -1, "inside", env={"HYBRIDVR_MPI_ROUND_BYTES": "1024"})
    assert code == 0, err
    assert np.load(out).tobytes() == serial_image("drop", "inside").tobytes()
    stats = json.loads(Path(str(out) + ".json").read_text())
    assert stats["bytes_sent"] > 3 * 1024  # more than one round


def test_a_failing_rank_ends_the_job_with_its_message(mpiexec, tmp_path):
    code, _, err = mpirun(mpiexec, 3, tmp_path / "x.npy", "drop", 1, timeout=60)
    assert code != 0
    assert "hybridvr: rank 1 of 3: FieldError: field 'nope' not found" in err


def test_an_exception_outside_render_ends_the_job(mpiexec, tmp_path):
    code, _, err = mpirun(mpiexec, 3, tmp_path / "x.npy", "drop", -2, timeout=60)
    assert code != 0 and "rank 1 fails outside render" in err
