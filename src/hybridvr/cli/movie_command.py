"""``hybridvr movie``: an orbit or a camera path to numbered PNGs and an MP4."""

from __future__ import annotations

import contextlib
import json
import math
import sys
from pathlib import Path

from .. import errors
from . import cuts
from .data import _default_field, _demo_data, _log_fields, load_file
from .options import ORBIT_DEGREES_PER_FRAME, PATH_FRAMES, _parse, read_text_file
from .transfer_function import _Ranges, _transfer_function
from .view import DEMO_ZOOM, _camera

#: Path file keys (besides a bare list of key frames).
PATH_KEYS_JSON = ("keyframes", "frames", "interpolation")


def _several_ranks():
    """True when started by an MPI launcher with more than one rank."""
    import os

    return any(int(os.environ.get(v, "1") or 1) > 1
               for v in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS", "PMIX_SIZE"))


def _read_path_file(path):
    """(key frames, frames or None, interpolation or None) of a --path JSON file."""
    where = f"--path {path}"
    text = read_text_file(path, f"{where}: no such file", f"{where}: cannot read the path file")
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise errors.ReadError(f"{where}: not valid JSON ({exc})") from None
    if isinstance(document, list):
        return document, None, None
    if not isinstance(document, dict) or "keyframes" not in document:
        raise errors.InvalidParameterError(
            f"{where}: expected a JSON list of camera key frames, or an object with \"keyframes\" (and optionally "
            "\"frames\", \"interpolation\")")
    unknown = sorted(set(document) - set(PATH_KEYS_JSON))
    if unknown:
        raise errors.InvalidParameterError(f"{where}: unknown key {unknown[0]!r}; the keys are "
                                           f"{', '.join(PATH_KEYS_JSON)}")
    frames, interpolation = document.get("frames"), document.get("interpolation")
    shown = lambda key: f"{where}: \"{key}\" ="  # noqa: E731
    if frames is not None:
        frames = _parse("frames", frames, shown)
    if interpolation is not None:
        interpolation = _parse("interpolation", interpolation, shown)
    return document["keyframes"], frames, interpolation


def _movie_cameras(s, data, demo_kind):
    from .. import movie

    if s.orbit is not None:
        camera = _camera(s, cuts.fitted_bounds(s, data.bounds))
        if demo_kind is not None and s.camera == "outside" and s.zoom == 1.0:
            camera.zoom(DEMO_ZOOM[demo_kind])
        frames = s.frames or max(1, math.ceil(abs(s.orbit) / ORBIT_DEGREES_PER_FRAME))
        return movie.orbit_cameras(camera, frames, s.orbit, s.axis)
    keyframes, file_frames, file_interpolation = s.path_file
    frames = s.frames or file_frames or PATH_FRAMES
    try:
        return movie.path_cameras(keyframes, frames, interpolation=s.interpolation or file_interpolation or "linear")
    except errors.HybridVRError as exc:
        raise type(exc)(f"--path {s.path}: {exc}") from None


def _movie_manifest(s, cameras):
    """What the frames depend on, kept in the output folder: resuming with other settings is refused."""
    skip = {"command", "output_dir", "mp4", "fps", "no_resume", "threads", "max_memory", "orbit", "axis", "path",
            "path_file", "frames", "interpolation", "camera", "azimuth", "elevation", "zoom"}
    settings = {k: v for k, v in sorted(vars(s).items()) if k not in skip}
    if settings.get("file") is not None:
        settings["file"] = str(Path(settings["file"]).resolve())
    return {"hybridvr": "movie", "settings": settings, "cameras": [c.to_dict() for c in cameras]}


@contextlib.contextmanager
def _frame_progress(total):
    """A rich progress bar over the frames on a terminal; else one line per frame on stderr."""
    if not sys.stderr.isatty():
        def line(index, total, path, result):
            state = "already there" if result is None else f"{result.stats['seconds']['total']:.2f} s"
            print(f"frame {index + 1}/{total}: {path} ({state})", file=sys.stderr, flush=True)
        yield line
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, \
        TimeRemainingColumn

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
               TimeRemainingColumn())
    with Progress(*columns, console=Console(stderr=True)) as bar:
        task = bar.add_task("frames", total=total)

        def update(index, total, path, result):
            bar.update(task, advance=1, description=path.name + (" (already there)" if result is None else ""))
        yield update


