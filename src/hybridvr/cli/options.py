"""The option values of every command: the defaults, and one parser per option that takes
the command line's text or a scene file's TOML value (a bad value: :class:`hybridvr.errors.InvalidParameterError`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from .. import errors

EXIT_ERROR = 2
DEMO_KINDS = ("tets", "hexes", "grid", "curvilinear", "points")
SAMPLER_CHOICES = ("auto", "raster", "direct", "kernel")
KERNEL_CHOICES = ("paper", "inverse_square", "wendland")
SCALES = ("linear", "log")
CROP_MODES = ("exact", "cells")
#: --interpolation: of the samples (render, demo, simulate: linear, nearest) or of movie's --path key frames.
SAMPLE_INTERPOLATIONS = ("linear", "nearest")
PATH_INTERPOLATIONS = ("linear", "catmull-rom")
INTERPOLATIONS = ("linear", "nearest", "catmull-rom")

#: Values of the options a command line leaves out (before the command's own, below).
DEFAULTS = {
    "size": (1024, 1024), "samples": 1000, "camera": "outside", "azimuth": 0.0, "elevation": 0.0, "zoom": 1.0,
    "small_elements": "drop", "large_element_samples": 100, "background": (0.0, 0.0, 0.0), "transparent": False,
    "no_clobber": False, "force": False, "stats": False, "sampler": "auto", "kernel": "paper", "legend": False,
    "scale": "linear", "view": "iso", "quiet": False, "crop_mode": "exact", "outline": False, "axes": False,
}
COMMAND_DEFAULTS = {
    "demo": {"kind": "tets", "background": (0.05, 0.05, 0.08), "output": "demo.png"},
    "render": {"output": "render.png"},
    "simulate": {"ranks": 16, "output": "simulate.png"},
    "info": {},
    "movie": {"output_dir": "frames", "fps": 24.0, "no_resume": False, "axis": "view_up"},
    # An interactive view: smaller frames; the background of a demo is the demo's (None: black or that).
    "view": {"size": (512, 512), "samples": 256, "port": 0, "host": "127.0.0.1", "no_browser": False,
             "save_dir": ".", "close_grace": 3.0, "background": None, "preview_grid": "auto"},
}


#: Frames of a --path when neither --frames nor the path file's "frames" says.
PATH_FRAMES = 120
#: Degrees per frame of an --orbit without --frames.
ORBIT_DEGREES_PER_FRAME = 3.0


# Option values: each parser takes the command line's text or a scene file's TOML value.

class _Bad(Exception):
    """An option value that does not parse; the text says what was expected."""


def _real(value):
    """A finite float from a number or numeric text, else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, str):
        try:
            value = float(value.strip())
        except ValueError:
            return None
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    return float(value)


def _integer(value):
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, str):
        try:
            return int(value.strip())
        except ValueError:
            return None
    return None


def _items(value):
    """The items of "a,b,c" or of a TOML array."""
    if isinstance(value, str):
        return [v.strip() for v in value.split(",")]
    if isinstance(value, (list, tuple)):
        return list(value)
    return [value]


def _numbers(count, what, kind=float):
    convert = _real if kind is float else _integer

    def parse(value):
        items = _items(value)
        numbers = [convert(v) for v in items]
        if len(items) not in ((count,) if isinstance(count, int) else count) or any(v is None for v in numbers):
            raise _Bad(f"expected {what}")
        return tuple(numbers)
    return parse


def _number(kind, rule=None, ok=lambda v: True):
    convert = _real if kind is float else _integer

    def parse(value):
        number = convert(value)
        if number is None or not ok(number):
            raise _Bad(f"expected {rule or ('an integer' if kind is int else 'a number')}")
        return number
    return parse


def _string(value):
    if not isinstance(value, str) or not value:
        raise _Bad("expected a non-empty string")
    return value


def _boolean(value):
    if not isinstance(value, bool):
        raise _Bad("expected true or false")
    return value


def _choice(*choices):
    def parse(value):
        if value not in choices:
            raise _Bad(f"expected one of {', '.join(choices)}")
        return value
    return parse


def _size(value):
    if isinstance(value, str):
        parts = value.lower().split("x")
    elif isinstance(value, (list, tuple)):
        parts = list(value)
    else:
        parts = []
    numbers = [_integer(v) for v in parts]
    if len(numbers) != 2 or None in numbers:
        raise _Bad("expected WIDTHxHEIGHT, e.g. 1024x768")
    if min(numbers) < 1:
        raise _Bad("expected WIDTHxHEIGHT of positive integers, e.g. 1024x768")
    return tuple(numbers)


