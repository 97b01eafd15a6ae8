"""hybridvr view's server through a real HTTP and websocket client (aiohttp): the token,
403s, the loopback bind, the message protocol, bad input, cancellation, saving."""

import json
import re
import subprocess
import threading

import aiohttp  # in the test extra: a plain import (missing = failure, not a skip)
import numpy as np
import pytest

import hybridvr
from hybridvr import Camera, _core
from hybridvr.errors import InvalidParameterError, RenderCancelled
from hybridvr.viewer import interaction, server as viewer_server
from hybridvr.viewer.backend import Backend

from _viewer import HYBRIDVR, png_array, running_viewer, small_mesh, with_client

SMALL = {"size": (48, 40), "samples": 24}


@pytest.fixture(scope="module")
def mesh():
    return small_mesh()


def test_url_on_its_own_line_and_the_page_needs_the_token(mesh):
    with running_viewer(mesh, **SMALL) as (server, out):
        lines = out.getvalue().splitlines()
        assert re.fullmatch(r"http://127\.0\.0\.1:(\d+)/\?token=[A-Za-z0-9_-]{20,}", lines[0])
        assert lines[0] == server.url and f":{server.port}/" in lines[0]
        assert server.sock.getsockname()[0] == "127.0.0.1"

        async def script(client, http):
            page = await http.get(f"/?token={server.token}", allow_redirects=False)
            assert page.status == 200
            html = await page.text()
            assert 'id="frame"' in html and server.token in html
            for path in ("/", "/state", "/static/viewer.js", "/ws"):
                for query in ("", "?token=", "?token=wrong" + server.token[5:]):
                    response = await http.get(path + query, allow_redirects=False)
                    assert response.status == 403, (path, query)
            script_file = await http.get(f"/static/viewer.js?token={server.token}")
            assert script_file.status == 200 and "hybridvrViewer" in await script_file.text()
            with pytest.raises(aiohttp.WSServerHandshakeError, match="403"):
                await http.ws_connect("/ws?token=nope")
            header = await http.get("/state", headers={"Authorization": f"token {server.token}"})
            assert header.status == 200
        with_client(server, script)


def test_a_given_port_is_used_and_the_tokens_differ(mesh):
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with running_viewer(mesh, port=port, **SMALL) as (first, out):
        assert first.port == port and out.getvalue().startswith(f"http://127.0.0.1:{port}/?token=")
        with pytest.raises(InvalidParameterError, match=f"--port {port}: cannot listen"):
            viewer_server.bind_socket("127.0.0.1", port)
        with running_viewer(mesh, **SMALL) as (second, _):
            assert second.token != first.token and second.port not in (0, port)


def test_another_host_prints_a_warning(capsys):
    assert viewer_server.warn_if_exposed("127.0.0.1") is None
    text = viewer_server.warn_if_exposed("0.0.0.0")
    assert "warning: listening on 0.0.0.0" in text and "ssh -L" in capsys.readouterr().err
    with pytest.raises(InvalidParameterError, match="--port 70000"):
        viewer_server.bind_socket("127.0.0.1", 70000)


def test_protocol_state_summary_frames_preview_then_full(mesh):
    with running_viewer(mesh, **SMALL) as (server, _):
        async def script(client, http):
            state = await client.next("state")
            assert state["state"]["size"] == [48, 40] and state["state"]["field"] == "density"
            summary = await client.next("summary")
            assert len(summary["counts"]) == len(summary["edges"]) - 1 == 64
            values = mesh.field("density").values
            assert summary["range"] == [float(values.min()), float(values.max())]
            assert sum(summary["counts"]) == values.size
            header, png = await client.next("frame")
            assert header["quality"] == "full" and png_array(png).shape == (40, 48, 3)
            camera = Camera.from_dict(header["camera"])
            await client.send({"type": "interact", "action": "orbit", "dx": 30, "dy": -12, "width": 480,
                               "height": 400})
            preview, small = await client.next("frame")
            assert preview["quality"] == "preview" and png_array(small).shape == (10, 12, 3)
            expected = interaction.orbit(camera.copy(), 30, -12, 480, 400)
            np.testing.assert_allclose(preview["camera"]["position"], expected.position, rtol=0, atol=1e-12)
            full, big = await client.next("frame")  # after the rest time, without "end"
            assert full["quality"] == "full" and full["camera"] == preview["camera"]
            assert png_array(big).shape == (40, 48, 3) and not np.array_equal(png_array(big), png_array(png))
            served = await (await http.get(f"/state?token={server.token}")).json()
            assert served["state"]["camera"] == full["camera"]
            await client.send({"type": "reset"})
            reset, _ = await client.next("frame", where=lambda h: h["quality"] == "full")
            fitted = Camera.fit(mesh.bounds, direction=expected.direction_of_projection, view_up=expected.view_up)
            np.testing.assert_allclose(reset["camera"]["position"], fitted.position, atol=1e-9)
        with_client(server, script)


