"""Categorical colour maps for label volumes: integer labels with names, one colour each
(ParaView's "interpret values as categories").

A label volume renders with ``interpolation="nearest"`` (see
:func:`hybridvr.rectilinear.nearest_node_grid`), so every sample holds one of the labels;
the transfer function then gives each listed label its own colour and opacity, and every
other value (the background label 0, say) is transparent. The steps between labels lie
half-way between integers, so a label's colour never bleeds into its neighbour's.
"""

from __future__ import annotations

import json
import numbers
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InvalidParameterError, ReadError

__all__ = ["Category", "parse_categories", "categorical_transfer_function", "DEFAULT_OPACITY"]

#: Opacity of a listed label without its own (per unit distance, as every opacity).
DEFAULT_OPACITY = 0.5


@dataclass(frozen=True)
class Category:
    """One label: its name, and its colour (r, g, b in [0, 1]) and opacity if given."""

    name: str
    color: tuple = None
    opacity: float = None


def _color(value, where):
    import cmap

    if isinstance(value, (list, tuple)) and len(value) == 3 and all(isinstance(c, numbers.Real) for c in value):
        rgb = tuple(float(c) for c in value)
        if all(0.0 <= c <= 1.0 for c in rgb):
            return rgb
    elif isinstance(value, str):
        try:
            return tuple(float(c) for c in cmap.Color(value).rgba[:3])
        except (ValueError, TypeError, KeyError):
            pass
    raise InvalidParameterError(f"{where}: color {value!r}: expected [r, g, b] in [0, 1], '#rrggbb' or a colour name")


def _label(key, where):
    text = str(key).strip()
    try:
        label = int(text)
    except ValueError:
        raise InvalidParameterError(f"{where}: label {key!r} is not an integer") from None
    return label


def _entry(key, value, where):
    label = _label(key, where)
    where = f"{where}: label {label}"
    if isinstance(value, str):
        if not value.strip():
            raise InvalidParameterError(f"{where}: empty name")
        return label, Category(value.strip())
    if isinstance(value, dict):
        unknown = set(value) - {"name", "color", "opacity"}
        if unknown:
            raise InvalidParameterError(f"{where}: unknown key {sorted(unknown)[0]!r}; expected name, color, opacity")
        name = value.get("name", str(label))
        if not isinstance(name, str) or not name.strip():
            raise InvalidParameterError(f"{where}: name {name!r}: expected a non-empty string")
        color = None if value.get("color") is None else _color(value["color"], where)
        opacity = value.get("opacity")
        if opacity is not None and (isinstance(opacity, bool) or not isinstance(opacity, numbers.Real)
                                    or not 0.0 <= opacity <= 1.0):
            raise InvalidParameterError(f"{where}: opacity {opacity!r}: expected a number in [0, 1]")
        return label, Category(name.strip(), color, None if opacity is None else float(opacity))
    raise InvalidParameterError(f"{where}: {value!r}: expected a name or a table of name, color, opacity")


