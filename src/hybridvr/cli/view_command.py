"""``hybridvr view``: the command line's settings as the viewer's (:func:`hybridvr.viewer.view`).

The render options mean what they mean to ``hybridvr render``: ``--opacity`` percentages
are placed on the opacity field's range here (the page edits data values), a ParaView
preset ``--colormap`` is offered on the page beside the colormap names, and ``--crop``
and the reader options go into the scene files a "save" writes.
"""

from __future__ import annotations

import math
from pathlib import Path

from .. import errors
from .data import READER_OPTIONS, _launcher_comm, crop, load_file
from .options import DEFAULTS
from .transfer_function import _preset_source, _Ranges
from .view import _camera, _global_bounds

#: render() options that ``view`` passes on (and writes into saved scenes) when not the default.
PASSED_OPTIONS = ("small_elements", "large_element_samples", "kernel", "threads", "max_memory")


def _opacity_in_data_units(s, ranges, spec):
    """--opacity as (value, alpha) pairs in data units: percentages of `spec`'s range (of its
    log10 with --scale log, as render places them)."""
    points = []
    for kind, x, alpha in s.opacity:
        if kind == "%":
            lo, hi = ranges(spec)
            if s.scale == "log":
                if lo <= 0:
                    raise errors.FieldError(f"--scale log: field {spec!r} has values <= 0 (the smallest is {lo:g}); "
                                            "log10 needs positive values")
                x = 10.0 ** (math.log10(lo) + x / 100.0 * (math.log10(hi) - math.log10(lo)))
            else:
                x = lo + x / 100.0 * (hi - lo)
        points.append((x, alpha))
    return points


def _colormap(s):
    """(colormap, preset): a preset file made absolute (saved scenes live elsewhere)."""
    preset = _preset_source(s.colormap)
    if preset is None:
        return s.colormap, None
    file, name = preset
    if not Path(file).is_file():
        raise errors.ReadError(f"--colormap {s.colormap}: no such preset file {file}")
    value = str(Path(file).resolve()) + (f":{name}" if name else "")
    return value, value


def run_view(s):
    """Run ``hybridvr view`` with the settings `s`; returns the exit status (130 when the
    last page closed or on Ctrl-C)."""
    from ..viewer.app import demo_dataset, view

    comm = _launcher_comm()
    several = comm is not None and comm.size > 1
    demo = s.file is None
    demo_data = None
    if demo:
        if s.tets is not None and s.tets < 1:
            raise errors.InvalidParameterError(f"--tets {s.tets}: expected at least 1")
        data, look, demo_zoom = demo_dataset(**({} if s.tets is None else {"tets": s.tets}))
    else:
        look, demo_zoom = {}, 1.0
        # Under mpiexec each rank reads its piece (as render), except with --crop.
        data = load_file(s, comm if several and s.crop is None else None)
    per_rank = several and not demo and s.crop is None
    if s.crop is not None:
        data = crop(data, s.crop)
    if demo:
        demo_data = data
    ranges = _Ranges(data, comm if per_rank else None)
    camera = _camera(s, _global_bounds(data, comm) if per_rank else data.bounds)
    reset_zoom = s.zoom
    if demo and s.camera == "outside" and s.zoom == 1.0:
        camera.zoom(demo_zoom)  # as hybridvr demo: the features fill the frame
        reset_zoom = demo_zoom
    colormap, preset = _colormap(s)
    field = s.field or look.get("field")
    settings = {"field": field, "opacity_field": s.opacity_field, "camera": camera, "scale": s.scale,
                "size": s.size, "samples": s.samples, "sampler": s.sampler, "unit_distance": s.unit_distance,
                "preset": preset}
    own_look = s.opacity is None and s.range is None and s.scale != "log" and preset is None
    if demo and own_look:  # the demo's bands, unless the transfer function is given
        settings.update(opacity=look["opacity"], range=look["range"])
    if s.opacity is not None:
        from ..mesh import default_field

        spec = s.opacity_field or field or default_field(data.point_data, getattr(data, "cell_data", {}))
        settings["opacity"] = _opacity_in_data_units(s, ranges, spec)
    if s.range is not None:
        settings["range"] = s.range
    settings["colormap"] = colormap or (look.get("colormap") if demo else None) or "viridis"
    background = s.background if s.background is not None else look.get("background", (0.0, 0.0, 0.0))
    settings["background"] = tuple(background)
    settings["options"] = {k: getattr(s, k) for k in PASSED_OPTIONS
                           if getattr(s, k) is not None and getattr(s, k) != DEFAULTS.get(k)}
    extra = {k: getattr(s, k) for k in READER_OPTIONS if getattr(s, k) is not None}
    if s.crop is not None and not demo:
        extra["crop"] = list(s.crop)
    if several and not per_rank:  # every rank has the whole data set: each renders its share
        data = data.split(comm.size)[comm.rank]
    source = None if demo else str(Path(s.file).resolve())
    return view(data, comm=comm if several else None, host=s.host, port=s.port, open_browser=not s.no_browser,
                source_file=source, scene_extra=extra, save_dir=s.save_dir, close_grace=s.close_grace,
                zoom=reset_zoom, demo_data=demo_data, preview_grid=s.preview_grid, **settings)