def run_movie(s):
    """Run ``hybridvr movie`` with the settings `s`."""
    import time

    from .. import movie

    if (s.orbit is None) == (s.path is None):
        raise errors.InvalidParameterError(
            "movie: give --orbit DEGREES (turn about the data) or --path PATH.json (camera key frames)"
            if s.orbit is None else "movie: --orbit and --path both given; give one of them")
    if s.path is not None:
        turned = [opt for opt, value, default in (("--camera", s.camera, "outside"), ("--azimuth", s.azimuth, 0.0),
                                                  ("--elevation", s.elevation, 0.0), ("--zoom", s.zoom, 1.0),
                                                  ("--axis", s.axis, "view_up")) if value != default]
        if turned:
            raise errors.InvalidParameterError(f"{turned[0]}: applies to --orbit only; with --path the key frames "
                                               "are the cameras")
    elif s.interpolation is not None:
        raise errors.InvalidParameterError("--interpolation: applies to --path only")
    if s.interpolation not in (None, "linear", "catmull-rom"):
        raise errors.InvalidParameterError(f"--interpolation {s.interpolation}: movie's --interpolation is that of "
                                           "the --path key frames, linear or catmull-rom")
    if s.file is not None and s.demo is not None:
        raise errors.InvalidParameterError(f"--demo {s.demo}: give a FILE or --demo, not both")
    if _several_ranks():
        raise errors.InvalidParameterError("movie: renders in one process; run it without mpiexec (or render "
                                           "frames with hybridvr render under mpiexec)")
    if Path(s.output_dir).exists() and not Path(s.output_dir).is_dir():  # before reading the data
        raise errors.OutputError(f"{s.output_dir}: is a file, expected a folder for the frames")
    if s.mp4 is not None:
        movie.check_mp4_output(s.mp4)  # before the frames: a missing imageio is found at once
    s.path_file = _read_path_file(s.path) if s.path is not None else None
    if s.file is None:
        demo_kind = s.demo or "tets"
        if s.tets is not None and demo_kind != "tets":
            raise errors.InvalidParameterError(f"--tets {s.tets}: applies to the tets demo only, "
                                               f"not --demo {demo_kind}")
        data = _demo_data(demo_kind, s.tets)  # None: the default 200000 tets
    else:
        if s.tets is not None:
            raise errors.InvalidParameterError(f"--tets {s.tets}: applies to the demo data only, not to a FILE")
        data, demo_kind = load_file(s), None
    data = cuts.cells_crop(s, data)
    field = s.field or ("density" if demo_kind is not None else None)
    color_spec = _default_field(data, field)
    opacity_spec = s.opacity_field
    if s.scale == "log":
        color_spec, opacity_spec = _log_fields(data, color_spec, opacity_spec)
    # One transfer function for every frame, over the whole data's ranges (render reduces the
    # field ranges over the data, not over what a frame's camera sees).
    categories = cuts.categorical(s)
    tf = categories[0] if categories else _transfer_function(s, _Ranges(data), color_spec, opacity_spec, demo_kind)
    cameras = _movie_cameras(s, data, demo_kind)
    width, height = s.size
    for camera in cameras:  # with an exact --crop, each frame's near/far hug the box (as render's)
        cuts.hug(camera, s, data.bounds, width, height)
    start = time.perf_counter()
    rendered = []
    with _frame_progress(len(cameras)) as progress:
        def count(index, total, path, result):
            rendered.append(result is not None)
            progress(index, total, path, result)

        paths = movie.render_movie(
            data, color_spec, cameras, s.output_dir, resume=not s.no_resume, progress=count,
            transparent=s.transparent, manifest=_movie_manifest(s, cameras), opacity_field=opacity_spec,
            transfer_function=tf, width=width, height=height, samples=s.samples, small_elements=s.small_elements,
            large_element_samples=s.large_element_samples, sampler=s.sampler, kernel=s.kernel,
            background=s.background, threads=s.threads, max_memory=s.max_memory, force=s.force,
            **cuts.render_options(s))
    done = sum(rendered)
    print(f"wrote {len(paths)} frames to {s.output_dir} ({width}x{height}; {done} rendered, {len(paths) - done} "
          f"already there; {time.perf_counter() - start:.2f} s)", file=sys.stderr)
    if s.mp4 is not None:
        movie.write_mp4(paths, s.mp4, s.fps, background=s.background)
        print(f"wrote {s.mp4} ({len(paths)} frames at {s.fps:g} fps)", file=sys.stderr)
