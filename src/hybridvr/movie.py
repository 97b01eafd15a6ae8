"""Movies: camera orbits and key-frame paths, rendered frame by frame to numbered PNGs
(resumable), and the PNGs joined into an MP4.

A movie is a list of cameras rendered one by one with the same data, field and
transfer function. Every frame's colour and opacity ranges are those of the whole
data set (``render`` reduces the field ranges and the default unit distance over the
data, not over what a camera sees), so a colour means the same value in every frame.

Examples
--------
>>> import hybridvr
>>> start = hybridvr.Camera((4, 0, 0), (0, 0, 0))
>>> [(c.position.round(12) + 0.0).tolist() for c in orbit_cameras(start, 4)]
[[4.0, 0.0, 0.0], [0.0, 4.0, 0.0], [-4.0, 0.0, 0.0], [0.0, -4.0, 0.0]]
>>> path = path_cameras([{"position": [4, 0, 0], "focal_point": [0, 0, 0]},
...                      {"position": [0.5, 0, 0], "focal_point": [-1, 0, 0]}], 3)
>>> [c.position.tolist() for c in path]
[[4.0, 0.0, 0.0], [2.25, 0.0, 0.0], [0.5, 0.0, 0.0]]
"""

from __future__ import annotations

import json
import math
import numbers
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .camera import Camera, _rotate, _unit
from .errors import HybridVRError, InvalidCameraError, InvalidParameterError, MissingDependencyError, OutputError
from .render import render
from .result import _default_file_mode, check_output_path, write_atomically

__all__ = ["orbit_cameras", "path_cameras", "render_movie", "write_mp4", "MANIFEST"]

#: The file :func:`render_movie` keeps beside the frames when given a `manifest`.
MANIFEST = "movie.json"
INTERPOLATIONS = ("linear", "catmull-rom")
_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
# A frame time this close (relative to the path's span) to a key time is that key time.
_SNAP = 1e-9


def _frames(frames, name="frames"):
    if isinstance(frames, (bool, np.bool_)) or not isinstance(frames, numbers.Integral) or frames < 1:
        raise InvalidParameterError(f"{name} = {frames!r}, expected an integer >= 1")
    return int(frames)


def _finite(value, name):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise InvalidParameterError(f"{name} = {value!r}, expected a finite number")
    return float(value)


def _axis(axis, camera):
    if isinstance(axis, str):
        if axis == "view_up":
            return np.array(camera.view_up, dtype=np.float64)
        if axis in _AXES:
            return np.array(_AXES[axis])
        raise InvalidParameterError(f"axis = {axis!r}, expected 'view_up', 'x', 'y', 'z' or 3 numbers")
    try:
        vector = np.array(axis, dtype=np.float64)
    except (TypeError, ValueError):
        vector = np.full(0, np.nan)
    if vector.shape != (3,) or not np.all(np.isfinite(vector)) or not np.any(vector):
        raise InvalidParameterError(f"axis = {axis!r}, expected 'view_up', 'x', 'y', 'z' or 3 finite numbers, "
                                    "not all zero")
    return vector


def orbit_cameras(camera, frames, degrees=360, axis="view_up", *, endpoint=False):
    """`frames` cameras turning `degrees` about `axis` through `camera`'s focal point.

    Frame ``i`` is `camera` turned by ``i * degrees / frames`` (with ``endpoint=True``:
    ``i * degrees / (frames - 1)``, so the last frame is at `degrees`). Each frame is
    turned from `camera` in one rotation (no accumulated rounding), so the cameras are
    the same on every call, and a 360 degree orbit loops: the frame after the last is
    the first. ``axis="view_up"`` is VTK's azimuth (the view up stays); with another
    axis (``"x"``, ``"y"``, ``"z"`` or 3 numbers) the view up turns with the camera.
    `camera` itself is not changed.

    Raises
    ------
    InvalidParameterError
        For ``frames < 1``, a non-finite `degrees` or a zero or unknown `axis`.

    Examples
    --------
    >>> start = Camera((0, -5, 0), (0, 0, 0))
    >>> cams = orbit_cameras(start, 3, 90, endpoint=True)
    >>> [(c.position.round(12) + 0.0).tolist() for c in cams]
    [[0.0, -5.0, 0.0], [3.535533905933, -3.535533905933, 0.0], [5.0, 0.0, 0.0]]
    >>> (orbit_cameras(start, 2, axis="x")[1].view_up.round(12) + 0.0).tolist()
    [0.0, 0.0, -1.0]
    """
    if not isinstance(camera, Camera):
        raise InvalidParameterError(f"camera: {type(camera).__name__}, expected a hybridvr.Camera")
    frames = _frames(frames)
    degrees = _finite(degrees, "degrees")
    start = camera.copy()
    turn = _axis(axis, start)
    turn_up = not (isinstance(axis, str) and axis == "view_up")  # about view up, the view up stays
    steps = (frames - 1) if endpoint and frames > 1 else frames
    cameras = []
    for i in range(frames):
        angle = degrees * i / steps
        c = start.copy()
        if math.fmod(angle, 360.0) != 0.0:
            c.position = start.focal_point + _rotate(start.position - start.focal_point, turn, angle)
            if turn_up:
                c.view_up = _rotate(start.view_up, turn, angle)
            c._validate()
        cameras.append(c)
    return cameras