def parse_categories(value):
    """{label: Category}, sorted by label, from ``"1:bone,2:muscle"``, the path of a JSON
    file holding ``{"1": "bone", "2": {"name": "muscle", "color": "#c04040",
    "opacity": 0.3}}``, or a dict of the same (a scene file's table).

    Raises
    ------
    InvalidParameterError
        Naming the entry: a label that is not an integer, a repeated label, an empty
        name, a bad colour or opacity.
    ReadError
        A JSON file that cannot be read or parsed.

    Examples
    --------
    >>> parse_categories("1:bone, 2:muscle")[2]
    Category(name='muscle', color=None, opacity=None)
    >>> parse_categories({"3": {"name": "fat", "color": [1, 1, 0]}})[3].color
    (1.0, 1.0, 0.0)
    """
    where = "categories"
    if isinstance(value, (str, Path)) and (str(value).lower().endswith(".json") or Path(str(value)).is_file()):
        path = Path(value)
        try:
            value = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ReadError(f"{path}: no such file (--categories)") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ReadError(f"{path}: not a readable JSON file of categories ({exc})") from None
        where = str(path)
        if not isinstance(value, dict):
            raise InvalidParameterError(f"{path}: expected a JSON object of label: name pairs")
    if isinstance(value, str):
        items = []
        for item in value.split(","):
            key, sep, name = item.partition(":")
            if not sep:
                raise InvalidParameterError(f"{where} {value!r}: {item.strip()!r} is not LABEL:NAME "
                                            "(e.g. \"1:bone,2:muscle\")")
            items.append((key, name))
    elif isinstance(value, dict):
        items = list(value.items())
    else:
        raise InvalidParameterError(f"{where}: {value!r}: expected \"LABEL:NAME,...\", a JSON file or a table")
    if not items:
        raise InvalidParameterError(f"{where}: no categories")
    categories = {}
    for key, entry in items:
        label, category = _entry(key, entry, where)
        if label in categories:
            raise InvalidParameterError(f"{where}: label {label} given twice")
        categories[label] = category
    return dict(sorted(categories.items()))


def _palette(count):
    """`count` distinct colours: tab10, or glasbey beyond 10."""
    import cmap

    stops = cmap.Colormap("tab10" if count <= 10 else "glasbey").color_stops.color_array[:, :3]
    return [tuple(float(c) for c in stops[i % len(stops)]) for i in range(count)]


def categorical_transfer_function(categories, *, opacity=DEFAULT_OPACITY, unit_distance=None):
    """A :class:`~hybridvr.TransferFunction` giving each label of `categories` ({label:
    Category or name}, as :func:`parse_categories` returns) its colour (its own, else
    the next of tab10 / glasbey) and opacity (its own, else `opacity`) over
    ``[label - 0.5, label + 0.5]``; every other value is transparent. `opacity` may
    also be a list of ``(value, alpha)`` control points in label values, used as given.

    Returns
    -------
    (TransferFunction, [(label, name, (r, g, b))])
        The function and the legend's entries.

    Examples
    --------
    >>> tf, legend = categorical_transfer_function({1: "bone", 2: "muscle"})
    >>> rgb, alpha = tf.evaluate([0.0, 1.0, 2.0])
    >>> alpha.tolist(), [name for _, name, _ in legend]
    ([0.0, 0.5, 0.5], ['bone', 'muscle'])
    """
    from .transfer import TransferFunction

    if not categories:
        raise InvalidParameterError("categories: no categories")
    categories = {int(k): v if isinstance(v, Category) else Category(str(v)) for k, v in sorted(categories.items())}
    palette = iter(_palette(sum(c.color is None for c in categories.values())))
    colors, alphas, legend = [], [], []
    for label, category in categories.items():
        rgb = category.color if category.color is not None else next(palette)
        alpha = category.opacity if category.opacity is not None else \
            float(opacity) if isinstance(opacity, numbers.Real) else 1.0
        lo, hi = label - 0.5, label + 0.5
        # Steps at the half-integers: the colour holds over the label's whole interval;
        # between non-adjacent labels the opacity drops to 0.
        colors += [(lo, rgb), (hi, rgb)]
        if alphas and alphas[-1][0] < lo:
            alphas.append((alphas[-1][0], 0.0))
            alphas.append((lo, 0.0))
        elif not alphas:
            # From a point below the step: the renderer's table starts at the first point
            # and clamps below it, so the first point itself must be transparent.
            alphas += [(lo - 0.5, 0.0), (lo, 0.0)]
        alphas += [(lo, alpha), (hi, alpha)]
        legend.append((label, category.name, rgb))
    alphas += [(alphas[-1][0], 0.0), (alphas[-1][0] + 0.5, 0.0)]
    if not isinstance(opacity, numbers.Real):  # explicit control points
        alphas = opacity
    tf = TransferFunction(colors=colors, opacity=alphas, unit_distance=unit_distance)
    return tf, legend

