"""Volumes in bare arrays: ``.npy`` (NumPy) and ``.raw`` / ``.bin`` (headerless binary),
as uniform :class:`~hybridvr.RectilinearGrid` s with one node field.

Both are memory-mapped (:func:`numpy.load` with ``mmap_mode="r"``, :class:`numpy.memmap`):
the grid's field is a view of the file, so a block of it (``grid.block(lo, hi)``) reads
only its own pages. (Fields that are not float32/float64 are converted to float64 by
:class:`~hybridvr.RectilinearGrid`, which reads the whole array.)

Axis order
    ``order="xyz"``: ``array[i, j, k]`` is the node at (x_i, y_j, z_k);
    ``order="zyx"``: ``array[k, j, i]`` is, i.e. x varies fastest in a C-order file.
    The default is ``"xyz"`` for ``.npy`` (like :class:`~hybridvr.RectilinearGrid`
    and ``numpy.meshgrid(..., indexing="ij")``) and ``"zyx"`` for ``.raw`` (x fastest on
    disk, as VTK, ParaView's raw reader and most image stacks write volumes).
A 4-D array has a trailing vector axis (k <= 16 components).

The field is named after the file's stem (``density.raw`` -> ``"density"``) unless
``field=`` names it. ``spacing`` and ``origin`` are (x, y, z) whatever the order;
defaults 1 and 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InvalidParameterError, ReadError
from ..rectilinear import ORDERS, RectilinearGrid
from . import _common
from ._content import mismatch

__all__ = ["read_npy", "read_raw", "MAX_COMPONENTS"]

#: Largest trailing axis read as a vector's components (4-D arrays).
MAX_COMPONENTS = 16

_NPY_MAGIC = b"\x93NUMPY"


def _field_name(path, field):
    if field is None:
        return Path(path).stem or "values"
    if not isinstance(field, str) or not field:
        raise InvalidParameterError(f"field = {field!r}, expected the name (str) to give the array's field")
    return field


def _order(order, default):
    order = default if order is None else order
    if order not in ORDERS:
        raise InvalidParameterError(f"order = {order!r}, expected one of {', '.join(map(repr, ORDERS))}")
    return order


def _node_dims(path, shape, order):
    """(nx, ny, nz) of an array of `shape` in `order`; ReadError unless it is a grid."""
    if len(shape) not in (3, 4) or (len(shape) == 4 and not 1 <= shape[3] <= MAX_COMPONENTS):
        raise ReadError(f"{path}: array of shape {tuple(shape)} is not a volume; expected 3-D (a scalar per node) "
                        f"or 4-D with a last axis of 1..{MAX_COMPONENTS} components (a point list is shape (N, 3): "
                        "save it as .csv or .h5 instead)")
    dims = tuple(int(d) for d in shape[:3])
    if min(dims) < 2:
        raise ReadError(f"{path}: array of shape {tuple(shape)} has an axis of {min(dims)} node(s); a volume needs "
                        "at least 2 nodes per axis")
    return dims if order == "xyz" else dims[::-1]


def _grid(path, array, name, order, spacing, origin, notes):
    dims = _node_dims(path, array.shape, order)
    spacing = (1.0, 1.0, 1.0) if spacing is None else spacing
    origin = (0.0, 0.0, 0.0) if origin is None else origin
    grid = RectilinearGrid.uniform(np.array(dims), origin=origin, spacing=spacing, point_data={name: array},
                                   order=order)
    return _common.attach(grid, notes)


def read_npy(path, *, field=None, order=None, spacing=None, origin=None, dims=None, dtype=None):
    """Read a 3-D (or 4-D, vector) ``.npy`` array as a uniform grid, memory-mapped.

    Parameters
    ----------
    path : path-like
    field : str, optional
        The field's name (default: the file's stem).
    order : {'xyz', 'zyx'}, optional
        Axis order of the array (default ``'xyz'``).
    spacing, origin : 3 floats, optional
        Node spacing (default 1) and first node (default 0), in x, y, z.
    dims, dtype : optional
        If given, checked against the file: (nx, ny, nz) and the stored dtype.

    Returns
    -------
    RectilinearGrid
        Its field is a read-only view of the file.

    Raises
    ------
    ReadError
        Naming the file: not an .npy file, cut short, not a volume (e.g. an (N, 3)
        point list), or `dims` / `dtype` that disagree with it.

    Examples
    --------
    >>> import numpy as np, os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "rho.npy")
    >>> np.save(path, np.arange(24.0).reshape(2, 3, 4))
    >>> grid = read_npy(path, spacing=(0.5, 0.5, 0.5))
    >>> grid.dims, grid.bounds, list(grid.point_data)
    ((2, 3, 4), (0.0, 0.5, 0.0, 1.0, 0.0, 1.5), ['rho'])
    """
    path = Path(path)
    head = _common.head(path, 4096)
    if not head.startswith(_NPY_MAGIC):
        raise mismatch(path, head, f"an .npy file (the NumPy magic {_NPY_MAGIC!r})", reading="npy")
    try:
        array = np.load(path, mmap_mode="r", allow_pickle=False)
    except Exception as exc:  # numpy's header parser raises many kinds on a damaged header (TokenError, ...)
        raise ReadError(f"{path}: not a readable .npy file ({type(exc).__name__}: {exc})") from None
    if array.dtype.kind not in "biuf":
        raise ReadError(f"{path}: dtype {array.dtype}, expected a real numeric array")
    order = _order(order, "xyz")
    if dtype is not None and np.dtype(dtype) != array.dtype:
        raise ReadError(f"{path}: stores dtype {array.dtype}, but dtype={np.dtype(dtype)} was given")
    nodes = _node_dims(path, array.shape, order)
    if dims is not None:
        held = nodes + tuple(array.shape[3:])
        if tuple(dims) not in (nodes, held):
            raise ReadError(f"{path}: holds {held} (x, y, z nodes{', components' * (len(held) > 3)}) for "
                            f"order={order!r}, but dims={tuple(dims)} was given")
    notes = [] if array.dtype.kind == "f" else [f"{array.dtype} values are converted to float64 in memory"]
    return _grid(path, array, _field_name(path, field), order, spacing, origin, notes)


def _raw_dims(dims):
    if dims is None:
        raise InvalidParameterError("dims = None: a .raw file has no header; give dims=(nx, ny, nz) "
                                    "(or (nx, ny, nz, k) for k components)")
    try:
        dims = tuple(dims)
    except TypeError:
        raise InvalidParameterError(f"dims = {dims!r}, expected (nx, ny, nz) or (nx, ny, nz, k)") from None
    if len(dims) not in (3, 4) or not all(isinstance(d, (int, np.integer)) and not isinstance(d, bool) for d in dims) \
            or min(dims[:3]) < 2 or (len(dims) == 4 and not 1 <= dims[3] <= MAX_COMPONENTS):
        raise InvalidParameterError(f"dims = {dims!r}, expected 3 integers >= 2 (nodes along x, y, z) and "
                                    f"optionally a 4th, 1..{MAX_COMPONENTS} components")
    return tuple(int(d) for d in dims)


def read_raw(path, *, dims=None, dtype=None, field=None, order=None, spacing=None, origin=None):
    """Read a headerless binary volume as a uniform grid, memory-mapped.

    Parameters
    ----------
    path : path-like
    dims : (nx, ny, nz) or (nx, ny, nz, k) ints
        Nodes along x, y, z (always in that order, whatever `order`), and k
        interleaved components for a vector field. Required.
    dtype : numpy dtype or str
        Of each value, e.g. ``"<f4"``, ``"uint16"`` or ``">f8"`` (big-endian). Required.
    field : str, optional
        The field's name (default: the file's stem).
    order : {'zyx', 'xyz'}, optional
        Default ``'zyx'``: x varies fastest in the file.
    spacing, origin : 3 floats, optional
        Node spacing (default 1) and first node (default 0), in x, y, z.

    Returns
    -------
    RectilinearGrid

    Raises
    ------
    InvalidParameterError
        If `dims` or `dtype` is missing or malformed.
    ReadError
        If the file's size is not nx ny nz k x itemsize bytes (naming both).

    Examples
    --------
    >>> import numpy as np, os, tempfile
    >>> path = os.path.join(tempfile.mkdtemp(), "ct.raw")
    >>> np.arange(24, dtype="<u2").tofile(path)          # x fastest: 4 x 3 x 2 nodes
    >>> grid = read_raw(path, dims=(4, 3, 2), dtype="<u2")
    >>> grid.dims, grid.point_data["ct"][1, 0, 0], grid.point_data["ct"][0, 0, 1]
    ((4, 3, 2), np.float64(1.0), np.float64(12.0))
    """
    path = Path(path)
    dims = _raw_dims(dims)
    if dtype is None:
        raise InvalidParameterError("dtype = None: a .raw file has no header; give dtype= (e.g. '<f4', 'uint8')")
    try:
        dtype = np.dtype(dtype)
    except TypeError:
        raise InvalidParameterError(f"dtype = {dtype!r}, expected a numpy dtype such as '<f4' or 'uint8'") from None
    if dtype.kind not in "biuf":
        raise InvalidParameterError(f"dtype = {dtype}, expected a real numeric dtype")
    order = _order(order, "zyx")
    if not path.is_file():
        raise ReadError(f"{path}: no such file")
    if _common.is_gzip(path):
        raise ReadError(f"{path}: compressed raw volumes are not supported (they cannot be memory-mapped); "
                        "decompress the file first")
    components = dims[3:]
    expected = int(np.prod(dims)) * dtype.itemsize
    size = path.stat().st_size
    if size != expected:
        raise ReadError(f"{path}: {size} bytes, expected {' x '.join(map(str, dims))} x {dtype.itemsize} = {expected} "
                        f"bytes for dims={dims} dtype={dtype}")
    shape = (dims[:3] if order == "xyz" else dims[:3][::-1]) + components
    array = np.memmap(path, dtype=dtype, mode="r", shape=shape)
    notes = [] if dtype.kind == "f" else [f"{dtype} values are converted to float64 in memory"]
    return _grid(path, array, _field_name(path, field), order, spacing, origin, notes)