def _keyframe(key, index):
    """(Camera, time or None) of one key frame: a Camera, or its dict form with optional "t"."""
    where = f"keyframes[{index}]"
    if isinstance(key, Camera):
        return key.copy(), None
    if not isinstance(key, Mapping):
        raise InvalidParameterError(f"{where}: {type(key).__name__}, expected a camera dict (Camera.to_dict() "
                                    "form, with an optional \"t\") or a Camera")
    fields = {k: v for k, v in key.items() if k != "t"}
    try:
        camera = Camera.from_dict(fields)
    except HybridVRError as exc:
        raise type(exc)(f"{where}: {exc}") from None
    time = None
    if "t" in key:
        time = key["t"]
        if isinstance(time, bool) or not isinstance(time, numbers.Real) or not math.isfinite(time):
            raise InvalidParameterError(f"{where}: t = {time!r}, expected a finite number")
        time = float(time)
    return camera, time


def _lerp(a, b, s):
    # (1 - s) a + s b: exactly a at s = 0 and exactly b at s = 1.
    return (1.0 - s) * np.asarray(a, dtype=np.float64) + s * np.asarray(b, dtype=np.float64)


def _catmull_rom(times, values, k, t):
    """Non-uniform (time-parametrized) Catmull-Rom between key k and k + 1 at time t
    (Barry and Goldman's pyramid); the end segments use a reflected phantom key."""
    n = len(times)

    def key(i):
        if 0 <= i < n:
            return times[i], values[i]
        j, m = (0, 1) if i < 0 else (n - 1, n - 2)  # reflect the end key through its neighbour
        return 2.0 * times[j] - times[m], 2.0 * values[j] - values[m]

    (t0, p0), (t1, p1), (t2, p2), (t3, p3) = (key(i) for i in range(k - 1, k + 3))

    def mix(pa, pb, ta, tb):
        return ((tb - t) * pa + (t - ta) * pb) / (tb - ta)

    a1, a2, a3 = mix(p0, p1, t0, t1), mix(p1, p2, t1, t2), mix(p2, p3, t2, t3)
    b1, b2 = mix(a1, a2, t0, t2), mix(a2, a3, t1, t3)
    return mix(b1, b2, t1, t2)


