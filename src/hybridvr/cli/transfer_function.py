"""The transfer function of the view options (``--colormap``, ``--opacity``, ``--range``, ``--scale``),
and each demo's own look.
"""

from __future__ import annotations

import math
from pathlib import Path

from .. import errors


# Three translucent bands of the demo density: the halo, the shell and the blobs (tets, hexes, grid, curvilinear).
DEMO_OPACITY = [(0.0, 0.0), (0.04, 0.0), (0.07, 0.08), (0.1, 0.0), (0.2, 0.0), (0.3, 0.5), (0.36, 0.0),
                (0.5, 0.0), (0.62, 0.9), (1.0, 1.0)]
# The point clusters' density spans three decades (Plummer profiles): opacity rises over it
# and the colormap is laid out on log10(density) in [-3, 0].
DEMO_POINTS_OPACITY = [(0.0, 0.0), (0.0005, 0.0), (0.002, 0.03), (0.01, 0.08), (0.05, 0.2), (0.3, 0.5),
                       (1.0, 0.9)]
DEMO_POINTS_LOG_RANGE = (-3.0, 0.0)


def _preset_source(colormap):
    """(file, preset name or None) when `colormap` names a ParaView preset file, else None."""
    if not colormap:
        return None
    if Path(colormap).is_file() or colormap.lower().endswith(".json"):
        return colormap, None
    head, sep, name = colormap.rpartition(":")
    if sep and head.lower().endswith(".json") and name:
        return head, name
    return None


def _demo_transfer_function(kind, colormap, unit_distance=None):
    """Each demo's look: the bands of DEMO_OPACITY on the demo density (all kinds but points),
    or, for the points, DEMO_POINTS_OPACITY with the colormap spread over log10(density)."""
    import numpy as np

    from ..transfer import TransferFunction

    if kind != "points":
        return TransferFunction(colormap=colormap or "turbo", range=(0.0, 0.8), opacity=DEMO_OPACITY,
                                unit_distance=unit_distance)
    exponents = np.linspace(*DEMO_POINTS_LOG_RANGE, 16)
    rgb = TransferFunction(colormap=colormap or "inferno", range=DEMO_POINTS_LOG_RANGE).color(exponents)
    colors = [(float(10.0**e), tuple(float(c) for c in row)) for e, row in zip(exponents, rgb)]
    return TransferFunction(colors=[(0.0, colors[0][1])] + colors, opacity=DEMO_POINTS_OPACITY,
                            unit_distance=unit_distance)


class _Ranges:
    """Finite (min, max) of the data's fields, computed once each when needed; with
    `comm`, `data` is this rank's piece and the ranges are reduced over all ranks (every
    rank asks for the same fields in the same order: the settings are the same)."""

    def __init__(self, data, comm=None):
        self.data, self.comm, self.cache = data, comm, {}

    def __call__(self, spec):
        if spec not in self.cache:
            field = self.data.field(spec)
            if self.comm is None:
                self.cache[spec] = field.finite_range()
            else:
                from ..render import _finite_range_of

                lo, hi = _finite_range_of(field.values)
                lo, hi = self.comm.allreduce([lo], "min"), self.comm.allreduce([hi], "max")
                if lo > hi:
                    raise errors.FieldError(f"field {spec!r}: no finite value on any rank")
                self.cache[spec] = (lo, hi)
        return self.cache[spec]


def _in_render_units(value, log, what):
    if not log:
        return value
    if value <= 0:
        raise errors.InvalidParameterError(f"{what}: {value:g} is not > 0; with --scale log values are data "
                                           "values placed at their log10")
    return math.log10(value)


def _transfer_function(s, ranges, color_spec, opacity_spec, demo_kind):
    from ..transfer import TransferFunction

    log = s.scale == "log"
    preset = _preset_source(s.colormap)
    if demo_kind is not None and s.opacity is None and s.range is None and not log and preset is None:
        return _demo_transfer_function(demo_kind, s.colormap, unit_distance=s.unit_distance)
    color_range = None
    if s.range is not None:
        shown = ",".join(f"{v:g}" for v in s.range)
        color_range = tuple(_in_render_units(v, log, f"--range {shown}") for v in s.range)
    opacity = None
    if s.opacity is not None:
        opacity = []
        for kind, x, alpha in s.opacity:
            if kind == "%":
                lo, hi = ranges(opacity_spec or color_spec)
                x = lo + x / 100.0 * (hi - lo)
            else:
                x = _in_render_units(x, log, f"--opacity value {x:g}")
            if opacity and x < opacity[-1][0]:
                raise errors.InvalidParameterError(
                    f"--opacity: control points must be sorted by value; {x:g} comes after {opacity[-1][0]:g}"
                    + (" (in log10 units)" if log else ""))
            opacity.append((x, alpha))
    if preset is not None:
        path, name = preset
        if color_range is not None:  # --range: the preset's span goes there, whatever its units
            return TransferFunction.from_paraview(path, name, range=color_range, rescale=True, opacity=opacity,
                                                  unit_distance=s.unit_distance)
        return TransferFunction.from_paraview(path, name, range=ranges(color_spec), log=log, opacity=opacity,
                                              unit_distance=s.unit_distance)
    default = ("inferno" if demo_kind == "points" else "turbo") if demo_kind is not None else "viridis"
    return TransferFunction(colormap=s.colormap or default, range=color_range, opacity=opacity,
                            unit_distance=s.unit_distance)
