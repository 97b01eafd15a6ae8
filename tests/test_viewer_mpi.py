"""hybridvr view under mpiexec: rank 0 serves, every rank renders its piece (per-rank
reads; the demo split), the page's changes reach every rank, and closing the page or
Ctrl-C ends every rank with exit status 130."""

import signal
import subprocess
import time

import numpy as np
import pytest

import hybridvr
from hybridvr import Camera

from _viewer import HYBRIDVR, end_view, png_array, session_at, small_mesh, start_view



def _start(mpiexec, path, ranks, *options):
    """``mpiexec -n RANKS hybridvr view PATH ...`` once it printed its URL."""
    return start_view(str(path), "--no-browser", "--size", "40x32", "--samples", "20", *options,
                      launcher=(mpiexec, "-n", str(ranks)))


def _end(process):
    return end_view(process)


def _session(url, script):
    return session_at(url, lambda client, http: script(client))


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory):
    from hybridvr.npz import save_npz

    path = tmp_path_factory.mktemp("viewer_mpi") / "mesh.npz"
    save_npz(path, small_mesh())
    return path


def test_every_rank_renders_and_closing_the_page_ends_the_job(mesh_file, mpiexec):
    pytest.importorskip("mpi4py")
    process, url = _start(mpiexec, mesh_file, 2, "--close-grace", "0.5", "--preview-grid", "12")
    try:
        async def script(client):
            first, png = await client.next("frame")
            await client.send({"type": "set", "changes": {"field": "nope"}})
            error = await client.next("error")
            await client.send({"type": "set", "changes": {"opacity": "0:0,1:0.6"}})
            await client.send({"type": "interact", "action": "orbit", "dx": 12, "dy": 5, "width": 40,
                               "height": 32})
            preview = await client.next("frame", where=lambda h: h["quality"] == "preview")
            moved, moved_png = await client.next("frame", where=lambda h: h["quality"] == "full" and h["id"] > 1)
            return first, png, error, preview, moved, moved_png
        first, png, error, preview, moved, moved_png = _session(url, script)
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
    # The preview: the stand-in grid merged from both ranks' pieces (sums in another order
    # than one process's: a last-bit difference may move a pixel by a level).
    from hybridvr.viewer import proxy

    header, preview_png = preview
    grid = proxy.preview_grid(data, data.bounds, proxy.grid_dims(data.bounds, 12))
    span = data.field("density").finite_range()
    stand_in = hybridvr.render(grid, "density", camera=Camera.from_dict(header["camera"]), width=10, height=8,
                               samples=16, transfer_function=hybridvr.TransferFunction(range=span,
                                                                                       opacity=[(0, 0), (1, 0.6)]))
    assert np.abs(png_array(preview_png).astype(int) - stand_in.image().astype(int)).max() <= 2


def test_the_demo_on_every_rank_and_ctrl_c_ends_every_rank(tmp_path, mpiexec):
    pytest.importorskip("mpi4py")
    process, url = start_view("--no-browser", "--tets", "3000", "--size", "40x32", "--samples", "20",
                              launcher=(mpiexec, "-n", "2"))

    async def script(client):
        return await client.next("frame")
    try:
        _, png = _session(url, script)
        sent = time.monotonic()
        process.send_signal(signal.SIGINT)  # as Ctrl-C in a terminal: mpiexec passes it on to every rank
    finally:
        code, err = _end(process)
    assert code == 130, err
    assert time.monotonic() - sent < 30
    run = subprocess.run([*HYBRIDVR, "demo", "--tets", "3000", "--size", "40x32", "--samples", "20", "-o",
                          str(tmp_path / "demo.png")], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    np.testing.assert_array_equal(png_array(png), png_array((tmp_path / "demo.png").read_bytes()))
