"""What the viewer shows: the render settings a page can change, checked one by one, and
the files a "save" writes (PNG, camera JSON, scene TOML, camera key frames) in the form
``hybridvr render --scene`` and ``hybridvr movie --path`` read."""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from pathlib import Path

from ..camera import Camera
from ..errors import HybridVRError, InvalidParameterError
from ..render import SAMPLERS
from ..transfer import TransferFunction

#: Largest image side and samples per ray the page may ask for (an interactive view:
#: a typo such as 40000 should be refused, not start a minute-long frame).
MAX_VIEW_SIZE = 4096
MAX_VIEW_SAMPLES = 10_000
SCALES = ("linear", "log")
#: Colormaps the page offers (any name cmap knows is accepted from a command line).
COLORMAPS = ("viridis", "plasma", "inferno", "magma", "cividis", "turbo", "coolwarm", "gray", "cubehelix")
#: The settings a page's "set" message may change.
SETTABLE = ("field", "colormap", "opacity", "range", "scale", "samples", "size", "sampler")
#: The render() options a viewer passes on unchanged (from the command line), also into saved scene files.
RENDER_OPTIONS = ("small_elements", "large_element_samples", "kernel", "threads", "max_memory")


def _opacity_points(value):
    """[(value, alpha), ...] from a list of pairs or a "v:a,v:a" string (data units)."""
    expected = 'expected "value:alpha,..." (data values, opacities in [0, 1]), e.g. "0:0,0.5:0.2,1:0.9"'
    if isinstance(value, str):
        pairs = [item.split(":") for item in value.split(",") if item.strip()]
    elif isinstance(value, (list, tuple)):
        pairs = [list(item) if isinstance(item, (list, tuple)) else [item] for item in value]
    else:
        pairs = []
    if not pairs:
        raise InvalidParameterError(f"opacity {value!r}: {expected}")
    points = []
    for i, pair in enumerate(pairs):
        try:
            x, alpha = (float(v) for v in pair)
        except (TypeError, ValueError):
            raise InvalidParameterError(f"opacity {value!r}: point {i} is {pair!r}; {expected}") from None
        if not (math.isfinite(x) and math.isfinite(alpha)):
            raise InvalidParameterError(f"opacity {value!r}: point {i} is not finite; {expected}")
        if not 0 <= alpha <= 1:
            raise InvalidParameterError(f"opacity {value!r}: point {i} has opacity {alpha:g}, expected 0..1")
        if points and x < points[-1][0]:
            raise InvalidParameterError(f"opacity {value!r}: point {i} at {x:g} comes after {points[-1][0]:g}; "
                                        "the points must be sorted by value")
        points.append((x, alpha))
    return points


def _integer(value, name, low, high):
    if isinstance(value, str):
        try:
            value = int(value.strip())
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not low <= value <= high:
        raise InvalidParameterError(f"{name} = {value!r}, expected an integer from {low} to {high}")
    return int(value)


def _range(value):
    if value is None:
        return None
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"range = {value!r}, expected [LO, HI] (two numbers) or null for the "
                                    "field's range") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise InvalidParameterError(f"range = {value!r}, expected finite LO < HI")
    return (lo, hi)