def test_the_frame_is_the_render_of_the_state(mesh):
    with running_viewer(mesh, colormap="inferno", **SMALL) as (server, _):
        async def script(client, http):
            await client.next("frame")
            await client.send({"type": "set", "changes": {"opacity": "0:0,0.5:0.3,1:0.8", "range": [0.1, 0.9]}})
            header, png = await client.next("frame")
            return header, png
        header, png = with_client(server, script)
    tf = hybridvr.TransferFunction(colormap="inferno", range=(0.1, 0.9), opacity=[(0, 0), (0.5, 0.3), (1, 0.8)])
    reference = hybridvr.render(mesh, "density", camera=Camera.from_dict(header["camera"]), transfer_function=tf,
                                width=48, height=40, samples=24)
    np.testing.assert_array_equal(png_array(png), reference.image())


@pytest.mark.parametrize("changes, match", [
    ({"field": "nope"}, "field 'nope' not found; the data has 'density', 'region'"),
    ({"opacity": "0:0,abc"}, "opacity '0:0,abc': point 1"),
    ({"opacity": "0:0,0.5:2"}, "point 1 has opacity 2, expected 0..1"),
    ({"opacity": "0.5:0,0.1:1"}, "must be sorted"),
    ({"size": [99999, 10]}, "size: width = 99999, expected an integer from 1 to 4096"),
    ({"samples": "many"}, "samples = 'many'"),
    ({"range": ["a", "1"]}, "range = \\['a', '1'\\]"),
    ({"colormap": "no-such-map"}, "unknown colormap name"),
    ({"sampler": "direct"}, "sampler='direct' samples RectilinearGrid data only"),
    ({"scale": "log", "range": [-1, 1]}, "range -1,1: -1 is not > 0"),
    ({"colour": "red"}, "unknown setting 'colour'"),
])
def test_bad_input_is_a_message_and_the_server_goes_on(mesh, changes, match):
    with running_viewer(mesh, **SMALL) as (server, _):
        async def script(client, http):
            first, _ = await client.next("frame")
            await client.send({"type": "set", "changes": changes})
            error = await client.next("error")
            assert re.search(match, error["message"]), error["message"]
            await client.send({"type": "set", "changes": {"samples": 20}})  # still serving
            header, _ = await client.next("frame", where=lambda h: h["id"] > first["id"])
            served = await (await http.get(f"/state?token={server.token}")).json()
            assert served["state"]["samples"] == 20
            for key in changes:  # the bad change left nothing behind
                if key in served["state"] and key != "samples":
                    assert served["state"][key] != changes[key]
        with_client(server, script)


@pytest.mark.parametrize("message, match", [
    ("not json", "message is not JSON"),
    ({"type": "fly"}, "message type 'fly' unknown"),
    ({"type": "interact", "action": "orbit", "dx": "x", "dy": 0, "width": 10, "height": 10}, "dx = 'x'"),
    ({"type": "interact", "action": "orbit", "dx": 1, "dy": 0, "width": 0, "height": 10}, "width = 0, expected a finite number > 0"),
    ({"type": "interact", "action": "spin"}, "action 'spin'"),
    ({"type": "camera", "camera": {"position": [0, 0, 0], "focal_point": [0, 0, 0]}}, "equals focal_point"),
    ({"type": "save", "name": "../x"}, "save: name '../x'"),
])
def test_bad_messages_are_answered_with_an_error(mesh, message, match):
    with running_viewer(mesh, **SMALL) as (server, _):
        async def script(client, http):
            await client.next("frame")
            await client.ws.send_str(message if isinstance(message, str) else json.dumps(message))
            error = await client.next("error")
            assert re.search(match, error["message"]), error["message"]
            await client.send({"type": "end"})
            await client.next("frame")
        with_client(server, script)


