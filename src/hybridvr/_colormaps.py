"""Where a transfer function's colours come from: a colormap (a name known to cmap, a
``cmap.Colormap`` or an array of RGB(A) rows) or a ParaView preset file, as control
points for :class:`hybridvr.TransferFunction`; and the value formatting of its messages.
"""

from __future__ import annotations

import difflib
import json
import numbers
import os

import numpy as np

from hybridvr.errors import InvalidTransferFunctionError, ReadError


def _fmt(x):
    """Format a user value for an error message without numpy's ``np.float64(...)`` noise."""
    if isinstance(x, (str, bytes)):
        return repr(x)
    if isinstance(x, numbers.Integral):
        return str(int(x))
    if isinstance(x, numbers.Real):
        return repr(float(x))
    try:
        items = list(x)
    except TypeError:
        return repr(x)
    return "(" + ", ".join(_fmt(i) for i in items) + ")"


def _real(x):
    """``float(x)`` for a real scalar, None for anything else (strings included)."""
    ok = isinstance(x, numbers.Real) and not isinstance(x, bool)
    return float(x) if ok else None


def _resolve_colormap(colormap):
    """Return the colormap as normalized control points ``(pos (k,), rgb (k, 3))`` and a label."""
    import cmap  # deferred: importing cmap costs ~0.2 s and only TF construction needs it

    if isinstance(colormap, str):
        try:
            cm = cmap.Colormap(colormap)
        except (ValueError, KeyError, TypeError):
            names = sorted(cmap.Colormap.catalog().short_keys())
            close = difflib.get_close_matches(colormap, names, n=3)
            hint = f"did you mean {', '.join(map(repr, close))}? " if close else ""
            raise InvalidTransferFunctionError(
                f"colormap = {colormap!r}: unknown colormap name; {hint}valid names include "
                "'viridis', 'inferno', 'coolwarm', 'gray', 'turbo' (any name known to cmap)"
            ) from None
        label = colormap
    elif isinstance(colormap, cmap.Colormap):
        cm, label = colormap, colormap.name
    else:
        try:
            arr = np.array(colormap, dtype=np.float64)
        except (TypeError, ValueError):
            arr = np.empty((0, 0))
        if arr.ndim != 2 or arr.shape[1] not in (3, 4) or arr.shape[0] == 0:
            given = _fmt(colormap) if arr.ndim <= 1 else f"<array of shape {arr.shape}>"
            raise InvalidTransferFunctionError(
                f"colormap = {given}: expected a cmap name, a cmap.Colormap "
                "or an (n, 3)/(n, 4) array of RGB(A) in [0, 1]")
        bad = np.isnan(arr) | (arr < 0) | (arr > 1)
        if bad.any():
            i = int(np.argmax(bad.any(axis=1)))
            raise InvalidTransferFunctionError(
                f"colormap[{i}] = {_fmt(arr[i])}: colour components must be in [0, 1], not NaN")
        n = arr.shape[0]
        return np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(1), arr[:, :3].copy(), arr.tolist()
    colors = np.asarray(cm.color_stops.color_array, dtype=np.float64)[:, :3]
    if cm.interpolation == "nearest":
        # cmap (like matplotlib) gives colour i to the bin [i/n, (i+1)/n): build those steps.
        n = len(colors)
        edges = np.arange(n + 1) / n
        pos = np.column_stack([edges[:-1], edges[1:]]).ravel()
        return pos, np.repeat(colors, 2, axis=0), label
    pos = np.asarray(cm.color_stops.stops, dtype=np.float64)
    order = np.argsort(pos, kind="stable")
    return pos[order], colors[order], label


#: Spans of the control points that mark a ParaView preset as normalized (its built-in
#: presets use these; ParaView rescales a preset onto the data range when applying it).
PARAVIEW_NORMALIZED_SPANS = ((0.0, 1.0), (-1.0, 1.0))


def _paraview_quads(values, where, what):
    """A ParaView flat list ``[x0, a0, b0, c0, x1, ...]`` as an (n, 4) float64 array."""
    if isinstance(values, (str, bytes, dict)) or not isinstance(values, (list, tuple)):
        raise InvalidTransferFunctionError(f"{where}: expected a flat list of numbers ({what}), "
                                           f"got {type(values).__name__}")
    bad = [i for i, v in enumerate(values) if _real(v) is None]
    if bad:
        raise InvalidTransferFunctionError(f"{where}[{bad[0]}] = {_fmt(values[bad[0]])}: expected a number")
    if len(values) == 0 or len(values) % 4:
        raise InvalidTransferFunctionError(f"{where}: {len(values)} numbers, expected a non-empty list of "
                                           f"{what} quadruples (a multiple of 4)")
    quads = np.asarray(values, dtype=np.float64).reshape(-1, 4)
    finite = np.isfinite(quads).all(axis=1)
    if not finite.all():
        i = int(np.flatnonzero(~finite)[0])
        raise InvalidTransferFunctionError(f"{where}: point {i} = {_fmt(quads[i])}: expected finite numbers")
    return quads


def _paraview_preset(source, name):
    """The chosen preset dict of a ParaView preset file / JSON value, and a label for messages."""
    if isinstance(source, (str, os.PathLike)):
        label = os.fspath(source)
        try:
            with open(label, encoding="utf-8") as f:
                text = f.read()
        except (OSError, UnicodeDecodeError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
            raise ReadError(f"{label}: cannot read the ParaView preset ({reason})") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ReadError(f"{label}: not a ParaView preset JSON file ({exc})") from None
    else:
        label, data = "preset", source
    presets = data if isinstance(data, list) else [data]
    if not presets or not all(isinstance(p, dict) for p in presets):
        raise InvalidTransferFunctionError(
            f"{label}: expected a ParaView preset, a JSON object (or a list of them) with 'RGBPoints'")
    names = [p.get("Name") for p in presets]
    if name is not None:
        chosen = [p for p in presets if p.get("Name") == name]
        if not chosen:
            shown = ", ".join(repr(n) for n in names if n is not None) or "no named presets"
            raise InvalidTransferFunctionError(f"{label}: no preset named {name!r}; it has {shown}")
        preset = chosen[0]
    else:
        with_points = [p for p in presets if "RGBPoints" in p]
        preset = with_points[0] if with_points else presets[0]
    if "RGBPoints" not in preset:
        kind = " (a categorical preset with IndexedColors, which is not supported)" \
            if "IndexedColors" in preset else ""
        what = f"preset {preset['Name']!r}" if isinstance(preset.get("Name"), str) else "the preset"
        raise InvalidTransferFunctionError(
            f"{label}: {what} has no 'RGBPoints' [x, r, g, b, ...]{kind}; export the colormap from "
            "ParaView's Color Map Editor")
    where = f"{label}: {'preset ' + repr(preset['Name']) + ' ' if isinstance(preset.get('Name'), str) else ''}"
    return preset, where