@dataclasses.dataclass
class ViewState:
    """The settings of the frame a viewer shows.

    ``opacity`` and ``range`` are in data units, also with ``scale="log"`` (as the
    ``--opacity`` and ``--range`` options of ``hybridvr render``); None means the
    default ramp over, and the colormap over, the field's range.

    Examples
    --------
    >>> state = ViewState(field="density", camera=Camera((0, -5, 0), (0, 0, 0)))
    >>> state.changed({"samples": "64", "opacity": "0:0,1:0.5"}).samples
    64
    >>> state.changed({"size": [9000, 10]})
    Traceback (most recent call last):
    ...
    hybridvr.errors.InvalidParameterError: size: width = 9000, expected an integer from 1 to 4096
    """

    field: str
    camera: Camera
    fields: tuple = ()
    colormap: str = "viridis"
    opacity: list | None = None
    range: tuple | None = None
    scale: str = "linear"
    samples: int = 256
    size: tuple = (512, 512)
    sampler: str = "auto"
    opacity_field: str | None = None
    background: tuple = (0.0, 0.0, 0.0)
    unit_distance: float | None = None
    #: A ParaView preset (FILE.json or FILE.json:NAME) given on the command line: offered
    #: beside COLORMAPS (a page cannot name other files).
    preset: str | None = None
    #: More keyword arguments of :func:`hybridvr.render` (RENDER_OPTIONS), as given.
    options: dict = dataclasses.field(default_factory=dict)

    def copy(self):
        return dataclasses.replace(self, camera=self.camera.copy(), options=dict(self.options),
                                   opacity=None if self.opacity is None else list(self.opacity))

    def changed(self, changes):
        """A copy with `changes` (a dict of SETTABLE keys) applied, each checked.

        Raises
        ------
        InvalidParameterError
            Naming the setting and the bad value (the state itself stays as it was).
        """
        if not isinstance(changes, dict):
            raise InvalidParameterError(f"set: {changes!r}, expected an object of settings")
        new = self.copy()
        for key, value in changes.items():
            if key not in SETTABLE:
                raise InvalidParameterError(f"set: unknown setting {key!r}; the settings are {', '.join(SETTABLE)}")
            if key == "field":
                if not isinstance(value, str) or not value:
                    raise InvalidParameterError(f"field = {value!r}, expected a field name")
                name = value.partition(":")[0] if value not in self.fields else value
                if self.fields and name not in self.fields:
                    raise InvalidParameterError(f"field {value!r} not found; the data has "
                                                f"{', '.join(map(repr, self.fields))}")
                new.field = value
            elif key == "colormap":
                if value != self.preset:
                    try:
                        TransferFunction(colormap=value)
                    except HybridVRError as exc:
                        raise InvalidParameterError(str(exc)) from None
                new.colormap = value
            elif key == "opacity":
                new.opacity = None if value in (None, "") else _opacity_points(value)
            elif key == "range":
                new.range = _range(value)
            elif key == "scale":
                if value not in SCALES:
                    raise InvalidParameterError(f"scale = {value!r}, expected one of {', '.join(SCALES)}")
                new.scale = value
            elif key == "samples":
                new.samples = _integer(value, "samples", 1, MAX_VIEW_SAMPLES)
            elif key == "size":
                if not isinstance(value, (list, tuple)) or len(value) != 2:
                    raise InvalidParameterError(f"size = {value!r}, expected [WIDTH, HEIGHT]")
                new.size = (_integer(value[0], "size: width", 1, MAX_VIEW_SIZE),
                            _integer(value[1], "size: height", 1, MAX_VIEW_SIZE))
            elif key == "sampler":
                if value not in SAMPLERS:
                    raise InvalidParameterError(f"sampler = {value!r}, expected one of {', '.join(SAMPLERS)}")
                new.sampler = value
        new.transfer_function()  # a bad combination (e.g. log of a range <= 0) fails here
        return new

    @property
    def log(self):
        return self.scale == "log"

    def render_units(self, value, what):
        """`value` as the renderer sees it: log10 of it with ``scale="log"``."""
        if not self.log:
            return value
        if value <= 0:
            raise InvalidParameterError(f"{what}: {value:g} is not > 0; with scale log values are data values "
                                        "placed at their log10")
        return math.log10(value)

    @property
    def colormaps(self):
        """The colormaps a page offers: COLORMAPS and the command line's preset."""
        return (*COLORMAPS, *([self.preset] if self.preset else []))

    def transfer_function(self, field_range=None, opacity_range=None):
        """The :class:`~hybridvr.TransferFunction` of these settings (a preset colormap
        as ``hybridvr render --colormap PRESET.json`` reads it). `field_range` and
        `opacity_range` (render units): where the colours and the default opacity ramp
        lie without a range of their own, instead of the rendered data's ranges (a
        preview of a stand-in takes the data's, so its colours are the full frame's)."""
        color_range = field_range if self.range is None else \
            tuple(self.render_units(v, f"range {self.range[0]:g},{self.range[1]:g}") for v in self.range)
        opacity = None if self.opacity is None else \
            [(self.render_units(x, f"opacity value {x:g}"), a) for x, a in self.opacity]
        try:
            if self.preset is not None and self.colormap == self.preset:
                from ..cli.transfer_function import _preset_source

                path, name = _preset_source(self.preset)
                if self.range is not None:  # as render's --range: the preset's span goes there
                    return TransferFunction.from_paraview(path, name, range=color_range, rescale=True,
                                                          opacity=opacity, unit_distance=self.unit_distance)
                return TransferFunction.from_paraview(path, name, range=field_range, log=self.log, opacity=opacity,
                                                      unit_distance=self.unit_distance)
            return TransferFunction(colormap=self.colormap, range=color_range, opacity=opacity,
                                    opacity_range=None if opacity is not None else opacity_range,
                                    unit_distance=self.unit_distance)
        except HybridVRError as exc:
            raise InvalidParameterError(str(exc)) from None

    def to_message(self):
        """The settings as the page gets them (JSON-able)."""
        return {"field": self.field, "fields": list(self.fields), "colormap": self.colormap,
                "opacity": None if self.opacity is None else [list(p) for p in self.opacity],
                "range": None if self.range is None else list(self.range), "scale": self.scale,
                "samples": self.samples, "size": list(self.size), "sampler": self.sampler,
                "camera": self.camera.to_dict()}