def _range(value):
    lo, hi = _numbers(2, "LO,HI: two finite numbers, e.g. 0,1.5")(value)
    if not lo < hi:
        raise _Bad("expected LO < HI")
    return lo, hi


def _crop(value):
    box = _numbers(6, "xmin,xmax,ymin,ymax,zmin,zmax: six finite numbers")(value)
    for axis, lo, hi in zip("xyz", box[0::2], box[1::2]):
        if lo > hi:
            raise _Bad(f"expected {axis}min <= {axis}max, got {lo:g} > {hi:g}")
    return box


def _clip_planes(value):
    """[(origin, normal)] from "OX,OY,OZ,NX,NY,NZ" (or six numbers), or a list of them
    (--clip-plane is repeatable; a scene file gives one or a list)."""
    expected = "OX,OY,OZ,NX,NY,NZ: six finite numbers, a point on the plane and a normal into the half-space to keep"
    one = _numbers(6, expected)
    many = [value] if isinstance(value, str) or (isinstance(value, (list, tuple)) and value
                                                  and not isinstance(value[0], (str, list, tuple))) else value
    if not isinstance(many, (list, tuple)) or not many:
        raise _Bad(f"expected {expected}")
    planes = []
    for item in many:
        numbers = one(item)
        if not any(numbers[3:]):
            raise _Bad("expected a non-zero normal NX,NY,NZ")
        planes.append((numbers[:3], numbers[3:]))
    return planes


def _background(value):
    rgb = _numbers(3, "R,G,B: three numbers in [0, 1], e.g. 0.1,0.1,0.2")(value)
    if any(not 0 <= c <= 1 for c in rgb):
        raise _Bad("expected R,G,B components in [0, 1]")
    return rgb


def _opacity(value):
    """[(kind, x, alpha)] with kind '%' (a percentage of the range) or '=' (a data value)."""
    expected = 'expected "value:alpha,..." with values in data units or percentages, e.g. "10%:0,90%:0.8"'
    if isinstance(value, str):
        pairs = [item.split(":") for item in value.split(",")]
    elif isinstance(value, (list, tuple)):
        pairs = [list(item) if isinstance(item, (list, tuple)) else [item] for item in value]
    else:
        pairs = []
    if not pairs:
        raise _Bad(expected)
    points = []
    for pair in pairs:
        if len(pair) != 2:
            raise _Bad(expected)
        x, alpha = pair
        percent = isinstance(x, str) and x.strip().endswith("%")
        x = _real(x.strip()[:-1] if percent else x)
        alpha = _real(alpha)
        if x is None or alpha is None:
            raise _Bad(expected)
        if not 0 <= alpha <= 1:
            raise _Bad(f"expected opacities in [0, 1], got {alpha:g}")
        if percent and not 0 <= x <= 100:
            raise _Bad(f"expected percentages in [0, 100], got {x:g}%")
        points.append(("%" if percent else "=", x, alpha))
    return points


def _categories(value):
    """{label (int): (name, colour or None, opacity or None)} from "1:bone,2:muscle", a
    JSON file of {"1": "bone", ...} or {"1": {"name": ..., "color": ..., "opacity": ...}},
    or a scene file's table of the same."""
    from ..categories import parse_categories

    try:
        return parse_categories(value)
    except errors.InvalidParameterError as exc:
        raise _Bad(str(exc)) from None


def _legend(value):
    """False, or where the legend goes: "outside" (the canvas grows, the default of a bare
    --legend or legend = true) or "inside" (drawn over the image's right edge)."""
    if value is True:
        return "outside"
    if value is False or value in ("inside", "outside"):
        return value
    looks_like_a_file = isinstance(value, str) and ("." in value or "/" in value)
    raise _Bad("expected inside or outside (or, in a scene file, true or false)"
               + ("; a FILE right after --legend is taken for its placement: give FILE first" if looks_like_a_file
                  else ""))


def _view(value):
    from ..camera import VIEW_DIRECTIONS

    if not isinstance(value, str) or value.lower() not in VIEW_DIRECTIONS:
        raise _Bad(f"expected one of {', '.join(VIEW_DIRECTIONS)}")
    return value.lower()


