"""The viewer's web server (aiohttp): the page, its static files and one websocket per
open page, all behind a random token, as Jupyter does.

Routes (each needs ``?token=TOKEN``, else 403): ``GET /`` the page, ``GET /static/NAME``
its script and style, ``GET /state`` the settings and camera as JSON, ``GET /ws`` the
websocket. Messages are JSON text (see docs/viewer.md); each frame is a ``frame`` text
message followed by one binary message, the PNG.
"""

from __future__ import annotations

import asyncio
import ipaddress
import json
import secrets
import socket
import sys
import weakref
from importlib import resources

from ..errors import InvalidParameterError, MissingDependencyError

#: Exit status when the page was closed or Ctrl-C was pressed (the shell's for SIGINT).
EXIT_INTERRUPTED = 130
#: Seconds the server waits after the last page closed before it ends (a reload reconnects).
CLOSE_GRACE_SECONDS = 3.0
STATIC_FILES = {"viewer.js": "text/javascript", "viewer.css": "text/css"}


def _aiohttp():
    try:
        from aiohttp import web
    except ImportError:
        raise MissingDependencyError('hybridvr view needs aiohttp: pip install "hybridvr[view]"') from None
    return web


def is_loopback(host):
    """True for 127.0.0.0/8, ::1 and "localhost".

    Examples
    --------
    >>> is_loopback("127.0.0.1"), is_loopback("0.0.0.0"), is_loopback("localhost")
    (True, False, True)
    """
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _static(name):
    return resources.files("hybridvr.viewer").joinpath("static", name).read_bytes()


