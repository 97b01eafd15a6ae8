"""hybridvr view under mpiexec: rank 0 serves, every rank renders its piece (per-rank
reads), the page's changes reach every rank, and closing the page or Ctrl-C ends every
rank with exit status 130."""

import asyncio
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import hybridvr
from hybridvr import Camera

from _viewer import Client, png_array, small_mesh

VIEW = [sys.executable, "-m", "hybridvr.viewer"]


def _start(mpiexec, path, ranks, *options):
    process = subprocess.Popen([mpiexec, "-n", str(ranks), *VIEW, str(path), "--no-browser", "--size", "40x32",
                                "--samples", "20", *options], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, start_new_session=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if line.startswith("http://"):
            return process, line.strip()
        assert line or process.poll() is None, process.stderr.read()
    raise AssertionError("no URL within 120 s")


def _end(process):
    try:
        _, err = process.communicate(timeout=60)
        return process.returncode, err
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)  # whatever is left of the job
        except ProcessLookupError:
            pass


def _session(url, script):
    import aiohttp

    base, token = url.split("/?token=")

    async def main():
        async with aiohttp.ClientSession() as http:
            async with http.ws_connect(f"{base}/ws?token={token}") as ws:
                return await script(Client(ws))
    return asyncio.run(main())


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory):
    from hybridvr.npz import save_npz

    path = tmp_path_factory.mktemp("viewer_mpi") / "mesh.npz"
    save_npz(path, small_mesh())
    return path


def test_every_rank_renders_and_closing_the_page_ends_the_job(mesh_file, mpiexec):
    process, url = _start(mpiexec, mesh_file, 2, "--close-grace", "0.5")
    try:
        async def script(client):
            first, png = await client.next("frame")
            await client.send({"type": "set", "changes": {"field": "nope"}})
            error = await client.next("error")
            await client.send({"type": "set", "changes": {"opacity": "0:0,1:0.6"}})
            await client.send({"type": "interact", "action": "orbit", "dx": 12, "dy": 5, "width": 40,
                               "height": 32})
            moved, moved_png = await client.next("frame", where=lambda h: h["quality"] == "full" and h["id"] > 1)
            return first, png, error, moved, moved_png
        first, png, error, moved, moved_png = _session(url, script)
    finally:
        code, err = _end(process)
    assert code == 130, err
    assert "field 'nope' not found" in error["message"]
    data = hybridvr.load(str(mesh_file))
    serial = hybridvr.render(data, "density", camera=Camera.from_dict(first["camera"]), width=40, height=32,
                             samples=20)
    np.testing.assert_array_equal(png_array(png), serial.image())  # the image does not depend on the ranks
    tf = hybridvr.TransferFunction(opacity=[(0, 0), (1, 0.6)])
    serial = hybridvr.render(data, "density", camera=Camera.from_dict(moved["camera"]), transfer_function=tf,
                             width=40, height=32, samples=20)
    np.testing.assert_array_equal(png_array(moved_png), serial.image())


def test_ctrl_c_ends_every_rank(mesh_file, mpiexec):
    process, url = _start(mpiexec, mesh_file, 2)

    async def script(client):
        return await client.next("frame")
    _session(url, script)
    sent = time.monotonic()
    process.send_signal(signal.SIGINT)  # as Ctrl-C in a terminal: mpiexec passes it on to every rank
    code, err = _end(process)
    assert code == 130, err
    assert time.monotonic() - sent < 30
