"""Ctrl-C and SIGTERM end a render promptly, with no partial output (the C++ loops poll
a flag that a C-level handler sets while the core runs without the GIL)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SCRIPT = Path(__file__).parent / "scripts" / "long_render.py"


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, -signal.SIGTERM)])
def test_signal_ends_the_render_promptly(tmp_path, sig, code):
    out = tmp_path / "never.png"
    process = subprocess.Popen([sys.executable, str(SCRIPT), str(out)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        while process.stdout.readline().strip() != "rendering":  # (an editable build may print first)
            assert process.poll() is None
        time.sleep(3.0)  # demo data built (about 1 s), deep in the C++ core by now
        assert process.poll() is None, "the render finished before it could be interrupted"
        sent = time.monotonic()
        process.send_signal(sig)
        process.communicate(timeout=30)
        assert time.monotonic() - sent < 5.0
    finally:
        process.kill()
    assert process.returncode == code
    assert not out.exists() and not list(tmp_path.iterdir())


def test_ctrl_c_ends_an_mpi_render_on_every_rank(mpiexec, tmp_path):
    # Ctrl-C in a terminal reaches mpiexec, which passes SIGINT on to every rank; each
    # rank's core stops within ~0.1 s and the job ends with no output file.
    out = tmp_path / "never.png"
    process = subprocess.Popen([mpiexec, "-n", "2", sys.executable, str(SCRIPT), str(out)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True,
                               env={**os.environ, "OMP_NUM_THREADS": "1"})
    try:
        while process.stdout.readline().strip() != "rendering":
            assert process.poll() is None
        time.sleep(4.0)
        assert process.poll() is None, "the render finished before it could be interrupted"
        sent = time.monotonic()
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=30)
        elapsed = time.monotonic() - sent
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)  # whatever is left of the job
        except ProcessLookupError:
            pass
    assert elapsed < 5.0, err
    assert process.returncode == 130, err  # MPICH's mpiexec passes the ranks' Abort(130) on
    assert "KeyboardInterrupt" in err
    assert not out.exists() and not list(tmp_path.iterdir())
