"""Transfer functions: map scalar values to colour and opacity.

A :class:`TransferFunction` holds two piecewise-linear functions of the data
value (RGB and opacity) and VTK's scalar opacity unit distance.  The renderer
samples it into :class:`TransferTables` once per frame; the exact
:meth:`TransferFunction.evaluate` is the reference those tables are tested on.
As in VTK, values outside the control points take the end point's colour and
opacity (clamping).  Control points may share a value to make a step; exactly
at that value the last of them wins.  NaN values are transparent black.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from hybridvr._colormaps import (PARAVIEW_NORMALIZED_SPANS, _fmt, _paraview_preset, _paraview_quads, _real,
                                 _resolve_colormap)
from hybridvr.errors import InvalidParameterError, InvalidTransferFunctionError

__all__ = ["TransferFunction", "TransferTables", "default_unit_distance", "misses_the_data"]

_PRESETS = {
    "default": {"colormap": "viridis"},
    "thermal": {"colormap": "inferno"},
    "grayscale": {"colormap": "gray"},
}


def _as_tuple(x, n):
    try:
        t = None if isinstance(x, (str, bytes)) else tuple(x)
    except TypeError:
        t = None
    return t if t is not None and len(t) == n else None


def _parse_points(points, name, *, rgb):
    """Validate ``[(value, alpha), ...]`` or ``[(value, (r, g, b)), ...]``."""
    shape = "(value, (r, g, b))" if rgb else "(value, alpha)"
    what = "colour components" if rgb else "opacity"
    if isinstance(points, (str, bytes)) or not hasattr(points, "__len__"):
        raise InvalidTransferFunctionError(
            f"{name} = {points!r}: expected a list of {shape} control points")
    if len(points) == 0:
        raise InvalidTransferFunctionError(f"{name} = []: need at least one control point")
    xs, ys = [], []
    # Control-point lists are short, so a plain loop gives the best messages.
    for i, item in enumerate(points):
        where = f"{name}[{i}] = {_fmt(item)}"
        pair = _as_tuple(item, 2) or (None, None)
        value = _real(pair[0])
        if value is not None and not math.isfinite(value):
            raise InvalidTransferFunctionError(f"{where}: value must be a finite number")
        c = [_real(v) for v in (_as_tuple(pair[1], 3) or [None] if rgb else [pair[1]])]
        if value is None or any(v is None for v in c):
            raise InvalidTransferFunctionError(f"{where}: expected a {shape} pair of numbers")
        if any(math.isnan(v) for v in c):
            raise InvalidTransferFunctionError(f"{where}: {what} must not be NaN")
        if any(not 0.0 <= v <= 1.0 for v in c):
            raise InvalidTransferFunctionError(f"{where}: {what} must be in [0, 1]")
        if xs and value < xs[-1]:
            raise InvalidTransferFunctionError(
                f"{where}: control points must be sorted by value (non-decreasing), "
                f"but the previous value is {xs[-1]!r}")
        xs.append(value)
        ys.append(c if rgb else c[0])
    return np.array(xs), np.array(ys, dtype=np.float64)


def _parse_range(r, name, error):
    where = f"{name} = {_fmt(r)}"
    t = _as_tuple(r, 2)
    if t is None:
        raise error(f"{where}: expected a (min, max) pair")
    lo, hi = _real(t[0]), _real(t[1])
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
        raise error(f"{where}: both ends must be finite numbers")
    if lo > hi:
        raise error(f"{where}: min must not exceed max")
    return (lo, hi)


def _log10_points(xs, where):
    if (xs <= 0).any():
        i = int(np.flatnonzero(xs <= 0)[0])
        raise InvalidTransferFunctionError(f"{where}point {i} at x = {_fmt(xs[i])}: log=True needs positive "
                                           "values (the field is rendered as its log10)")
    return np.log10(xs)


def _interp(x, xp, fp):
    """Clamped piecewise-linear interpolation; unlike np.interp, repeated ``xp`` make steps."""
    x = np.asarray(x, dtype=np.float64)
    k = len(xp)
    if k == 1:
        return np.broadcast_to(fp[0], x.shape + fp.shape[1:]).copy()
    i = np.searchsorted(xp, x, side="right")
    j = np.clip(i, 1, k - 1)
    x0, x1 = xp[j - 1], xp[j]
    dx = x1 - x0
    with np.errstate(invalid="ignore", over="ignore"):
        t = np.clip((x - x0) / np.where(dx > 0, dx, 1.0), 0.0, 1.0)
    # Outside the points the clip above is not enough when the end points repeat.
    t = np.where(i == 0, 0.0, np.where(i >= k, 1.0, t))
    if fp.ndim == 2:
        t = t[..., None]
    # This form is exact on flat segments and, through the where, at t == 1.
    f0, f1 = fp[j - 1], fp[j]
    return np.clip(np.where(t == 1.0, f1, f0 + t * (f1 - f0)), 0.0, 1.0)


def _widen(lo, hi):
    return (lo - 0.5, hi + 0.5) if lo == hi else (lo, hi)


def default_unit_distance(bounds):
    """The renderer's default scalar opacity unit distance for a data set.

    It is 1/100 of the diagonal of the bounding box, so that the look of a data
    set does not depend on its units; 1.0 when the box is a single point.

    Parameters
    ----------
    bounds : array_like
        ``(xmin, xmax, ymin, ymax, zmin, zmax)`` as VTK, or
        ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]``.

    Examples
    --------
    >>> default_unit_distance((0, 3, 0, 4, 0, 0))
    0.05
    >>> default_unit_distance([[-1, -1, -1], [1, 1, 1]])  # doctest: +ELLIPSIS
    0.0346...
    >>> default_unit_distance((2, 2, 2, 2, 2, 2))
    1.0
    """
    try:
        b = np.asarray(bounds, dtype=np.float64)
    except (TypeError, ValueError):
        b = np.empty(0)
    if b.shape not in ((6,), (2, 3)):
        raise InvalidParameterError(
            f"bounds = {_fmt(bounds)}: expected (xmin, xmax, ymin, ymax, zmin, zmax) "
            "or [[xmin, ymin, zmin], [xmax, ymax, zmax]]")
    lo, hi = (b[0::2], b[1::2]) if b.shape == (6,) else b
    if not np.isfinite(b).all() or (hi < lo).any():
        raise InvalidParameterError(f"bounds = {_fmt(bounds)}: need finite bounds with min <= max")
    diagonal = float(np.linalg.norm(hi - lo))
    return diagonal / 100.0 if diagonal > 0 else 1.0


@dataclass(frozen=True, eq=False)
class TransferTables:
    """A transfer function sampled for the renderer.

    Entry ``i`` of a table holds the transfer function at
    ``lo + i * (hi - lo) / (size - 1)`` of its domain; between entries the
    renderer interpolates linearly, and outside the domain it clamps.

    Attributes
    ----------
    color_table : ndarray, shape (size, 3), float32
    color_domain : tuple of float
        ``(lo, hi)`` of ``color_table``.
    opacity_table : ndarray, shape (size,), float32
    opacity_domain : tuple of float
    """

    color_table: np.ndarray
    color_domain: tuple
    opacity_table: np.ndarray
    opacity_domain: tuple

    def core(self):
        """The tables as the compiled core classifies with them (a ``_core.TransferTables``)."""
        from hybridvr import _core

        return _core.TransferTables(self.color_table, self.color_domain, self.opacity_table, self.opacity_domain)


class TransferFunction:
    """Colour and opacity as piecewise-linear functions of the data value.

    Parameters
    ----------
    colormap : str, cmap.Colormap or array_like, default "viridis"
        A name known to the ``cmap`` package ("viridis", "coolwarm", "gray",
        ...), a ``cmap.Colormap``, or an (n, 3)/(n, 4) array of RGB(A) in
        [0, 1] spaced evenly.  It is placed over ``range``.  Its alpha is
        ignored: opacity comes from ``opacity``.  Ignored when ``colors`` is given.
    colors : list of (value, (r, g, b)), optional
        Colour control points in data units, linear in RGB between points.
    opacity : list of (value, alpha), optional
        Opacity control points in data units.  Default: the ramp
        ``[(lo, 0.0), (hi, 1.0)]`` over ``opacity_range``.
    range : (vmin, vmax), optional
        Where the colormap lies.  None: the field's global range, which the
        renderer passes to :meth:`tables`.  Does not rescale ``colors``.  A
        degenerate range ``(c, c)`` maps every value to the colormap's middle
        (and to opacity 0.5 for the default ramp).
    opacity_range : (vmin, vmax), optional
        Where the default ramp lies; None: the field's global range.  Does not
        rescale ``opacity``.
    unit_distance : float, optional
        VTK's scalar opacity unit distance in world units: a sample of opacity
        ``a`` over a segment of length ``L`` contributes
        ``1 - (1 - a) ** (L / unit_distance)``.
        None: :func:`default_unit_distance` of the data's bounds.

    Raises
    ------
    InvalidTransferFunctionError
        Unsorted, out-of-[0, 1], NaN or malformed control points, an empty
        list, an unknown colormap, a bad range or ``unit_distance <= 0``.

    Examples
    --------
    >>> tf = TransferFunction(colors=[(0.0, (0, 0, 1)), (1.0, (1, 0, 0))],
    ...                       opacity=[(0.0, 0.0), (1.0, 0.5)])
    >>> rgb, alpha = tf.evaluate([-1.0, 0.5, 2.0])
    >>> rgb.tolist()
    [[0.0, 0.0, 1.0], [0.5, 0.0, 0.5], [1.0, 0.0, 0.0]]
    >>> alpha.tolist()
    [0.0, 0.25, 0.5]
    >>> TransferFunction().opacity([0.0, 5.0, 10.0], opacity_range=(0, 10)).tolist()
    [0.0, 0.5, 1.0]
    """

    PRESETS = tuple(_PRESETS)
    __slots__ = ("_colormap", "_cmap_pos", "_cmap_rgb", "_colors", "_opacity",
                 "_range", "_opacity_range", "_unit_distance")

    def __init__(self, *, colormap="viridis", colors=None, opacity=None, range=None,
                 opacity_range=None, unit_distance=None):
        # The colormap is validated even when colors override it, so typos never hide.
        self._cmap_pos, self._cmap_rgb, self._colormap = _resolve_colormap(colormap)
        self._colors = None if colors is None else _parse_points(colors, "colors", rgb=True)
        self._opacity = None if opacity is None else _parse_points(opacity, "opacity", rgb=False)
        err = InvalidTransferFunctionError
        self._range = None if range is None else _parse_range(range, "range", err)
        self._opacity_range = (None if opacity_range is None
                               else _parse_range(opacity_range, "opacity_range", err))
        if unit_distance is not None:
            u = _real(unit_distance)
            if u is None or not (math.isfinite(u) and u > 0):
                raise err(f"unit_distance = {_fmt(unit_distance)}: must be a finite number > 0")
            unit_distance = u
        self._unit_distance = unit_distance

    @classmethod
    def preset(cls, name, **kw):
        """A named transfer function; keyword arguments override the preset's.

        Presets (:attr:`PRESETS`): "default" (viridis with the default ramp),
        "thermal" (inferno), "grayscale" (gray).

        Examples
        --------
        >>> TransferFunction.preset("thermal", unit_distance=0.1)
        TransferFunction(colormap='inferno', unit_distance=0.1)
        """
        if name not in _PRESETS:
            raise InvalidTransferFunctionError(
                f"preset = {name!r}: unknown preset; "
                f"choose one of {', '.join(map(repr, _PRESETS))}")
        return cls(**{**_PRESETS[name], **kw})

    @classmethod
    def from_paraview(cls, source, name=None, *, range=None, rescale=None, log=False, opacity=None,
                      unit_distance=None):
        """A transfer function from a ParaView colormap preset (the Color Map Editor's export).

        A ParaView preset file is a JSON list of objects (or one object) with ``"Name"``,
        ``"RGBPoints"`` ``[x, r, g, b, x, r, g, b, ...]`` and, optionally, the opacity
        ``"Points"`` ``[x, alpha, midpoint, sharpness, ...]``. Colours and opacities are
        interpolated linearly between the points (in RGB: ParaView's ``ColorSpace``,
        and the midpoint and sharpness of opacity points, are not used).

        Parameters
        ----------
        source : path-like, dict or list
            The preset file, or its parsed JSON.
        name : str, optional
            Which preset of a file that holds several (default: the first with
            ``RGBPoints``).
        range : (vmin, vmax), optional
            Where a rescaled preset lies, in data units (unused by a preset whose points
            are used as written). Without it a rescaled preset's colours lie over the
            field's range (as a colormap does); its opacity ``Points`` need `range`.
        rescale : bool, optional
            True: map the preset's span (its first to last ``RGBPoints`` x) linearly
            onto `range`; False: its x values are data values, used as written.
            None (default): rescale when the preset is normalized, i.e. its points span
            exactly [0, 1] or [-1, 1] (ParaView's built-in presets; a preset exported
            after applying it to data holds that data's values).
        log : bool
            For a field rendered as its log10 (``hybridvr render --scale log``): x values
            used as written are data values, placed at their log10 (they must be > 0).
            Rescaled presets are placed on `range`, which is then in log10 units.
        opacity : list of (value, alpha), optional
            Opacity control points in data units, instead of the preset's ``Points``
            (default: those, else the default ramp).
        unit_distance : float, optional
            As for the constructor.

        Raises
        ------
        ReadError
            A file that cannot be read or is not JSON.
        InvalidTransferFunctionError
            No ``RGBPoints`` (or no preset of that `name`), malformed or unsorted
            points, colours or opacities outside [0, 1], opacity ``Points`` of a
            rescaled preset without `range`.

        Examples
        --------
        >>> preset = {"Name": "Blue to Red", "RGBPoints": [0, 0, 0, 1, 1, 1, 0, 0],
        ...           "Points": [0, 0, 0.5, 0, 1, 0.8, 0.5, 0]}
        >>> tf = TransferFunction.from_paraview(preset, range=(10, 20))   # normalized: rescaled
        >>> tf.colors
        ((10.0, (0.0, 0.0, 1.0)), (20.0, (1.0, 0.0, 0.0)))
        >>> tf.opacity([15.0]).tolist()
        [0.4]
        >>> TransferFunction.from_paraview({"RGBPoints": [2, 0, 0, 1, 5, 1, 0, 0]}).colors   # data units
        ((2.0, (0.0, 0.0, 1.0)), (5.0, (1.0, 0.0, 0.0)))
        """
        preset, where = _paraview_preset(source, name)
        rgb = _paraview_quads(preset["RGBPoints"], where + "RGBPoints", "x, r, g, b")
        points = None
        if opacity is None and preset.get("Points") is not None:
            points = _paraview_quads(preset["Points"], where + "Points", "x, alpha, midpoint, sharpness")
        lo, hi = float(rgb[0, 0]), float(rgb[-1, 0])
        if rescale is not None and not isinstance(rescale, (bool, np.bool_)):
            raise InvalidParameterError(f"rescale = {rescale!r}, expected None, True or False")
        if range is not None:
            range = _parse_range(range, "range", InvalidTransferFunctionError)
            if rescale is not None and not rescale:
                raise InvalidParameterError(
                    f"{where}range = {_fmt(range)}: the preset's points are used as written (data units, "
                    f"from {_fmt(lo)} to {_fmt(hi)}); pass rescale=True to map them onto range")
        # _parse_points checks order and [0, 1] with the preset's own numbers in the messages.
        _parse_points([(x, tuple(c)) for x, *c in rgb.tolist()], where + "RGBPoints", rgb=True)
        if points is not None:
            _parse_points([(x, a) for x, a, _, _ in points.tolist()], where + "Points", rgb=False)
        if rescale is None:
            rescale = (lo, hi) in PARAVIEW_NORMALIZED_SPANS
        colors_x = rgb[:, 0]
        opacity_x = None if points is None else points[:, 0]
        kw = dict(opacity=opacity, unit_distance=unit_distance)
        if rescale:
            def normalized(x):
                return (x - lo) / (hi - lo) if hi > lo else np.full_like(x, 0.5)
            if range is None:
                if points is not None:
                    raise InvalidTransferFunctionError(
                        f"{where}has opacity Points on a normalized scale; pass range=(vmin, vmax) to place them "
                        "(or opacity=...)")
                import cmap

                label = preset.get("Name") if isinstance(preset.get("Name"), str) else "preset"
                stops = [(float(p), tuple(c)) for p, c in zip(normalized(colors_x), rgb[:, 1:].tolist())]
                return cls(colormap=cmap.Colormap(stops, name=f"paraview:{label}"), **kw)
            vmin, vmax = range
            colors_x = vmin + normalized(colors_x) * (vmax - vmin)
            if opacity_x is not None:
                opacity_x = vmin + normalized(opacity_x) * (vmax - vmin)
        elif log:
            colors_x = _log10_points(colors_x, where + "RGBPoints ")
            if opacity_x is not None:
                opacity_x = _log10_points(opacity_x, where + "Points ")
        colors = [(float(x), tuple(c)) for x, c in zip(colors_x, rgb[:, 1:].tolist())]
        if points is not None:
            kw["opacity"] = [(float(x), float(a)) for x, a in zip(opacity_x, points[:, 1])]
        return cls(colors=colors, **kw)

    # Read-only views of the constructor arguments (``opacity`` is the evaluating method).
    colormap = property(lambda self: self._colormap, doc="Colormap name (a list for an array).")
    colors = property(lambda self: self._points_list(self._colors), doc="Colour points or None.")
    opacity_points = property(lambda self: self._points_list(self._opacity), doc="Opacity points.")
    range = property(lambda self: self._range, doc="Colormap ``(vmin, vmax)`` or None.")
    opacity_range = property(lambda self: self._opacity_range, doc="Ramp ``(vmin, vmax)`` or None.")
    unit_distance = property(lambda self: self._unit_distance, doc="Unit distance or None.")

    @staticmethod
    def _points_list(points):
        if points is None:
            return None
        xs, ys = points
        return tuple((float(x), tuple(map(float, y)) if ys.ndim == 2 else float(y))
                     for x, y in zip(xs, ys))

    @staticmethod
    def _placement(own, given, name):
        if own is not None:
            return own
        if given is None:
            raise InvalidParameterError(
                f"{name} = None: the transfer function has no range of its own, "
                "so pass the field's global (min, max)")
        return _parse_range(given, name, InvalidParameterError)

    def _color_points(self, color_range):
        if self._colors is not None:
            return self._colors
        lo, hi = self._placement(self._range, color_range, "color_range")
        if lo == hi:
            return np.array([lo]), _interp([0.5], self._cmap_pos, self._cmap_rgb)
        return lo + self._cmap_pos * (hi - lo), self._cmap_rgb

    def _opacity_points(self, opacity_range):
        if self._opacity is not None:
            return self._opacity
        lo, hi = self._placement(self._opacity_range, opacity_range, "opacity_range")
        if lo == hi:
            return np.array([lo]), np.array([0.5])
        return np.array([lo, hi]), np.array([0.0, 1.0])

    def color(self, values, color_range=None):
        """Exact RGB at ``values``: shape ``values.shape + (3,)``, float64.

        ``color_range`` is the field's global (min, max); it is needed only
        when the function has neither ``colors`` nor its own ``range``.
        """
        values = np.asarray(values, dtype=np.float64)
        rgb = _interp(values, *self._color_points(color_range))
        rgb[np.isnan(values)] = 0.0
        return rgb

    def opacity(self, values, opacity_range=None):
        """Exact opacity at ``values``: shape ``values.shape``, float64, in [0, 1]."""
        values = np.asarray(values, dtype=np.float64)
        alpha = _interp(values, *self._opacity_points(opacity_range))
        return np.where(np.isnan(values), 0.0, alpha)

    def evaluate(self, values, color_range=None, opacity_range=None):
        """Exact ``(rgb, alpha)`` at ``values``; see :meth:`color` and :meth:`opacity`."""
        return self.color(values, color_range), self.opacity(values, opacity_range)

    def tables(self, color_range=None, opacity_range=None, *, size=4096):
        """Sample the function into look-up tables for the renderer.

        Parameters
        ----------
        color_range, opacity_range : (min, max), optional
            The field's global range; used where the function has neither
            control points nor a range of its own.
        size : int, default 4096
            Entries per table, at least 2.

        Returns
        -------
        TransferTables
            Each domain is the span of the explicit control points if given,
            else the range (the function's own, else the argument).  A
            degenerate domain ``(c, c)`` is widened to ``(c - 0.5, c + 0.5)``;
            the table is then constant unless the control points hold a step at c.

        Examples
        --------
        >>> t = TransferFunction().tables((0.0, 2.0), (0.0, 1.0), size=3)
        >>> t.opacity_domain, t.opacity_table.tolist()
        ((0.0, 1.0), [0.0, 0.5, 1.0])
        >>> t.color_table.shape, t.color_table.dtype
        ((3, 3), dtype('float32'))
        """
        if not isinstance(size, numbers.Integral) or isinstance(size, bool) or size < 2:
            raise InvalidParameterError(f"size = {_fmt(size)}: must be an integer >= 2")
        n = int(size)
        cx, crgb = self._color_points(color_range)
        ox, oa = self._opacity_points(opacity_range)
        cdom = ((float(cx[0]), float(cx[-1])) if self._colors is not None
                else self._placement(self._range, color_range, "color_range"))
        odom = ((float(ox[0]), float(ox[-1])) if self._opacity is not None
                else self._placement(self._opacity_range, opacity_range, "opacity_range"))
        cdom, odom = _widen(*cdom), _widen(*odom)
        ctab = _interp(np.linspace(*cdom, n), cx, crgb).astype(np.float32)
        otab = _interp(np.linspace(*odom, n), ox, oa).astype(np.float32)
        ctab.flags.writeable = otab.flags.writeable = False
        return TransferTables(ctab, cdom, otab, odom)

    def to_dict(self):
        """A JSON-friendly description; ``TransferFunction(**d)`` rebuilds the function.

        A ``cmap.Colormap`` is stored by its name, so only catalog colormaps round-trip.

        Examples
        --------
        >>> TransferFunction(opacity=[(0, 0), (1, 0.2)]).to_dict()["opacity"]
        [[0.0, 0.0], [1.0, 0.2]]
        """
        def listed(points):
            pts = self._points_list(points)
            if pts is None:
                return None
            return [[x, list(y) if isinstance(y, tuple) else y] for x, y in pts]
        return {
            "colormap": self._colormap,
            "colors": listed(self._colors),
            "opacity": listed(self._opacity),
            "range": None if self._range is None else list(self._range),
            "opacity_range": None if self._opacity_range is None else list(self._opacity_range),
            "unit_distance": self._unit_distance,
        }

    def __repr__(self):
        def short(key, v):
            if key in ("colors", "opacity") and len(v) > 4:
                return f"<{len(v)} points from {v[0][0]!r} to {v[-1][0]!r}>"
            return repr(v) if key == "unit_distance" else _fmt(v)
        d = self.to_dict()
        cm = d.pop("colormap")
        parts = [f"colormap={cm!r}" if isinstance(cm, str) else f"colormap=<{len(cm)} colours>"]
        parts += [f"{k}={short(k, v)}" for k, v in d.items() if v is not None]
        return f"TransferFunction({', '.join(parts)})"


def _span(lo, hi):
    return f"{lo:.6g} .. {hi:.6g}"


def misses_the_data(tf, color_range, opacity_range=None, *, field="the field", opacity_field=None):
    """Why `tf` is likely to miss the data, as one message per problem (empty: it does not).

    The problems: the colour range (the function's own ``range``, or its colour points)
    lies wholly outside the field's range `color_range`; the opacity points lie wholly
    on one side of the opacity field's range; the opacity is 0 over all of that range
    (an empty picture) or 1 over all of it (only the outer surface shows).
    :func:`hybridvr.render` warns with these (:class:`~hybridvr.errors.TransferFunctionWarning`).

    Parameters
    ----------
    tf : TransferFunction
    color_range : (float, float)
        The colour field's (min, max) over the whole data set.
    opacity_range : (float, float), optional
        The opacity field's (min, max); default `color_range`.
    field, opacity_field : str
        Names of the fields, for the messages (`opacity_field` defaults to `field`).

    Examples
    --------
    >>> tf = TransferFunction(range=(100, 200), opacity=[(0.0, 0.0), (0.5, 0.0)])
    >>> for message in misses_the_data(tf, (0.0, 1.0), field="T"):
    ...     print(message)
    the colour range 100 .. 200 misses field 'T' (range 0 .. 1): every sample gets the colour of its low end
    the opacity is 0 over all of field 'T' (range 0 .. 1): nothing will show
    """
    opacity_range = color_range if opacity_range is None else opacity_range
    opacity_field = field if opacity_field is None else opacity_field
    lo, hi = map(float, color_range)
    olo, ohi = map(float, opacity_range)
    messages = []
    if tf._colors is not None or tf._range is not None:
        xs = tf._color_points(color_range)[0]
        a, b = float(xs[0]), float(xs[-1])
        if b < lo or a > hi:
            end = "high" if b < lo else "low"
            messages.append(f"the colour range {_span(a, b)} misses field {field!r} (range {_span(lo, hi)}): "
                            f"every sample gets the colour of its {end} end")
    where = f"field {opacity_field!r} (range {_span(olo, ohi)})"
    xs, _ = tf._opacity_points(opacity_range)
    inside = xs[(xs > olo) & (xs < ohi)]
    alpha = tf.opacity(np.concatenate([[olo], inside, [ohi]]), opacity_range)
    if tf._opacity is not None and (xs[-1] < olo or xs[0] > ohi):
        messages.append(f"the opacity points {_span(xs[0], xs[-1])} miss {where}: the opacity is "
                        f"{alpha[0]:.6g} everywhere")
    elif alpha.max() == 0.0:
        messages.append(f"the opacity is 0 over all of {where}: nothing will show")
    elif alpha.min() == 1.0:
        messages.append(f"the opacity is 1 over all of {where}: only the outer surface of the data will show")
    return messages