def test_log_scale_of_a_field_with_values_below_zero_is_refused(mesh):
    mesh = small_mesh()
    mesh.point_data["signed"] = mesh.point_data["density"] - 0.5
    with running_viewer(mesh, **SMALL) as (server, _):
        async def script(client, http):
            await client.next("frame")
            await client.send({"type": "set", "changes": {"field": "signed", "scale": "log"}})
            error = await client.next("error")
            assert "scale log: field 'signed' has" in error["message"] and "<= 0" in error["message"]
            state = await client.next("state")
            assert state["state"]["scale"] == "linear" and state["state"]["field"] == "density"
            await client.send({"type": "set", "changes": {"scale": "log"}})  # density is > 0
            summary = await client.next("summary", where=lambda s: s["log"])
            assert summary["range"][0] > 0 and summary["edges"][0] == pytest.approx(np.log10(summary["range"][0]))
            await client.next("frame", where=lambda h: h["quality"] == "full")
        with_client(server, script)


def test_request_cancel_stops_a_render_inside_the_core():
    mesh = small_mesh(200_000)
    stages = []
    timer = threading.Timer(0.5, _core.request_cancel)

    def progress(stage):
        stages.append(stage)
        if stage == "stage1":
            timer.start()
    with pytest.raises(RenderCancelled, match=r"cancelled \(request_cancel\)"):
        hybridvr.render(mesh, "density", width=512, height=512, samples=2000, progress=progress)
    assert stages[-1] in ("stage1", "partition", "exchange", "stage3")  # never got to the end
    _core.clear_cancel_request()
    assert hybridvr.render(mesh, "density", width=8, height=8, samples=8).rgba.shape == (8, 8, 4)


class _SlowBackend(Backend):
    """A Backend that says when a render reached the core (stage 1)."""

    def __init__(self, data):
        super().__init__(data, preview_grid=0)
        self.in_core = threading.Event()

    def run(self, name, *args, cancelled=None):
        if name != "render":
            return super().run(name, *args, cancelled=cancelled)

        def check(stage):
            if cancelled():
                raise RenderCancelled("before " + stage)
            if stage == "stage1":
                self.in_core.set()
        from hybridvr.viewer.backend import COMMANDS
        return COMMANDS["render"](self.piece, self.comm, *args, progress=check)


def test_a_newer_event_cancels_the_frame_in_progress():
    from hybridvr.viewer.session import ViewSession, default_state

    backend = _SlowBackend(small_mesh(200_000))
    frames, messages = [], []
    state = default_state(backend, size=(512, 512), samples=2000)
    session = ViewSession(backend, state, frames.append, messages.append, rest_seconds=60)
    try:
        assert backend.in_core.wait(60)  # the first full frame is in the core
        session.handle({"type": "set", "changes": {"size": [16, 16], "samples": 8}})
        deadline = threading.Event()
        for _ in range(600):
            if frames:
                break
            deadline.wait(0.1)
        assert frames and session.cancelled == 1
        assert (frames[0].width, frames[0].height) == (16, 16)  # the stale 512 x 512 frame never came
    finally:
        session.close()
    assert not [m for m in messages if m["type"] == "error"]