def path_cameras(keyframes, frames, *, interpolation="linear"):
    """`frames` cameras along the key frames, at evenly spaced times from the first key
    frame's time to the last's.

    Parameters
    ----------
    keyframes : list of dict or Camera
        At least 2: cameras in :meth:`Camera.to_dict` form (``position`` and
        ``focal_point``, optionally ``view_up``, ``view_angle``, ...), each with an
        optional time ``"t"``: all key frames have one (strictly increasing) or none
        (then they are evenly spaced).
    frames : int
        Number of cameras (frame ``j`` at time ``t_first + j (t_last - t_first) /
        (frames - 1)``; one frame: the first key frame).
    interpolation : {'linear', 'catmull-rom'}
        How the position and the focal point move between key frames: straight lines
        (the default: the path stays between the key frames) or a Catmull-Rom spline
        through them, parametrized by the key times (smooth turns; it may swing
        outside the key frames' hull). In both, ``view_up`` is the normalized linear
        interpolation of the key frames' unit view ups, and ``view_angle`` and
        ``parallel_scale`` are linear.

    A frame whose time is a key time is that key frame exactly. Cameras inside the data
    are fine (a fly-through): without a ``clipping_range`` a render fits near and far
    to the data and keeps near > 0 in front of the camera. ``clipping_range`` is
    interpolated linearly when every key frame has one, and None when none has;
    ``parallel_projection`` must be the same in all key frames.

    Raises
    ------
    InvalidParameterError, InvalidCameraError
        A bad key frame (the message names ``keyframes[i]``), times not all given or
        not increasing, fewer than 2 key frames, a frame whose interpolated camera is
        degenerate (``frame j (t = ...)``: e.g. a view up that becomes zero or parallel
        to the view direction).

    Examples
    --------
    >>> keys = [{"position": [0, -4, 0], "focal_point": [0, 0, 0], "t": 0},
    ...         {"position": [0, -1, 0], "focal_point": [0, 0, 0], "t": 1},
    ...         {"position": [0, 0.5, 0], "focal_point": [0, 2, 0], "t": 3}]
    >>> [float(c.position[1]) for c in path_cameras(keys, 7)]
    [-4.0, -2.5, -1.0, -0.625, -0.25, 0.125, 0.5]
    """
    frames = _frames(frames)
    if interpolation not in INTERPOLATIONS:
        raise InvalidParameterError(f"interpolation = {interpolation!r}, expected one of "
                                    f"{', '.join(map(repr, INTERPOLATIONS))}")
    if isinstance(keyframes, (str, bytes, Mapping)) or not hasattr(keyframes, "__len__"):
        raise InvalidParameterError(f"keyframes: {type(keyframes).__name__}, expected a list of camera dicts")
    if len(keyframes) < 2:
        raise InvalidParameterError(f"keyframes: {len(keyframes)} key frame(s), expected at least 2")
    keys = [_keyframe(k, i) for i, k in enumerate(keyframes)]
    cameras = [c for c, _ in keys]
    given = [t is not None for _, t in keys]
    if any(given) and not all(given):
        missing = given.index(False)
        raise InvalidParameterError(f"keyframes[{missing}]: no \"t\"; give every key frame a time or none")
    times = [t for _, t in keys] if all(given) else [i / (len(keys) - 1) for i in range(len(keys))]
    for i in range(1, len(times)):
        if not times[i] > times[i - 1]:
            raise InvalidParameterError(f"keyframes[{i}]: t = {times[i]!r} after t = {times[i - 1]!r}, "
                                        "expected strictly increasing times")
    parallel = {c.parallel_projection for c in cameras}
    if len(parallel) > 1:
        raise InvalidParameterError("keyframes: parallel_projection differs between key frames, expected the same "
                                    "in all")
    clipped = [c.clipping_range is not None for c in cameras]
    if any(clipped) and not all(clipped):
        raise InvalidParameterError(f"keyframes[{clipped.index(not clipped[0])}]: clipping_range given in some key "
                                    "frames only, expected in all or none")
    positions = np.array([c.position for c in cameras])
    focals = np.array([c.focal_point for c in cameras])
    ups = np.array([_unit(c.view_up) for c in cameras])
    first, last = times[0], times[-1]
    span = last - first
    out = []
    for j in range(frames):
        t = first if frames == 1 else first + span * j / (frames - 1)
        nearest = int(np.argmin([abs(t - key) for key in times]))
        if abs(t - times[nearest]) <= _SNAP * span:  # a key time: that key frame, exactly
            out.append(cameras[nearest].copy())
            continue
        k = min(max(int(np.searchsorted(times, t, side="right")) - 1, 0), len(times) - 2)
        a, b = cameras[k], cameras[k + 1]
        s = (t - times[k]) / (times[k + 1] - times[k])
        if interpolation == "linear":
            position, focal = _lerp(a.position, b.position, s), _lerp(a.focal_point, b.focal_point, s)
        else:
            position, focal = _catmull_rom(times, positions, k, t), _catmull_rom(times, focals, k, t)
        up = _lerp(ups[k], ups[k + 1], s)
        where = f"frame {j} (t = {t:g}, between keyframes[{k}] and keyframes[{k + 1}])"
        norm = float(np.linalg.norm(up))
        if not norm > 1e-12:
            raise InvalidCameraError(f"{where}: the view ups {ups[k].tolist()} and {ups[k + 1].tolist()} are "
                                     "opposite, their interpolation is zero; add a key frame between them")
        clipping = None if a.clipping_range is None else tuple(_lerp(a.clipping_range, b.clipping_range, s))
        try:
            out.append(Camera(position, focal, view_up=up / norm,
                              view_angle=(1.0 - s) * a.view_angle + s * b.view_angle, clipping_range=clipping,
                              parallel_projection=a.parallel_projection,
                              parallel_scale=(1.0 - s) * a.parallel_scale + s * b.parallel_scale))
        except HybridVRError as exc:
            raise type(exc)(f"{where}: {exc}") from None
    return out


