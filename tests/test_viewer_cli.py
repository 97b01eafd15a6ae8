"""``hybridvr view`` as a user types it: the URL line, --port, --host, --no-browser, the
token (403 over HTTP and the websocket), exit 130 when the page closes or on Ctrl-C, the
demo data without FILE, every render option reaching the frame (the frame equals
``hybridvr render`` with the same options), and "save" writing the files that ``hybridvr
render --scene`` and ``hybridvr movie --path`` take (rendered again through the CLI)."""

import re
import signal
import socket
import subprocess
import time

import numpy as np
import pytest

from _viewer import HYBRIDVR, end_view, png_array, session_at, small_mesh, viewing

aiohttp = pytest.importorskip("aiohttp")  # in the test extra: CI has it

SMALL = ["--size", "48x40", "--samples", "24"]


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory):
    from hybridvr.npz import save_npz

    path = tmp_path_factory.mktemp("viewer_cli") / "mesh.npz"
    save_npz(path, small_mesh())
    return path


def _free_port():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _cli(*arguments, timeout=300):
    return subprocess.run([*HYBRIDVR, *map(str, arguments)], capture_output=True, text=True, timeout=timeout)


def test_url_port_token_and_closing_the_page_exits_130(mesh_file):
    port = _free_port()
    with viewing(str(mesh_file), "--no-browser", "--port", str(port), "--close-grace", "0.3", *SMALL) \
            as (process, url):
        match = re.fullmatch(r"http://127\.0\.0\.1:(\d+)/\?token=([A-Za-z0-9_-]{20,})", url)
        assert match and int(match[1]) == port
        base, token = url.split("/?token=")

        async def script(client, http):
            page = await http.get(url, allow_redirects=False)
            assert page.status == 200 and 'id="frame"' in await page.text()
            for bad in ("/", "/?token=", f"/?token={token[:-1]}", "/state", "/ws"):
                assert (await http.get(base + bad, allow_redirects=False)).status == 403, bad
            with pytest.raises(aiohttp.WSServerHandshakeError, match="403"):
                await http.ws_connect(f"{base}/ws?token=x{token}")
            header, png = await client.next("frame")
            return header, png
        header, png = session_at(url, script)
        assert header["quality"] == "full" and png_array(png).shape == (40, 48, 3)
        closed = time.monotonic()
        code, err = end_view(process)  # the only page closed: the server ends
    assert code == 130, err
    assert time.monotonic() - closed < 30


def test_no_file_shows_the_demo_and_ctrl_c_exits_130(tmp_path):
    from hybridvr.demo import demo_tets

    with viewing("--no-browser", "--tets", "3000", "--host", "0.0.0.0", "--size", "40x32", "--samples", "16") \
            as (process, url):
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+/\?token=[A-Za-z0-9_-]{20,}", url)  # a wildcard has loopback

        async def script(client, http):
            state = await client.next("state")
            summary = await client.next("summary")
            header, png = await client.next("frame")
            return state, summary, png
        state, summary, png = session_at(url, script)
        process.send_signal(signal.SIGINT)  # Ctrl-C
        code, err = end_view(process)
    assert code == 130, err
    assert "warning: listening on 0.0.0.0" in err
    assert state["state"]["field"] == "density" and state["state"]["fields"] == ["density", "region"]
    assert sum(summary["counts"]) == len(demo_tets(target_tets=3000)["points"])
    # The demo's look: the same picture as hybridvr demo at that size.
    run = _cli("demo", "--tets", "3000", "--size", "40x32", "--samples", "16", "-o", tmp_path / "demo.png")
    assert run.returncode == 0, run.stderr
    np.testing.assert_array_equal(png_array(png), png_array((tmp_path / "demo.png").read_bytes()))


def test_the_browser_opens_the_url_unless_no_browser(tmp_path, mesh_file):
    import sys

    opened = tmp_path / "opened.txt"
    # webbrowser (Python's, which the viewer calls) runs $BROWSER with the URL for %s.
    browser = f"{sys.executable} -c \"import sys; open(sys.argv[1], 'w').write(sys.argv[2])\" {opened} %s"
    with viewing(str(mesh_file), *SMALL, env={"BROWSER": browser}) as (process, url):
        for _ in range(600):
            if opened.exists() and opened.read_text():
                break
            time.sleep(0.1)
        assert opened.read_text() == url
        process.send_signal(signal.SIGINT)
        code, err = end_view(process)
    assert code == 130, err
    opened.unlink()
    with viewing(str(mesh_file), "--no-browser", *SMALL, env={"BROWSER": browser}) as (process, url):
        async def script(client, http):
            return await client.next("frame")  # by then the browser would have been opened
        session_at(url, script)
        process.send_signal(signal.SIGINT)
        code, err = end_view(process)
    assert code == 130 and not opened.exists()


#: Render options given to both hybridvr view and hybridvr render.
LOOK = ["--field", "density", "--colormap", "magma", "--opacity", "10%:0,60%:0.3,90%:0.8", "--range", "0.05,0.9",
        "--azimuth", "30", "--elevation", "-10", "--zoom", "1.2", "--background", "0.1,0.1,0.2",
        "--large-element-samples", "50", "--unit-distance", "0.05", *SMALL]


