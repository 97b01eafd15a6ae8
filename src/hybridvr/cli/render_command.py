"""``hybridvr demo``, ``render`` and ``simulate``: one render of the data, written as PNG or .npy."""

from __future__ import annotations

import contextlib
import json
import sys
from pathlib import Path

from .. import errors
from . import cuts
from .category_legend import draw_category_legend
from .data import _data, _default_field, _launcher_comm, _log_fields, load_file
from .legend import _legend_label, draw_legend
from .rank_table import print_rank_table
from .transfer_function import _Ranges, _transfer_function
from .view import DEMO_ZOOM, _camera, _global_bounds


@contextlib.contextmanager
def _progress(message):
    """A spinner on a terminal (renders take seconds); silent otherwise or without a message."""
    if message is None or not sys.stderr.isatty():
        yield lambda stage: None
        return
    from rich.console import Console

    with Console(stderr=True).status(message) as status:
        yield lambda stage: status.update(f"{message}: {stage}")


def run_render(s):
    """Run ``hybridvr demo``, ``render`` or ``simulate`` with the settings `s`."""
    import numpy as np

    from ..parallel import SimulatedComm
    from ..render import render
    from ..result import check_output_path, write_atomically

    # Under mpiexec each rank reads only its piece of the file (hybridvr.load(comm=)),
    # except with --crop --crop-mode cells, which needs the whole data set on every rank.
    comm = None if s.command == "simulate" else _launcher_comm()
    per_rank = comm is not None and s.command == "render" and (s.crop is None or cuts.exact_crop(s))
    data, demo_kind = (load_file(s, comm), None) if per_rank else _data(s)
    data = cuts.cells_crop(s, data)
    field = getattr(s, "field", None) or ("density" if demo_kind is not None else None)
    color_spec = title = _default_field(data, field)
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
    cuts.hug(camera, s, bounds, *s.size)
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
    is_root = comm is None or comm.is_root()
    output = s.output
    overwrite = not s.no_clobber
    check_output_path(output, overwrite=overwrite)
    if s.legend and Path(output).suffix.lower() == ".npy":
        raise errors.InvalidParameterError(f"--legend: {output} is .npy, the float RGBA of the volume; "
                                           "the legend is drawn into PNG images only")
    if s.save_camera is not None:
        check_output_path(s.save_camera, overwrite=overwrite)
    if s.axes and Path(output).suffix.lower() == ".npy":
        raise errors.InvalidParameterError(f"--axes: {output} is .npy, the float RGBA of the volume; "
                                           "the axes are drawn into PNG images only")
    if s.legend and not categories:  # before rendering: a field without finite values fails here, fast
        color_range = ranges(color_spec)
        domain = tf.tables(color_range, ranges(opacity_spec or color_spec), size=2).color_domain
        colors = tf.color(np.linspace(*domain, 256), color_range)
    width, height = s.size
    with _progress(f"rendering {width}x{height}x{s.samples}" if is_root else None) as progress:
        result = render(pieces, color_spec, opacity_field=opacity_spec, camera=camera,
                        transfer_function=tf, width=width, height=height, samples=s.samples,
                        small_elements=s.small_elements, large_element_samples=s.large_element_samples,
                        sampler=s.sampler, kernel=s.kernel,
                        background=s.background, threads=s.threads, progress=progress, comm=comm,
                        max_memory=s.max_memory, force=s.force, **cuts.render_options(s))
    if not is_root:
        return
    if s.legend or s.axes:
        from PIL import Image
        import io

        image = cuts.draw_axes_into(result.rgba8() if s.transparent else result.image(), s, result.camera)
        if s.legend and categories:
            image, _ = draw_category_legend(image, categories[1], title, background=s.background)
        elif s.legend:
            title += " (log scale)" if log else ""
            image, _ = draw_legend(image, colors, _legend_label(domain[0], log), _legend_label(domain[1], log), title)
        buffer = io.BytesIO()
        Image.fromarray(image).save(buffer, format="PNG")
        write_atomically(output, buffer.getvalue(), overwrite=overwrite)
    else:
        result.save(output, transparent=s.transparent, overwrite=overwrite)
    if s.save_camera is not None:
        text = json.dumps(result.camera.to_dict(), indent=2) + "\n"
        write_atomically(s.save_camera, text.encode(), overwrite=overwrite)
    if s.command == "simulate" or (s.stats and len(result.stats["ranks"]) > 1):
        print_rank_table(result.stats)
    if s.stats:
        print(json.dumps(result.stats, indent=2))
    print(f"wrote {output} ({width}x{height}, {sum(result.stats['seconds'].values()):.2f} s)", file=sys.stderr)
