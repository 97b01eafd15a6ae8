"""Helpers of the viewer tests: a server on a small mesh in a background thread, and an
aiohttp websocket client that collects its messages."""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import sys
import threading

import numpy as np

import hybridvr
from hybridvr.demo import demo_tets


def small_mesh(tets=3000):
    d = demo_tets(target_tets=tets)
    return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"],
                                     cell_data=d["cell_data"])


@contextlib.contextmanager
def running_viewer(data=None, **options):
    """(server, printed text) of hybridvr.viewer.view(data, ...) serving in a thread."""
    from hybridvr.viewer import view

    ready, box, out = threading.Event(), {}, io.StringIO()
    options.setdefault("close_grace", None)

    def started(server):
        box["server"] = server
        ready.set()

    def run():
        try:
            box["code"] = view(data, open_browser=False, ready=started, out=out, **options)
        finally:
            ready.set()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    assert ready.wait(120), "the viewer did not start"
    server = box["server"]
    try:
        yield server, out
    finally:
        server.stop(0)
        thread.join(60)
        assert not thread.is_alive()


def png_array(data):
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)))


class Client:
    """A websocket client of one viewer: send(), and next(kind) for the next message
    of that type (frames come as (header, PNG bytes))."""

    def __init__(self, ws):
        self.ws, self.seen = ws, []

    async def send(self, message):
        await self.ws.send_str(json.dumps(message))

    async def next(self, kind, timeout=60, where=None):
        """The next message of type `kind` (and matching `where`), skipping the others."""
        async def wait():
            while True:
                message = await self.ws.receive()
                if message.type.name != "TEXT":
                    raise AssertionError(f"expected a text message, got {message.type.name}")
                data = json.loads(message.data)
                if data["type"] == "frame":
                    binary = await self.ws.receive()
                    assert binary.type.name == "BINARY"
                    data = (data, binary.data)
                self.seen.append(data)
                header = data[0] if isinstance(data, tuple) else data
                if header["type"] == kind and (where is None or where(header)):
                    return data
        return await asyncio.wait_for(wait(), timeout)


def with_client(server, script, token=None):
    """Run `script(client, http)` (a coroutine function) against `server`."""
    import aiohttp

    async def main():
        base = f"http://127.0.0.1:{server.port}"
        async with aiohttp.ClientSession(base) as http:
            async with http.ws_connect(f"/ws?token={token or server.token}") as ws:
                return await script(Client(ws), http)
    return asyncio.run(main())


#: The hybridvr command, run by this Python.
HYBRIDVR = [sys.executable, "-c", "import sys; from hybridvr.cli import main; sys.exit(main(sys.argv[1:]))"]


def start_view(*arguments, launcher=(), env=None):
    """(process, URL) of ``[launcher] hybridvr view ARGUMENTS`` started as a user would,
    once it printed its URL line (the process in a session of its own, for killpg)."""
    import os
    import subprocess
    import time

    process = subprocess.Popen([*launcher, *HYBRIDVR, "view", *arguments], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True,
                               env={**os.environ, "OMP_NUM_THREADS": "1", **(env or {})})
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if line.startswith("http://"):
            return process, line.rstrip("\n")
        if not line and process.poll() is not None:
            raise AssertionError(f"hybridvr view ended ({process.returncode}) before its URL: {process.stderr.read()}")
    process.kill()
    raise AssertionError("no URL within 180 s")


@contextlib.contextmanager
def viewing(*arguments, launcher=(), env=None):
    """start_view() as a context: whatever is left of the process at the end is killed."""
    import os
    import signal

    process, url = start_view(*arguments, launcher=launcher, env=env)
    try:
        yield process, url
    finally:
        if process.poll() is None:
            try:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            process.communicate()


def end_view(process, timeout=60):
    """(exit status, stderr) once the process ends; whatever is left of it is killed."""
    import os
    import signal

    try:
        _, err = process.communicate(timeout=timeout)
        return process.returncode, err
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def session_at(url, script):
    """Run `script(client, http)` against the viewer at `url` (its printed line)."""
    import aiohttp

    base, token = url.split("/?token=")

    async def main():
        async with aiohttp.ClientSession(base) as http:
            async with http.ws_connect(f"/ws?token={token}") as ws:
                return await script(Client(ws), http)
    return asyncio.run(main())
