"""One interactive view: the page's messages change a :class:`~.state.ViewState`, and a
render thread turns the newest state into frames, progressively.

Progressive refinement: while the mouse moves, each event asks for a *preview* (the
image and the samples per ray scaled by ``preview_scale``); once no event came for
``rest_seconds`` (or at once when the button is released) the *full* frame follows. A
newer event cancels the frame in progress: at the next stage boundary, and, in one
process, inside the C++ core too (``_core.request_cancel``, the flag the core's loops
poll for Ctrl-C).

The session knows nothing about HTTP: a transport (the aiohttp server, the Jupyter
widget) passes it messages (dicts) and gets frames and replies through two callbacks,
called from the render thread.
"""

from __future__ import annotations

import dataclasses
import io
import json
import threading
import time
from pathlib import Path

from .. import _core
from ..camera import Camera
from ..errors import HybridVRError, InvalidParameterError, RenderCancelled
from . import interaction
from .state import SETTABLE, ViewState, append_keyframe, scene_toml

#: Preview image sides and samples per ray, as a fraction of the full frame's.
PREVIEW_SCALE = 0.25
#: Seconds without an event after which the full frame follows the previews.
REST_SECONDS = 0.3
#: PNG compression of the frames sent to the page (1: fast; the saved PNG is the render's own).
FRAME_PNG_LEVEL = 1
#: Only one render at a time in this process: they share the core's cancel flag and its threads.
_RENDER_LOCK = threading.Lock()


@dataclasses.dataclass
class Frame:
    """A rendered frame as it goes to the page."""

    id: int
    quality: str  # "preview" or "full"
    png: bytes
    width: int
    height: int
    camera: dict
    seconds: float  # from the event that asked for it to the encoded image
    render_seconds: float
    result: object = None  # the RenderResult

    def header(self):
        return {"type": "frame", "id": self.id, "quality": self.quality, "width": self.width,
                "height": self.height, "camera": self.camera, "seconds": round(self.seconds, 4),
                "render_seconds": round(self.render_seconds, 4), "mime": "image/png"}


class _Job:
    """A frame being rendered; cancel() may come from any thread."""

    def __init__(self, quality, state, asked_at):
        self.quality, self.state, self.asked_at = quality, state, asked_at
        self.cancelled = False
        self.running = False

    def cancel(self, core):
        self.cancelled = True
        if core and self.running:
            _core.request_cancel()


def _png(image):
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG", compress_level=FRAME_PNG_LEVEL)
    return buffer.getvalue()