def test_save_writes_what_render_scene_and_movie_path_take(tmp_path, mesh):
    from hybridvr.npz import save_npz

    data_file = tmp_path / "mesh.npz"
    save_npz(data_file, mesh)
    data = hybridvr.load(str(data_file))
    with running_viewer(data, source_file=str(data_file), save_dir=tmp_path, colormap="magma",
                        options={"large_element_samples": 50}, **SMALL) \
            as (server, _):
        async def script(client, http):
            await client.next("frame")
            await client.send({"type": "set", "changes": {"opacity": [[0.1, 0], [0.9, 0.7]], "range": [0, 1]}})
            await client.send({"type": "interact", "action": "orbit", "dx": 40, "dy": 10, "width": 48,
                               "height": 40})
            await client.send({"type": "save", "name": "first"})
            first = await client.next("saved")
            await client.send({"type": "interact", "action": "dolly", "steps": 2})
            await client.send({"type": "save", "name": "second"})
            second = await client.next("saved")
            return first, second
        first, second = with_client(server, script)
    assert second["keyframes"] == 2 and first["files"][0].endswith("first.png")
    scene = (tmp_path / "first.toml").read_text()
    assert 'camera = "first.camera.json"' in scene and 'colormap = "magma"' in scene
    assert "large-element-samples = 50" in scene
    out = tmp_path / "batch.png"
    run = subprocess.run([*HYBRIDVR, "render", "--scene", str(tmp_path / "first.toml"),
                          "-o", str(out)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    np.testing.assert_array_equal(png_array(out.read_bytes()), png_array((tmp_path / "first.png").read_bytes()))
    frames = tmp_path / "frames"
    run = subprocess.run([*HYBRIDVR, "movie", str(data_file), "--path",
                          str(tmp_path / "viewer-path.json"), "--frames", "2", "--size", "48x40", "--samples", "24",
                          "--colormap", "magma", "--opacity", "0.1:0,0.9:0.7", "--range", "0,1",
                          "--output-dir", str(frames)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    for index, name in enumerate(("first", "second")):
        np.testing.assert_array_equal(png_array((frames / f"frame_{index:05d}.png").read_bytes()),
                                      png_array((tmp_path / f"{name}.png").read_bytes()))


# --------------------------------------------------------------------------------------------
# The trackball against VTK's own camera and renderer (vtkInteractorStyleTrackballCamera's
# Rotate, Pan and Dolly, written out with VTK calls).

def _vtk_camera(camera):
    from vtkmodules.vtkRenderingCore import vtkCamera

    c = vtkCamera()
    c.SetPosition(*camera.position)
    c.SetFocalPoint(*camera.focal_point)
    c.SetViewUp(*camera.view_up)
    c.SetViewAngle(camera.view_angle)
    c.SetParallelProjection(camera.parallel_projection)
    c.SetParallelScale(camera.parallel_scale)
    return c


def vtk_rotate(camera, dx, dy, width, height):
    c = _vtk_camera(camera)
    c.Azimuth(dx * (-20.0 / width) * 10.0)
    c.Elevation((-dy) * (-20.0 / height) * 10.0)  # VTK's y grows upwards
    c.OrthogonalizeViewUp()
    return c


def vtk_pan(camera, dx, dy, width, height):
    import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (the window class behind vtkRenderWindow)
    from vtkmodules.vtkRenderingCore import vtkRenderer, vtkRenderWindow

    c = _vtk_camera(camera)
    renderer = vtkRenderer()
    renderer.SetActiveCamera(c)
    window = vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.AddRenderer(renderer)
    window.SetSize(width, height)

    def to_world(x, y, z):
        renderer.SetDisplayPoint(x, y, z)
        renderer.DisplayToWorld()
        w = renderer.GetWorldPoint()
        return np.array(w[:3]) / w[3]
    renderer.SetWorldPoint(*c.GetFocalPoint(), 1.0)
    renderer.WorldToDisplay()
    x, y, z = renderer.GetDisplayPoint()
    motion = to_world(x, y, z) - to_world(x + dx, y - dy, z)
    c.SetFocalPoint(*(np.array(c.GetFocalPoint()) + motion))
    c.SetPosition(*(np.array(c.GetPosition()) + motion))
    return c


@pytest.mark.parametrize("parallel", [False, True])
@pytest.mark.parametrize("dx, dy", [(25, 0), (0, -40), (-13, 31)])
def test_trackball_moves_the_camera_as_vtk_does(dx, dy, parallel):
    start = Camera((1.0, -4.0, 2.0), (0.2, 0.1, -0.3), view_up=(0, 0, 1), view_angle=35.0,
                   parallel_projection=parallel, parallel_scale=1.7)
    ours = interaction.orbit(start.copy(), dx, dy, 300, 200)
    theirs = vtk_rotate(start, dx, dy, 300, 200)
    np.testing.assert_allclose(ours.position, theirs.GetPosition(), atol=1e-9)
    np.testing.assert_allclose(ours.view_up, theirs.GetViewUp(), atol=1e-9)
    ours = interaction.pan(start.copy(), dx, dy, 300, 200)
    theirs = vtk_pan(start, dx, dy, 300, 200)
    np.testing.assert_allclose(ours.position, theirs.GetPosition(), atol=1e-7)
    np.testing.assert_allclose(ours.focal_point, theirs.GetFocalPoint(), atol=1e-7)
    ours = interaction.dolly(start.copy(), 3)
    theirs = _vtk_camera(start)
    if parallel:
        theirs.SetParallelScale(theirs.GetParallelScale() / 1.1**6)
        assert ours.parallel_scale == pytest.approx(theirs.GetParallelScale(), rel=1e-12)
    else:
        theirs.Dolly(1.1**6)
        np.testing.assert_allclose(ours.position, theirs.GetPosition(), atol=1e-9)


@pytest.mark.parametrize("name", ["hybridvr.viewer.interaction", "hybridvr.viewer.state", "hybridvr.viewer.session",
                                  "hybridvr.viewer.proxy",
                                  "hybridvr.viewer.server", "hybridvr.viewer.widget"])
def test_docstring_examples(name):
    import doctest
    import importlib

    failures, attempted = doctest.testmod(importlib.import_module(name),
                                          optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert failures == 0 and attempted > 0
