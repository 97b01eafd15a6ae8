"""Checks at the public boundary, each raising a hybridvr.errors exception whose
message names the argument or array, the first bad index and its value."""

from __future__ import annotations

import numpy as np

from .errors import InvalidMeshError, InvalidParameterError


def _first_bad(mask):
    """Index (tuple for n-d) of the first True in mask."""
    flat = int(np.flatnonzero(mask.ravel())[0])
    index = np.unravel_index(flat, mask.shape)
    return index[0] if len(index) == 1 else tuple(int(i) for i in index)


def _fmt_index(index):
    return str(index) if not isinstance(index, tuple) else ", ".join(str(i) for i in index)


def check_all(ok, array, name, complaint, value=float):
    """Raises InvalidMeshError at the first entry of `array` where `ok` is False:
    "name[index] = entry, complaint" (the error's value: value(entry))."""
    if not ok.all():
        index = _first_bad(~ok)
        raise InvalidMeshError(f"{name}[{_fmt_index(index)}] = {array[index]}, {complaint}",
                               array=name, index=index, value=value(array[index]))


def finite_points(array, name="points"):
    """Raises InvalidMeshError at the first coordinate of `array` that is not finite."""
    check_all(np.isfinite(array), array, name, "expected a finite coordinate")


def real_array(value, name, *, error=InvalidMeshError):
    """`value` as a numeric numpy array (no copy when it already is one)."""
    try:
        array = np.asarray(value)
    except Exception as exc:  # ragged lists and the like
        raise error(f"{name}: cannot be read as a numeric array ({exc})") from None
    if array.dtype == object or not (np.issubdtype(array.dtype, np.number) or array.dtype == bool):
        raise error(f"{name}: dtype {array.dtype} is not numeric")
    if np.issubdtype(array.dtype, np.complexfloating):
        raise error(f"{name}: dtype {array.dtype} is complex; expected real numbers")
    return array


def points_array(value, name="points"):
    """(N, 3) float64 coordinates, all finite."""
    array = real_array(value, name)
    if array.ndim != 2 or array.shape[1] != 3:
        raise InvalidMeshError(f"{name}: shape {array.shape}, expected (N, 3)", array=name, value=array.shape)
    if array.shape[0] == 0:
        raise InvalidMeshError(f"{name}: no points", array=name)
    array = np.ascontiguousarray(array, dtype=np.float64)
    finite_points(array, name)
    return array


def index_array(value, name, *, num_points, width=None):
    """Integer node indices as int64, each in [0, num_points)."""
    array = real_array(value, name)
    if not np.issubdtype(array.dtype, np.integer):
        if array.size and np.issubdtype(array.dtype, np.floating) and np.all(np.isfinite(array)) \
                and np.all(array == np.round(array)):
            array = array.astype(np.int64)
        else:
            raise InvalidMeshError(f"{name}: dtype {array.dtype}, expected integer node indices", array=name)
    if width is not None and (array.ndim != 2 or array.shape[1] != width):
        raise InvalidMeshError(f"{name}: shape {array.shape}, expected (M, {width})", array=name, value=array.shape)
    array = np.ascontiguousarray(array, dtype=np.int64)
    check_all((array >= 0) & (array < num_points), array, name, f"but there are only {num_points} points", int)
    return array


def field_array(value, name, *, length, what):
    """A field of `length` values (scalars, or (length, k) vectors) as float32/float64."""
    array = real_array(value, name)
    if array.ndim not in (1, 2) or array.shape[0] != length:
        raise InvalidMeshError(
            f"{name}: shape {array.shape}, expected ({length},) or ({length}, k): one value per {what}",
            array=name, value=array.shape)
    if not np.issubdtype(array.dtype, np.floating):
        array = array.astype(np.float64)
    return array


def int_in_range(value, name, lo, hi):
    """An integer parameter in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InvalidParameterError(f"{name} = {value!r}, expected an integer")
    if not lo <= value <= hi:
        raise InvalidParameterError(f"{name} = {value}, expected {lo} <= {name} <= {hi}")
    return int(value)


def choice(value, name, options):
    """One of a fixed set of strings."""
    if value not in options:
        raise InvalidParameterError(f"{name} = {value!r}, expected one of {', '.join(map(repr, options))}")
    return value


def color3(value, name):
    """An RGB triple in [0, 1]."""
    array = np.asarray(value, dtype=np.float64) if value is not None else None
    if array is None or array.shape != (3,) or not np.all(np.isfinite(array)) or array.min() < 0 or array.max() > 1:
        raise InvalidParameterError(f"{name} = {value!r}, expected (r, g, b) with each in [0, 1]")
    return array