def _view_up(value):
    up = _numbers(3, "X,Y,Z: three numbers, e.g. 0,0,1")(value)
    if not any(up):
        raise _Bad("expected a non-zero vector")
    return up


def _camera_value(value):
    if isinstance(value, dict):
        return value
    return _string(value)


def _format(value):
    from ..io import FORMATS

    if value not in FORMATS:
        raise _Bad(f"unknown format; expected one of {', '.join(FORMATS)}")
    return value


def _columns(value):
    items = _items(value)
    if len(items) != 3 or not all(isinstance(v, str) and v for v in items):
        raise _Bad("expected the three position columns X,Y,Z, e.g. x_m,y_m,z_m")
    return tuple(items)


def _max_memory(value):
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise _Bad("expected a number of bytes such as 4GB or 512MB")
    return value


def _preview_grid(value):
    if value == "auto":
        return value
    number = _integer(value)
    if number is None or not (number == 0 or 8 <= number <= 512):
        raise _Bad("expected auto, 0 (off) or an integer from 8 to 512")
    return number


PARSERS = {
    "file": _string, "field": _string, "opacity_field": _string, "output": _string, "save_camera": _string,
    "size": _size, "samples": _number(int), "camera": _camera_value,
    "azimuth": _number(float), "elevation": _number(float), "zoom": _number(float),
    "colormap": _string, "opacity": _opacity, "range": _range, "scale": _choice(*SCALES),
    "unit_distance": _number(float, "a finite number > 0", lambda v: v > 0),
    # clip planes, outline and axes, label volumes (issue 18)
    "clip_plane": _clip_planes, "crop_mode": _choice(*CROP_MODES), "outline": _boolean, "axes": _boolean,
    "categories": _categories,
    "background": _background, "crop": _crop, "legend": _legend, "legend_title": _string, "transparent": _boolean,
    "view": _view, "view_up": _view_up, "quiet": _boolean, "stats_json": _string,
    "no_clobber": _boolean, "force": _boolean, "stats": _boolean, "max_memory": _max_memory,
    "sampler": _choice(*SAMPLER_CHOICES), "kernel": _choice(*KERNEL_CHOICES),
    "small_elements": _choice("nearest", "drop"), "large_element_samples": _number(int),
    "threads": _number(int), "ranks": _number(int), "tets": _number(int), "kind": _choice(*DEMO_KINDS),
    "dims": _numbers((3, 4), "NX,NY,NZ (or NX,NY,NZ,K for K components): integers", int),
    "dtype": _string, "order": _choice("xyz", "zyx"), "spacing": _numbers(3, "SX,SY,SZ: three numbers"),
    "origin": _numbers(3, "OX,OY,OZ: three numbers"), "frame": _number(int), "dataset": _string,
    "format": _format, "columns": _columns,
    # hybridvr movie
    "demo": _choice(*DEMO_KINDS), "orbit": _number(float), "axis": _choice("view_up", "x", "y", "z"),
    "frames": _number(int, "an integer >= 1", lambda v: v >= 1), "path": _string,
    # movie --path: linear | catmull-rom; render: linear | nearest (each command checks its own)
    "interpolation": _choice(*INTERPOLATIONS), "output_dir": _string, "mp4": _string,
    "fps": _number(float, "a finite number > 0", lambda v: v > 0), "no_resume": _boolean,
    # hybridvr view
    "port": _number(int, "an integer from 0 (a free port) to 65535", lambda v: 0 <= v <= 65535), "host": _string,
    "no_browser": _boolean, "save_dir": _string,
    "close_grace": _number(float, "a finite number >= 0", lambda v: v >= 0), "preview_grid": _preview_grid,
}


def _show(value):
    return repr(value) if isinstance(value, str) else json.dumps(value) if isinstance(value, (list, dict)) \
        else str(value)


def _parse(key, value, where):
    try:
        return PARSERS.get(key, lambda v: v)(value)
    except _Bad as bad:
        raise errors.InvalidParameterError(f"{where(key)} {_show(value)}: {bad}") from None


def _option(key):
    return "--" + key.replace("_", "-")


def read_text_file(path, missing, unreadable):
    """The UTF-8 text of a file the command line names (a scene or a camera path): a
    missing file raises ReadError(`missing`), an unreadable one ReadError(`unreadable`
    followed by the reason in parentheses)."""
    try:
        return Path(path).read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise errors.ReadError(missing) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise errors.ReadError(f"{unreadable} ({exc})") from None