def _check_pattern(pattern):
    try:
        names = [pattern.format(0), pattern.format(1)]
    except (AttributeError, IndexError, KeyError, ValueError) as exc:
        raise InvalidParameterError(f"pattern = {pattern!r}, expected a file name with one {{}} field for the "
                                    f"frame number, e.g. 'frame_{{:05d}}.png' ({exc})") from None
    if names[0] == names[1] or any(os.sep in n or "/" in n for n in names) \
            or not names[0].lower().endswith(".png"):
        raise InvalidParameterError(f"pattern = {pattern!r}, expected a .png file name (no folder) with a {{}} "
                                    "field for the frame number, e.g. 'frame_{:05d}.png'")
    return pattern


def _differences(before, now):
    """The keys (one level into dicts: "settings.samples") whose values differ."""
    if not isinstance(before, dict):
        return [f"everything ({MANIFEST} unreadable)"]
    keys = []
    for key in sorted(set(before) | set(now)):
        a, b = before.get(key), now.get(key)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            keys += [f"{key}.{k}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
        else:
            keys.append(key)
    return keys


def _manifest_text(manifest):
    return json.dumps(manifest, indent=1, sort_keys=True) + "\n"


def _check_manifest(folder, manifest, resume):
    """Before the frames: resuming, refuse a folder whose movie.json is of another movie (and
    write it where there is none); not resuming, remove the old one (the new one is written
    after the last frame, so an interrupted re-render is never resumed as the new movie)."""
    path = folder / MANIFEST
    text = _manifest_text(manifest)
    if not resume:
        if path.is_file():
            path.unlink()
        return
    if not path.is_file():
        write_atomically(path, text.encode())
        return
    try:
        before = json.loads(path.read_text())
    except (OSError, ValueError):
        before = None
    now = json.loads(text)
    if before != now:
        raise OutputError(f"{folder}: its frames are of another movie ({MANIFEST} differs in "
                          f"{', '.join(_differences(before, now))}); render them all again with "
                          "--no-resume (resume=False) or use another folder")


def render_movie(data, field, cameras, folder, *, pattern="frame_{:05d}.png", resume=True, progress=None,
                 transparent=False, manifest=None, **render_kwargs):
    """Render each camera to a numbered PNG in `folder`; the list of the PNG paths.

    Parameters
    ----------
    data, field
        As :func:`hybridvr.render` takes them.
    cameras : list of Camera
        One frame each (:func:`orbit_cameras`, :func:`path_cameras`).
    folder : path
        Created (with its parents) when missing.
    pattern : str
        File name of frame ``i``: ``pattern.format(i)`` (frames count from 0).
    resume : bool
        Skip the frames whose PNG already exists (an interrupted movie goes on where it
        stopped; frames are written atomically, so an existing PNG is whole). False
        renders and overwrites every frame.
    progress : callable, optional
        ``progress(index, total, path, result)`` after each frame, with the
        RenderResult, or None for a frame skipped because it exists.
    transparent : bool
        RGBA PNGs without the background (as :meth:`RenderResult.save`).
    manifest : dict, optional
        A JSON-able description of the movie (settings, cameras) kept in
        ``folder/movie.json``: resuming into a folder whose manifest differs is an
        OutputError instead of a mix of two movies' frames. Without resuming, the old
        manifest is removed first and the new one written after the last frame.
    **render_kwargs
        Passed to :func:`hybridvr.render` for every frame (``transfer_function``,
        ``width``, ``height``, ``samples``, ``sampler``, ...). The same transfer function
        is used for every frame, over the field ranges of the whole data.

    Raises
    ------
    OutputError
        `folder` is not a folder or not writable, or (with `manifest`) holds another movie.
    HybridVRError
        What :func:`hybridvr.render` raises, with ``frame i (path):`` in front.
    """
    pattern = _check_pattern(pattern)
    cameras = list(cameras)
    for i, camera in enumerate(cameras):
        if not isinstance(camera, Camera):
            raise InvalidParameterError(f"cameras[{i}]: {type(camera).__name__}, expected a hybridvr.Camera")
    if "camera" in render_kwargs:
        raise InvalidParameterError("camera: give the frames' cameras as `cameras`, not camera=")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{folder}: is a file, expected a folder for the frames")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{folder}: cannot create the folder for the frames ({exc.strerror or exc})") from None
    check_output_path(folder / pattern.format(0))
    if manifest is not None:
        _check_manifest(folder, manifest, resume)
    paths = []
    total = len(cameras)
    for i, camera in enumerate(cameras):
        path = folder / pattern.format(i)
        paths.append(path)
        if resume and path.is_file():
            if progress is not None:
                progress(i, total, path, None)
            continue
        try:
            result = render(data, field, camera=camera, **render_kwargs)
            result.save(path, transparent=transparent)
        except HybridVRError as exc:
            raise type(exc)(f"frame {i} ({path}): {exc}") from None
        if progress is not None:
            progress(i, total, path, result)
    if manifest is not None and not resume:
        write_atomically(folder / MANIFEST, _manifest_text(manifest).encode())
    return paths