def test_render_options_reach_the_frame_and_save_round_trips_through_the_cli(mesh_file, tmp_path):
    with viewing(str(mesh_file), "--no-browser", "--save-dir", str(tmp_path), "--close-grace", "0.3", *LOOK) \
            as (process, url):
        async def script(client, http):
            first, png = await client.next("frame")
            await client.send({"type": "save", "name": "found"})
            found = await client.next("saved")
            await client.send({"type": "interact", "action": "orbit", "dx": 30, "dy": 8, "width": 48, "height": 40})
            await client.send({"type": "save", "name": "second"})
            second = await client.next("saved")
            return png, found, second
        png, found, second = session_at(url, script)
        code, err = end_view(process)
    assert code == 130, err
    assert second["keyframes"] == 2 and found["files"][2].endswith("found.toml")
    run = _cli("render", mesh_file, *LOOK, "-o", tmp_path / "render.png")
    assert run.returncode == 0, run.stderr
    reference = png_array((tmp_path / "render.png").read_bytes())
    np.testing.assert_array_equal(png_array(png), reference)  # every option meant what render takes it to mean
    np.testing.assert_array_equal(png_array((tmp_path / "found.png").read_bytes()), reference)
    run = _cli("render", "--scene", tmp_path / "found.toml", "-o", tmp_path / "batch.png")
    assert run.returncode == 0, run.stderr
    np.testing.assert_array_equal(png_array((tmp_path / "batch.png").read_bytes()), reference)
    scene = (tmp_path / "second.toml").read_text()
    assert "large-element-samples = 50" in scene and "unit-distance = 0.05" in scene
    run = _cli("movie", mesh_file, "--path", tmp_path / "viewer-path.json", "--frames", "2",
               *[v for v in LOOK if v not in ("--azimuth", "30", "--elevation", "-10", "--zoom", "1.2")],
               "--output-dir", tmp_path / "frames")
    assert run.returncode == 0, run.stderr
    for index, name in enumerate(("found", "second")):
        np.testing.assert_array_equal(png_array((tmp_path / "frames" / f"frame_{index:05d}.png").read_bytes()),
                                      png_array((tmp_path / f"{name}.png").read_bytes()))
    # A saved scene starts a view where the last one was.
    with viewing("--scene", str(tmp_path / "second.toml"), "--no-browser", "--close-grace", "0.3") as (process, url):
        async def again(client, http):
            return await client.next("frame")
        _, png = session_at(url, again)
        code, err = end_view(process)
    assert code == 130, err
    np.testing.assert_array_equal(png_array(png), png_array((tmp_path / "second.png").read_bytes()))


def test_a_preset_colormap_is_renders_and_the_page_offers_it(mesh_file, tmp_path):
    import json

    preset = tmp_path / "two.json"
    preset.write_text(json.dumps([{"Name": "two", "RGBPoints": [0, 1, 0.2, 0, 0.5, 0.1, 0.9, 0.1, 1, 0, 0.3, 1]}]))
    other = tmp_path / "other.json"
    other.write_text(preset.read_text())
    with viewing(str(mesh_file), "--no-browser", "--colormap", str(preset), "--close-grace", "0.3", *SMALL) \
            as (process, url):
        async def script(client, http):
            state = await client.next("state")
            first, png = await client.next("frame")
            await client.send({"type": "set", "changes": {"colormap": str(other)}})  # no other file from a page
            error = await client.next("error")
            await client.send({"type": "set", "changes": {"colormap": "viridis"}})
            await client.next("frame", where=lambda h: h["id"] > first["id"])
            await client.send({"type": "set", "changes": {"colormap": state["state"]["colormap"]}})
            again = await client.next("frame", where=lambda h: h["id"] > first["id"] + 1)
            return state, png, error, again
        state, png, error, again = session_at(url, script)
        code, err = end_view(process)
    assert code == 130, err
    assert state["state"]["colormap"] == str(preset.resolve()) and str(preset.resolve()) in state["colormaps"]
    assert "unknown colormap name" in error["message"]
    run = _cli("render", mesh_file, "--colormap", preset, *SMALL, "-o", tmp_path / "render.png")
    assert run.returncode == 0, run.stderr
    reference = png_array((tmp_path / "render.png").read_bytes())
    np.testing.assert_array_equal(png_array(png), reference)
    np.testing.assert_array_equal(png_array(again[1]), reference)


@pytest.mark.parametrize("arguments, message", [
    (["--port", "70000"], "--port '70000': expected an integer from 0 (a free port) to 65535"),
    (["--field", "nope"], "field 'nope' not found"),
    (["--samples", "20000"], "samples = 20000, expected an integer from 1 to 10000"),
    (["--size", "5000x10"], "size: width = 5000, expected an integer from 1 to 4096"),
    (["--opacity", "50%:0,10%:1"], "must be sorted"),
    (["--colormap", "no-such-map"], "unknown colormap name"),
    (["--preview-grid", "3"], "--preview-grid '3': expected auto, 0 (off) or an integer from 8 to 512"),
    (["--scale", "log", "--range", "-1,1"], "range -1,1: -1 is not > 0"),
])
def test_bad_command_line_values_are_one_line_and_exit_2(mesh_file, arguments, message):
    run = _cli("view", mesh_file, "--no-browser", *arguments, timeout=120)
    assert run.returncode == 2, run.stderr
    lines = [line for line in run.stderr.splitlines() if line.startswith("hybridvr")]
    assert len(lines) == 1 and lines[0].startswith("hybridvr: error: ") and message in lines[0], run.stderr
    assert "Traceback" not in run.stderr and not run.stdout.count("http://")


def test_a_port_in_use_is_one_line(mesh_file):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        run = _cli("view", mesh_file, "--no-browser", "--port", port, timeout=120)
    assert run.returncode == 2 and f"hybridvr: error: --port {port}: cannot listen on 127.0.0.1:{port}" in run.stderr
