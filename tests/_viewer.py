"""Helpers of the viewer tests: a server on a small mesh in a background thread, and an
aiohttp websocket client that collects its messages."""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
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
