"""``hybridvr demo``, ``render`` and ``simulate``: one render of the data, written in the
format of the output's extension (PNG, JPEG, TIFF or .npy)."""

from __future__ import annotations

import contextlib
import json
import sys
import warnings

from .. import errors
from . import cuts
from .category_legend import draw_category_legend
from .data import _data, _default_field, _launcher_comm, _log_fields, load_file
from .legend import draw_legend, tick_labels
from .memory import check_memory
from .progress import stage_progress
from .rank_table import print_rank_table
from .transfer_function import _Ranges, _transfer_function
from .view import DEMO_ZOOM, _camera, _global_bounds


def note(s, text):
    """An informational line on stderr (not with --quiet)."""
    if not s.quiet:
        print(f"hybridvr: {text}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def _warnings_as_lines():
    """Warnings (e.g. a transfer function that misses the data) as one line each on
    stderr, ``hybridvr: warning: ...``, as they happen; not Python's two-line format."""
    def show(message, category, filename, lineno, file=None, line=None):
        print(f"hybridvr: warning: {message}", file=sys.stderr, flush=True)

    with warnings.catch_warnings():  # the filters stay (which warnings show); only their display changes
        warnings.showwarning = show
        yield


def _check_outputs(s):
    """Every output name, before any work: its format (from the extension), that it may be
    written (--no-clobber), and that a legend has an image to go into."""
    from ..result import check_output_path, output_format

    overwrite = not s.no_clobber
    fmt = output_format(s.output, transparent=s.transparent)
    check_output_path(s.output, overwrite=overwrite)
    if s.legend and fmt == "NPY":
        raise errors.InvalidParameterError(f"--legend: {s.output} is .npy, the float RGBA of the volume; "
                                           "the legend is drawn into images only (.png, .jpg, .tif)")
    if getattr(s, "axes", False) and fmt == "NPY":
        raise errors.InvalidParameterError(f"--axes: {s.output} is .npy, the float RGBA of the volume; "
                                           "the axes are drawn into images only (.png, .jpg, .tif)")
    for path, option in ((s.save_camera, "--save-camera"), (s.stats_json, "--stats-json")):
        if path is not None:
            if path == s.output:
                raise errors.InvalidParameterError(f"{option} {path}: the same file as -o/--output")
            check_output_path(path, overwrite=overwrite)
    return fmt


def run_render(s):
    """Run ``hybridvr demo``, ``render`` or ``simulate`` with the settings `s`."""
    with _warnings_as_lines():
        _run_render(s)


def _run_render(s):
    import numpy as np

    from ..parallel import SimulatedComm
    from ..result import encode_image, write_atomically

    fmt = _check_outputs(s)
    # Under mpiexec each rank reads only its piece of the file (hybridvr.load(comm=)),
    # except with --crop --crop-mode cells, which needs the whole data set on every rank.
    comm = None if s.command == "simulate" else _launcher_comm()
    is_root = comm is None or comm.is_root()
    per_rank = comm is not None and s.command == "render" and (s.crop is None or cuts.exact_crop(s))
    width, height = s.size
    with stage_progress(f"{s.command} {width}x{height}x{s.samples}", enabled=is_root and not s.quiet) as progress:
        progress("read" if getattr(s, "file", None) is not None else "demo")
        data, demo_kind = (load_file(s, comm), None) if per_rank else _data(s)
        data = cuts.cells_crop(s, data)
        field = getattr(s, "field", None) or ("density" if demo_kind is not None else None)
        color_spec = _default_field(data, field)
        if field is None and color_spec is not None and is_root:
            names = [*data.point_data, *getattr(data, "cell_data", {})]
            others = f"; the others: {', '.join(n for n in names if n != color_spec)}" if len(names) > 1 else ""
            note(s, f"rendering field {color_spec!r} (choose with --field{others})")
        title = s.legend_title or color_spec
        opacity_spec = getattr(s, "opacity_field", None)
        log = s.scale == "log"
        if log:
            color_spec, opacity_spec = _log_fields(data, color_spec, opacity_spec)
        ranges = _Ranges(data, comm if per_rank else None)
        categories = cuts.categorical(s)
        tf = categories[0] if categories else _transfer_function(s, ranges, color_spec, opacity_spec, demo_kind)
        bounds = _global_bounds(data, comm) if per_rank else data.bounds
        camera = _camera(s, cuts.fitted_bounds(s, bounds))
        if demo_kind is not None and s.camera == "outside" and s.zoom == 1.0:
            camera.zoom(DEMO_ZOOM[demo_kind])  # the demo's features fill the frame better
        cuts.hug(camera, s, bounds, width, height)
        if s.command == "simulate":
            comm = SimulatedComm(s.ranks) if s.ranks >= 1 else None
            if comm is None:
                raise errors.InvalidParameterError(f"--ranks {s.ranks}: expected at least 1")
            # The pieces themselves for a curvilinear grid: with more ranks than cell layers its
            # split() gives UnstructuredMesh pieces, which render() takes as a list of that kind.
            from ..curvilinear import CurvilinearGrid

            pieces = data.split(s.ranks) if isinstance(data, CurvilinearGrid) and s.ranks > 1 else data
        else:
            pieces = data if per_rank or comm is None else data.split(comm.size)[comm.rank]
        check_memory(s, data, comm)
        if s.legend and not categories:  # before rendering: a field without finite values fails here, fast
            color_range = ranges(color_spec)
            domain = tf.tables(color_range, ranges(opacity_spec or color_spec), size=2).color_domain
            colors = tf.color(np.linspace(*domain, 256), color_range)
        from ..render import render

        result = render(pieces, color_spec, opacity_field=opacity_spec, camera=camera,
                        transfer_function=tf, width=width, height=height, samples=s.samples,
                        small_elements=s.small_elements, large_element_samples=s.large_element_samples,
                        sampler=s.sampler, kernel=s.kernel,
                        background=s.background, threads=s.threads, progress=progress, comm=comm,
                        max_memory=s.max_memory, force=s.force, **cuts.render_options(s))
        if not is_root:
            return
        progress("write")
        overwrite = not s.no_clobber
        written = (width, height)
        if s.legend or s.axes:
            image = cuts.draw_axes_into(result.rgba8() if s.transparent else result.image(), s, result.camera)
            inside = s.legend == "inside"
            if s.legend and categories:
                image, _ = draw_category_legend(image, categories[1], title, inside=inside, background=s.background)
            elif s.legend:
                title = f"{title} (log scale)" if log and not s.legend_title else title
                image, _ = draw_legend(image, colors, tick_labels(domain, log), title, inside=inside,
                                       background=s.background)
            write_atomically(s.output, encode_image(image, fmt), overwrite=overwrite)
            written = (image.shape[1], image.shape[0])
        else:
            result.save(s.output, transparent=s.transparent, overwrite=overwrite)
        if s.save_camera is not None:
            text = json.dumps(result.camera.to_dict(), indent=2) + "\n"
            write_atomically(s.save_camera, text.encode(), overwrite=overwrite)
        if s.stats_json is not None:
            write_atomically(s.stats_json, (json.dumps(result.stats, indent=2) + "\n").encode(), overwrite=overwrite)
    _report(s, result, written)


def _report(s, result, written):
    """The per-rank table on stderr (simulate, or --stats with several ranks), the stats
    JSON alone on stdout (--stats), and what was written."""
    stats = result.stats
    if s.command == "simulate" or (s.stats and len(stats["ranks"]) > 1):
        print_rank_table(stats, file=sys.stderr)
    if s.stats:
        print(json.dumps(stats, indent=2), flush=True)
    width, height = written
    note(s, f"wrote {s.output} ({width}x{height}, {stats['seconds']['total']:.2f} s)")