# --------------------------------------------------------------------------------------------
# Saving: the files of `hybridvr render --scene` and `hybridvr movie --path`.

def _toml_value(value):
    """A TOML value of a string, number, bool or (nested) list; JSON's string and number
    syntax is TOML's for everything written here."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, float) and not math.isfinite(value):
        raise InvalidParameterError(f"scene file: {value!r} cannot be written")
    return json.dumps(value)


def scene_toml(state, *, file, camera_file, extra=None):
    """The text of a scene file for ``hybridvr render --scene`` (keys: its long options).

    Examples
    --------
    >>> state = ViewState(field="T", camera=Camera((0, -5, 0), (0, 0, 0)), range=(0.0, 2.0))
    >>> print(scene_toml(state, file="/data/t.vtu", camera_file="view.camera.json").splitlines()[1])
    file = "/data/t.vtu"
    """
    keys = {"file": file, "field": state.field, "opacity_field": state.opacity_field,
            "size": f"{state.size[0]}x{state.size[1]}", "samples": state.samples, "sampler": state.sampler,
            "colormap": state.colormap, "scale": state.scale,
            "range": None if state.range is None else list(state.range),
            "opacity": None if state.opacity is None else [list(p) for p in state.opacity],
            "unit_distance": state.unit_distance, "background": list(state.background), "camera": camera_file,
            **{key: value for key, value in state.options.items() if key in RENDER_OPTIONS}, **(extra or {})}
    lines = ["# hybridvr view: render this view with  hybridvr render --scene THIS_FILE"]
    lines += [f"{key.replace('_', '-')} = {_toml_value(value)}" for key, value in keys.items() if value is not None]
    return "\n".join(lines) + "\n"


def append_keyframe(path, camera):
    """Add `camera` to the key-frame file at `path` (``{"keyframes": [...]}``, as
    ``hybridvr movie --path`` reads it), creating it; returns the new number of key frames."""
    from ..result import write_atomically

    path = Path(path)
    document = {"keyframes": []}
    if path.exists():
        try:
            document = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise InvalidParameterError(f"{path}: cannot add a key frame, the file is not a key-frame JSON ({exc})") \
                from None
        if not isinstance(document, dict) or not isinstance(document.get("keyframes"), list):
            raise InvalidParameterError(f"{path}: cannot add a key frame, expected {{\"keyframes\": [...]}}")
    document["keyframes"].append(camera.to_dict())
    write_atomically(path, (json.dumps(document, indent=2) + "\n").encode())
    return len(document["keyframes"])