def bind_socket(host, port):
    """A listening TCP socket on (host, port); port 0 picks a free one."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise InvalidParameterError(f"--port {port!r}: expected 0 (a free port) to 65535")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise InvalidParameterError(f"--host {host}: cannot be resolved ({exc})") from None
    family, _, _, _, address = infos[0]
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(address)
    except OSError as exc:
        sock.close()
        raise InvalidParameterError(f"--port {port}: cannot listen on {host}:{port} ({exc.strerror})") from None
    sock.listen(64)
    sock.setblocking(False)
    return sock


class ViewerServer:
    """Serves one ViewSession to any number of pages.

    Parameters
    ----------
    make_session : callable(on_frame, on_message, on_interrupt) -> ViewSession
        Builds the session once the server's loop runs.
    host, port : str, int
        Where to listen (port 0: a free port).
    token : str, optional
        The access token (default: 32 random URL-safe characters).
    close_grace : float or None
        Seconds after the last page closed before :meth:`serve` returns; None: never.
    """

    def __init__(self, make_session, *, host="127.0.0.1", port=0, token=None, close_grace=CLOSE_GRACE_SECONDS):
        self.web = _aiohttp()
        self.make_session, self.close_grace = make_session, close_grace
        self.token = token or secrets.token_urlsafe(24)
        self.sock = bind_socket(host, port)
        self.host, self.port = host, self.sock.getsockname()[1]
        self.session = None
        self.sockets = weakref.WeakSet()
        self._loop = None
        self._done = None
        self._exit_code = 0
        self._closer = None
        self.interrupted = False  # Ctrl-C (not the page closing) ended it

    @property
    def url(self):
        host = "127.0.0.1" if self.host in ("0.0.0.0", "::", "") else self.host  # a wildcard includes loopback
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/?token={self.token}"

    # ----------------------------------------------------------------------------------------
    # HTTP.

    def _authorized(self, request):
        given = request.query.get("token", "")
        header = request.headers.get("Authorization", "")
        if header.startswith("token "):
            given = header[len("token "):]
        return secrets.compare_digest(given.encode(), self.token.encode())

    def _app(self):
        web = self.web

        @web.middleware
        async def token_required(request, handler):
            if not self._authorized(request):
                return web.Response(status=403, text="403: this hybridvr viewer needs the token of the URL it "
                                                     "printed (?token=...)\n")
            return await handler(request)

        app = web.Application(middlewares=[token_required])
        app.router.add_get("/", self._page)
        app.router.add_get("/static/{name}", self._static)
        app.router.add_get("/state", self._state)
        app.router.add_get("/ws", self._websocket)
        return app

    async def _page(self, request):
        html = _static("index.html").decode().replace("__TOKEN__", self.token)
        return self.web.Response(text=html, content_type="text/html",
                                 headers={"Cache-Control": "no-store", "Referrer-Policy": "no-referrer"})

    async def _static(self, request):
        name = request.match_info["name"]
        if name not in STATIC_FILES:
            raise self.web.HTTPNotFound()
        return self.web.Response(body=_static(name), content_type=STATIC_FILES[name])

    async def _state(self, request):
        message = self.session.state_message()
        message["frames"], message["cancelled"] = self.session.frames, self.session.cancelled
        return self.web.json_response(message)

    async def _websocket(self, request):
        ws = self.web.WebSocketResponse(heartbeat=20.0, max_msg_size=1 << 20)
        await ws.prepare(request)
        self.sockets.add(ws)
        if self._closer is not None:
            self._closer.cancel()
            self._closer = None
        self.session.handle({"type": "hello"})
        try:
            async for message in ws:
                if message.type == self.web.WSMsgType.TEXT:
                    try:
                        data = json.loads(message.data)
                    except json.JSONDecodeError as exc:
                        await ws.send_json({"type": "error", "message": f"message is not JSON ({exc})"})
                        continue
                    self.session.handle(data)
                elif message.type == self.web.WSMsgType.BINARY:
                    await ws.send_json({"type": "error", "message": "binary messages are not understood"})
        finally:
            self.sockets.discard(ws)
            if not self.sockets and self.close_grace is not None:
                self._closer = self._loop.call_later(self.close_grace, self._page_closed)
        return ws

    def _page_closed(self):
        if not self.sockets:
            self.stop(EXIT_INTERRUPTED)

    # ----------------------------------------------------------------------------------------
    # From the render thread to every page.

    async def _broadcast(self, items):
        for ws in list(self.sockets):
            try:
                for item in items:
                    if isinstance(item, bytes):
                        await ws.send_bytes(item)
                    else:
                        await ws.send_str(item)
            except (ConnectionError, RuntimeError):  # a page that just closed
                pass

    def _send_threadsafe(self, *items):
        if self._loop is not None and not self._loop.is_closed():
            asyncio.run_coroutine_threadsafe(self._broadcast(items), self._loop)

    def on_frame(self, frame):
        self._send_threadsafe(json.dumps(frame.header()), frame.png)

    def on_message(self, message):
        self._send_threadsafe(json.dumps(message))

    def _interrupt(self):
        self.interrupted = True
        self.stop(EXIT_INTERRUPTED)

    def stop(self, code=0):
        """End :meth:`serve` with exit status `code` (from any thread)."""
        self._exit_code = code
        if self._loop is not None and self._done is not None:
            self._loop.call_soon_threadsafe(self._done.set)

    # ----------------------------------------------------------------------------------------

    async def _serve(self, ready):
        web = self.web
        self._loop = asyncio.get_running_loop()
        self._done = asyncio.Event()
        self.session = await self._loop.run_in_executor(
            None, lambda: self.make_session(self.on_frame, self.on_message, self._interrupt))
        runner = web.AppRunner(self._app(), handle_signals=False, access_log=None, shutdown_timeout=1.0)
        await runner.setup()
        await web.SockSite(runner, self.sock).start()
        if ready is not None:
            ready(self)
        try:
            await self._done.wait()
        finally:
            for ws in list(self.sockets):
                await ws.close()
            await runner.cleanup()

    def serve(self, ready=None):
        """Run until the page closed (exit 130), Ctrl-C (130) or :meth:`stop`; returns
        the exit status. `ready(server)` is called once the server listens."""
        try:
            asyncio.run(self._serve(ready))
        except KeyboardInterrupt:
            self.interrupted, self._exit_code = True, EXIT_INTERRUPTED
        finally:
            if self.session is not None:
                self.session.close()
        return self._exit_code


def warn_if_exposed(host, file=None):
    """The warning of ``--host`` with an address other than loopback (or None)."""
    if is_loopback(host):
        return None
    text = (f"hybridvr view: warning: listening on {host}, not only 127.0.0.1: anyone who can reach this "
            "address and port and has the URL's token can see the data and use this machine's CPUs; prefer "
            "the default (127.0.0.1) and ssh -L (docs/viewer.md)")
    print(text, file=file or sys.stderr, flush=True)
    return text