class ViewSession:
    """The state of one view and the thread that renders it.

    Parameters
    ----------
    backend : Backend or MPIBackend
        Where frames are rendered.
    state : ViewState
        The first frame's settings.
    on_frame : callable(Frame)
        Called (from the render thread) with each frame.
    on_message : callable(dict)
        Called with the other replies: ``state``, ``summary``, ``error``, ``saved``.
    save_dir : path, optional
        Where "save" writes (default: the current folder).
    source_file : str, optional
        The data file, for the scene file's ``file`` key (None: the demo data, which
        `demo_data` writes as a .npz beside the first save).
    scene_extra : dict, optional
        More scene-file keys (reader options such as ``dims``).
    reset_zoom : float
        Zoom of "reset" after the fit (the demo's look).
    on_interrupt : callable, optional
        Called when Ctrl-C stopped a render (the transport ends the program).

    Examples
    --------
    >>> from hybridvr.demo import demo_tets
    >>> from hybridvr import UnstructuredMesh
    >>> from hybridvr.viewer.backend import Backend
    >>> d = demo_tets(target_tets=2000)
    >>> backend = Backend(UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"]))
    >>> frames, messages = [], []
    >>> session = ViewSession(backend, default_state(backend, size=(32, 24), samples=16), frames.append,
    ...                       messages.append)
    >>> frame = session.render_now()
    >>> frame.width, frame.height, frame.quality
    (32, 24, 'full')
    >>> session.close()
    """

    def __init__(self, backend, state, on_frame, on_message, *, save_dir=".", source_file=None, scene_extra=None,
                 demo_data=None, reset_zoom=1.0, preview_scale=PREVIEW_SCALE, rest_seconds=REST_SECONDS,
                 on_interrupt=None):
        self.backend, self.on_frame, self.on_message = backend, on_frame, on_message
        self.save_dir, self.source_file, self.scene_extra = Path(save_dir), source_file, scene_extra or {}
        self.demo_data, self.reset_zoom = demo_data, reset_zoom
        self.preview_scale, self.rest_seconds = preview_scale, rest_seconds
        self.on_interrupt = on_interrupt
        self.state = state
        self._good = state.copy()  # the last state that rendered
        self._summary_key = None
        self.summary = None
        self.last_frame = None
        self.last_full_frame = None
        self.frames = 0
        self.cancelled = 0  # frames cancelled by a newer event (for tests and the status line)
        self._cond = threading.Condition()
        self._wanted = None  # (quality, asked_at) of the next frame
        self._full_due = None  # monotonic time of the full frame after previews
        self._job = None
        self._tasks = []  # other work for the render thread: (function, event, box)
        self._closed = False
        self._thread = threading.Thread(target=self._loop, name="hybridvr-viewer-render", daemon=True)
        self._thread.start()
        self._request("full")

    # ----------------------------------------------------------------------------------------
    # Messages in.

    def handle(self, message):
        """Apply one message from the page (a dict with "type"); bad ones are answered
        with an ``error`` message, never raised."""
        try:
            self._handle(message)
        except HybridVRError as exc:
            self.on_message({"type": "error", "message": str(exc)})

    def _handle(self, message):
        if not isinstance(message, dict) or not isinstance(message.get("type"), str):
            raise InvalidParameterError(f"message {message!r}: expected an object with a \"type\"")
        kind = message["type"]
        if kind == "interact":
            action = message.get("action")
            with self._cond:
                camera = self.state.camera.copy()
                if action == "dolly":
                    interaction.dolly(camera, _finite(message, "steps"))
                elif action in interaction.ACTIONS:
                    width, height = (_finite(message, key, positive=True) for key in ("width", "height"))
                    interaction.ACTIONS[action](camera, _finite(message, "dx"), _finite(message, "dy"),
                                                width, height)
                else:
                    raise InvalidParameterError(f"interact: action {action!r}, expected orbit, pan or dolly")
                self.state.camera = camera
            self._request("preview")
        elif kind == "end":
            self._request("full")
        elif kind == "reset":
            with self._cond:
                self.state.camera = self.fitted_camera()
            self._request("full")
        elif kind == "camera":
            try:
                camera = Camera.from_dict(message.get("camera"))
            except HybridVRError as exc:
                raise InvalidParameterError(f"camera: {exc}") from None
            with self._cond:
                self.state.camera = camera
            self._request("full")
        elif kind == "set":
            with self._cond:
                changes = message.get("changes")
                if isinstance(changes, dict) and "field" in changes and isinstance(changes["field"], str):
                    self.backend.check_field(changes["field"])
                self.state = self.state.changed(changes)
            self.on_message(self.state_message())  # every page's controls show the checked settings
            self._request("full")
        elif kind == "save":
            name = message.get("name") or "view"
            self._run_on_render_thread(lambda: self._save(name))
        elif kind == "hello":
            self.on_message(self.state_message())
            if self.summary is not None:
                self.on_message(self.summary)
            if self.last_frame is not None:
                self.on_frame(self.last_frame)
        else:
            raise InvalidParameterError(f"message type {kind!r} unknown; expected interact, end, reset, camera, "
                                        "set, save or hello")

    def state_message(self):
        with self._cond:
            return {"type": "state", "state": self.state.to_message(), "colormaps": list(self.state.colormaps),
                    "bounds": list(self.backend.bounds)}

    def fitted_camera(self):
        """The current view direction, fitted to the data (VTK's ResetCamera)."""
        camera = self.state.camera
        fitted = Camera.fit(self.backend.bounds, direction=camera.direction_of_projection, view_up=camera.view_up,
                            view_angle=camera.view_angle, parallel_projection=camera.parallel_projection)
        return fitted.zoom(self.reset_zoom) if self.reset_zoom != 1.0 else fitted

    # ----------------------------------------------------------------------------------------
    # The render thread.

    def _request(self, quality):
        with self._cond:
            now = time.monotonic()
            asked_at = self._wanted[1] if self._wanted is not None else now
            self._wanted = (quality, min(asked_at, now))
            self._full_due = now + self.rest_seconds if quality == "preview" else None
            if self._job is not None:
                self._job.cancel(self.backend.cancel_inside_stages)
            self._cond.notify_all()

    def _run_on_render_thread(self, function):
        with self._cond:
            self._tasks.append(function)
            self._cond.notify_all()

    def _next(self):
        """(kind, payload) of the render thread's next piece of work, or None at close."""
        with self._cond:
            while True:
                if self._closed:
                    return None
                if self._tasks:
                    return "task", self._tasks.pop(0)
                now = time.monotonic()
                if self._wanted is not None:
                    (quality, asked_at), self._wanted = self._wanted, None
                    break
                if self._full_due is not None and now >= self._full_due:
                    quality, asked_at, self._full_due = "full", self._full_due, None
                    break
                self._cond.wait(None if self._full_due is None else self._full_due - now)
            self._job = _Job(quality, self.state.copy(), asked_at)
            return "frame", self._job

    def _loop(self):
        while True:
            work = self._next()
            if work is None:
                return
            kind, payload = work
            try:
                if kind == "task":
                    try:
                        payload()
                    except HybridVRError as exc:  # a failed save: the state is fine
                        self.on_message({"type": "error", "message": str(exc)})
                else:
                    frame = self._render(payload)
                    if frame is not None:
                        self.last_frame = frame
                        self.on_frame(frame)
            except KeyboardInterrupt:
                self._closed = True
                if self.on_interrupt is not None:
                    self.on_interrupt()
                return
            except HybridVRError as exc:
                with self._cond:
                    self.state = dataclasses.replace(self._good.copy(), camera=self.state.camera)
                self.on_message({"type": "error", "message": str(exc)})
                self.on_message(self.state_message())
            except Exception as exc:  # a bug: say it on the page, keep serving
                self.on_message({"type": "error", "message": f"internal error: {type(exc).__name__}: {exc}"})
            finally:
                with self._cond:
                    self._job = None

    def _ensure_summary(self, state):
        key = (state.field, state.scale)
        if key != self._summary_key:
            self.summary = {"type": "summary", **self.backend.run("summary", state.field, state.log)}
            self._summary_key = key
            self.on_message(self.summary)

    def _params(self, state, quality, stand_in=False):
        width, height = state.size
        samples = state.samples
        if quality == "preview":
            scale = self.preview_scale
            width, height = max(1, round(width * scale)), max(1, round(height * scale))
            samples = max(1, min(samples, max(16, round(samples * scale))))
        tf = state.transfer_function()
        if stand_in:  # the whole data's range, not the stand-in's (a little narrower)
            lo, hi = self.summary["edges"][0], self.summary["edges"][-1]
            if self.summary["range"][0] == self.summary["range"][1]:
                hi = lo  # summary widened a constant field's edges; render widens it by its own rule
            same = state.opacity_field in (None, state.field)
            tf = state.transfer_function((lo, hi), (lo, hi) if same else None)
        return {"field": state.field, "opacity_field": state.opacity_field, "scale": state.scale,
                "transfer_function": tf, "camera": state.camera, "width": width,
                "height": height, "samples": samples, "sampler": state.sampler, "background": state.background,
                "options": state.options}

    def _render(self, job):
        """The frame of `job`, or None when a newer event cancelled it."""
        self._ensure_summary(job.state)
        stand_in = job.quality == "preview" and self.backend.proxy is not None
        params = self._params(job.state, job.quality, stand_in)
        start = time.monotonic()
        with _RENDER_LOCK:
            with self._cond:
                if job.cancelled:
                    self.cancelled += 1
                    return None
                _core.clear_cancel_request()
                job.running = True
            try:
                result = self.backend.run("preview" if stand_in else "render", params, cancelled=lambda: job.cancelled)
            except RenderCancelled:
                self.cancelled += 1
                return None
            finally:
                with self._cond:
                    job.running = False
                    _core.clear_cancel_request()
        render_seconds = time.monotonic() - start
        self._good = job.state.copy()
        self.frames += 1
        png = _png(result.image())
        frame = Frame(id=self.frames, quality=job.quality, png=png, width=params["width"], height=params["height"],
                     camera=job.state.camera.to_dict(), seconds=time.monotonic() - job.asked_at,
                     render_seconds=render_seconds, result=result)
        if job.quality == "full":
            self.last_full_frame = frame
        return frame

    def render_now(self, quality="full"):
        """Render the current state at once on the render thread and return the Frame
        (for scripts and tests; the page gets it too)."""
        box = {}

        def task():
            job = _Job(quality, self.state.copy(), time.monotonic())
            box["frame"] = self._render(job)
            if box["frame"] is not None:
                self.last_frame = box["frame"]
                self.on_frame(box["frame"])
        done = self._run_and_wait(task)
        if "error" in done:
            raise done["error"]
        return box.get("frame")

    def _run_and_wait(self, task):
        finished, outcome = threading.Event(), {}

        def wrapped():
            try:
                task()
            except BaseException as exc:
                outcome["error"] = exc
                if not isinstance(exc, HybridVRError):
                    raise
            finally:
                finished.set()
        self._run_on_render_thread(wrapped)
        finished.wait()
        return outcome

    def _save(self, name):
        """Write NAME.png, NAME.camera.json, NAME.toml and add the camera to viewer-path.json."""
        from ..result import write_atomically

        if not isinstance(name, str) or not name or "/" in name or "\\" in name or name.startswith("."):
            raise InvalidParameterError(f"save: name {name!r}, expected a file name without a folder, e.g. view")
        state = self.state.copy()
        job = _Job("full", state, time.monotonic())
        frame = self._render(job)
        if frame is None:
            raise InvalidParameterError("save: the frame was cancelled by a newer event; save again")
        self.last_frame = frame
        self.on_frame(frame)
        folder = self.save_dir
        png, camera_file, scene = folder / f"{name}.png", folder / f"{name}.camera.json", folder / f"{name}.toml"
        path_file = folder / "viewer-path.json"
        source = self.source_file
        if source is None and self.demo_data is not None:
            source = folder / "hybridvr-demo.npz"
            if not source.exists():
                from ..npz import save_npz

                save_npz(source, self.demo_data)
        frame.result.save(png)
        write_atomically(camera_file, (json.dumps(state.camera.to_dict(), indent=2) + "\n").encode())
        text = scene_toml(state, file=None if source is None else str(Path(source).resolve()),
                          camera_file=camera_file.name, extra=self.scene_extra)
        write_atomically(scene, text.encode())
        keyframes = append_keyframe(path_file, state.camera)
        self.on_message({"type": "saved", "files": [str(p) for p in (png, camera_file, scene, path_file)],
                         "keyframes": keyframes})

    def close(self):
        """Stop the render thread (a frame in progress is cancelled)."""
        with self._cond:
            self._closed = True
            if self._job is not None:
                self._job.cancel(self.backend.cancel_inside_stages)
            self._cond.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join()


def _finite(message, key, positive=False):
    value = message.get(key)
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and abs(value) < 1e12 \
        and (value > 0 if positive else True) and value == value
    if not ok:
        raise InvalidParameterError(f"{message.get('type')}: {key} = {value!r}, expected a finite number"
                                    + (" > 0" if positive else ""))
    return float(value)


def default_state(backend, *, field=None, **settings):
    """The first ViewState of `backend`'s data: `field` (default: the first field that
    is not a bookkeeping column, as render() picks), a camera fitted to the data, and
    `settings` (ViewState's fields), each checked as a page's "set" is."""
    from ..mesh import default_field

    if field is None:
        if not backend.fields:
            raise InvalidParameterError("the data has no field to show")
        field = default_field(backend.fields)
    backend.check_field(field)
    camera = settings.pop("camera", None) or Camera.fit(backend.bounds)
    checked = {key: settings.pop(key) for key in SETTABLE if key in settings}
    state = ViewState(field=field, camera=camera, fields=tuple(backend.fields), **settings)
    return state.changed(checked)
