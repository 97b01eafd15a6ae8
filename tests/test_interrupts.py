"""Ctrl-C and SIGTERM end a render promptly, with no partial output (the C++ loops poll
a flag that a C-level handler sets while the core runs without the GIL)."""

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