def _imageio():
    try:
        import imageio.v2 as imageio
        import imageio_ffmpeg
    except ImportError as exc:
        raise MissingDependencyError(
            f"writing MP4 files needs the imageio and imageio-ffmpeg packages, which are not installed ({exc}); "
            'install them with: pip install "hybridvr[movie]"') from None
    try:
        imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as exc:
        raise MissingDependencyError(f"writing MP4 files needs ffmpeg, which imageio-ffmpeg cannot find ({exc}); "
                                     'reinstall it with: pip install --force-reinstall "hybridvr[movie]"') from None
    return imageio


def check_mp4_output(output):
    """Fail early, before a long render, when the MP4 cannot be written: imageio or
    imageio-ffmpeg missing (MissingDependencyError), a name not ending in .mp4
    (InvalidParameterError), a missing or read-only folder (OutputError)."""
    if Path(output).suffix.lower() != ".mp4":
        raise InvalidParameterError(f"{output}: expected a file name ending in .mp4")
    check_output_path(output)
    _imageio()


def _frame_rgb(path, background):
    from PIL import Image

    try:
        with Image.open(path) as image:
            image.load()
            array = np.asarray(image.convert("RGBA") if image.mode in ("RGBA", "LA", "P") else image.convert("RGB"))
    except FileNotFoundError:
        raise OutputError(f"{path}: no such frame") from None
    except OSError as exc:
        raise OutputError(f"{path}: not a readable PNG frame ({exc})") from None
    if array.shape[2] == 4:  # straight alpha over the background
        alpha = array[..., 3:4] / 255.0
        rgb = array[..., :3] / 255.0 * alpha + (1.0 - alpha) * np.asarray(background, dtype=np.float64)
        array = np.round(np.clip(rgb, 0, 1) * 255).astype(np.uint8)
    height, width = array.shape[:2]
    if height % 2 or width % 2:  # H.264 in yuv420p needs even sizes: repeat the last row / column
        array = np.pad(array, ((0, height % 2), (0, width % 2), (0, 0)), mode="edge")
    return array


def write_mp4(paths, output, fps=24, *, background=(0.0, 0.0, 0.0)):
    """Join the PNG frames `paths` (in order, all of one size) into an H.264 MP4.

    Written atomically: to a temporary file in `output`'s folder, then renamed, so an
    existing `output` is replaced only when the new one is complete. RGBA frames are
    put over `background`; an odd width or height gets its last column or row repeated
    (H.264's 4:2:0 needs even sizes). Needs imageio and imageio-ffmpeg
    (``pip install "hybridvr[movie]"``). Returns `output` as a Path.

    Raises
    ------
    MissingDependencyError
        imageio or imageio-ffmpeg is not installed.
    InvalidParameterError
        No frames, `fps` not > 0, frames of different sizes, `output` not ``.mp4``.
    OutputError
        `output`'s folder is missing or not writable, or a frame cannot be read.
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise InvalidParameterError("paths: no frames, expected at least one PNG")
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not math.isfinite(fps) or fps <= 0:
        raise InvalidParameterError(f"fps = {fps!r}, expected a finite number > 0")
    output = Path(output)
    check_mp4_output(output)
    imageio = _imageio()
    fd, tmp = tempfile.mkstemp(prefix=f".{output.name}.", suffix=".tmp.mp4", dir=output.parent or ".")
    os.close(fd)
    try:
        size = None
        writer = imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=float(fps), codec="libx264",
                                    pixelformat="yuv420p", macro_block_size=1, ffmpeg_log_level="error")
        try:
            for path in paths:
                frame = _frame_rgb(path, background)
                if size is None:
                    size = frame.shape
                elif frame.shape != size:
                    raise InvalidParameterError(f"{path}: {frame.shape[1]}x{frame.shape[0]} pixels, expected "
                                                f"{size[1]}x{size[0]} as the first frame {paths[0]}")
                writer.append_data(frame)
        finally:
            writer.close()
        os.chmod(tmp, _default_file_mode())
        os.replace(tmp, output)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return output
