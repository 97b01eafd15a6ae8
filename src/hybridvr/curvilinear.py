"""Curvilinear (structured, body-fitted) grids: :class:`CurvilinearGrid`.

Node (i, j, k) of an ``ni x nj x nk`` grid sits at ``points[i, j, k]``; cell (i, j, k)
is the hexahedron between nodes (i..i+1, j..j+1, k..k+1). Nodes and cells are numbered
in C order (i slowest, k fastest), and fields are stored flat in that order.

The renderer samples a curvilinear grid through the same hexahedron code as an
unstructured mesh (:meth:`CurvilinearGrid.to_unstructured`). Real grids are often
left-handed (the (i, j, k) ordering has a negative Jacobian, so every cell is inverted)
and collapse a face of nodes onto an axis (bodies of revolution); both are handled by
the hexahedron code, which neither assumes a positive orientation nor a non-degenerate
cell.
"""

from __future__ import annotations

import numbers

import numpy as np

from . import _validate
from .errors import InvalidMeshError
from .mesh import UnstructuredMesh, select_field

__all__ = ["CurvilinearGrid"]

#: VTK_HEXAHEDRON corners as (di, dj, dk) offsets from a cell's first node.
HEX_CORNERS = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
                        (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)], dtype=np.int64)


def _grid_points(value):
    array = _validate.real_array(value, "points")
    if array.ndim != 4 or array.shape[3] != 3 or min(array.shape[:3]) < 2:
        raise InvalidMeshError(f"points: shape {array.shape}, expected (ni, nj, nk, 3) with ni, nj, nk >= 2",
                               array="points", value=array.shape)
    array = np.ascontiguousarray(array, dtype=np.float64)
    _validate.finite_points(array)
    return array


def _flat_field(values, name, dims, what):
    """A field given on the grid (dims[, k]) or flat (prod(dims)[, k]) as (M,) / (M, k)."""
    array = _validate.real_array(values, name)
    count = int(np.prod(dims))
    if array.ndim in (3, 4) and array.shape[:3] == tuple(dims):
        array = array.reshape((count,) + array.shape[3:])
    elif not (array.ndim in (1, 2) and array.shape[0] == count):
        grid = ", ".join(map(str, dims))
        raise InvalidMeshError(
            f"{name}: shape {array.shape}, expected ({grid}) or ({grid}, k), or flat ({count},) or ({count}, k): "
            f"one value per {what}", array=name, value=array.shape)
    return _validate.field_array(array, name, length=count, what=what)


class CurvilinearGrid:
    """A structured grid of hexahedral cells with arbitrary node positions.

    Parameters
    ----------
    points : (ni, nj, nk, 3) float ndarray
        Node coordinates, finite, with ni, nj, nk >= 2.
    point_data : dict of str to ndarray, optional
        Node fields shaped (ni, nj, nk) or (ni, nj, nk, k), or flat in C order:
        (ni*nj*nk,) or (ni*nj*nk, k).
    cell_data : dict of str to ndarray, optional
        Cell fields shaped (ni-1, nj-1, nk-1)[, k] or flat in C order.

    Raises
    ------
    InvalidMeshError
        Naming the array, the expected and the given shape, or the first non-finite
        coordinate's index and value.

    Notes
    -----
    Left-handed grids (every cell inverted) and cells collapsed onto an axis are
    valid input; collapsed cells render as the wedges or pyramids they are.

    Examples
    --------
    >>> import numpy as np, hybridvr.curvilinear as hc
    >>> ijk = np.stack(np.meshgrid(*[np.arange(3.0)] * 3, indexing="ij"), axis=-1)
    >>> grid = hc.CurvilinearGrid(ijk * 0.5, point_data={"f": ijk[..., 0]})
    >>> grid.dims, grid.num_cells, grid.bounds
    ((3, 3, 3), 8, (0.0, 1.0, 0.0, 1.0, 0.0, 1.0))
    >>> grid.point_data["f"].shape
    (27,)
    """

    def __init__(self, points, point_data=None, cell_data=None):
        self._points = _grid_points(points)
        cell_dims = tuple(d - 1 for d in self.dims)
        self._point_data, self._cell_data = {}, {}
        for kind, data, dims, store in (("point", point_data, self.dims, self._point_data),
                                        ("cell", cell_data, cell_dims, self._cell_data)):
            if data is not None and not isinstance(data, dict):
                raise InvalidMeshError(f"{kind}_data: expected a dict of name -> array, got {type(data).__name__}",
                                       array=f"{kind}_data")
            for name, values in (data or {}).items():
                store[str(name)] = _flat_field(values, f"{kind}_data[{name!r}]", dims, kind)

    @property
    def points(self):
        """(ni, nj, nk, 3) float64 C-contiguous node coordinates."""
        return self._points

    @property
    def dims(self):
        """(ni, nj, nk): nodes along each axis."""
        return tuple(int(d) for d in self._points.shape[:3])

    @property
    def point_data(self):
        """dict of str to (ni*nj*nk,) or (ni*nj*nk, k) ndarray, C order."""
        return self._point_data

    @property
    def cell_data(self):
        """dict of str to ((ni-1)*(nj-1)*(nk-1),) or (..., k) ndarray, C order."""
        return self._cell_data

    @property
    def num_points(self):
        ni, nj, nk = self.dims
        return ni * nj * nk

    @property
    def num_cells(self):
        ni, nj, nk = self.dims
        return (ni - 1) * (nj - 1) * (nk - 1)

    @property
    def bounds(self):
        """(xmin, xmax, ymin, ymax, zmin, zmax) of the points."""
        flat = self._points.reshape(-1, 3)
        lo, hi = flat.min(axis=0), flat.max(axis=0)
        return tuple(float(v) for pair in zip(lo, hi) for v in pair)

    def field(self, spec=None):
        """The :class:`~hybridvr.mesh.SelectedField` named by `spec` (see :func:`~hybridvr.mesh.select_field`)."""
        return select_field(self._point_data, self._cell_data, spec)

    def hexahedra(self):
        """(num_cells, 8) int64 node indices of the cells, VTK_HEXAHEDRON order.

        Cell (i, j, k) in C order has nodes (i,j,k), (i+1,j,k), (i+1,j+1,k), (i,j+1,k),
        then the same four with k+1; node (i, j, k) has index ``(i * nj + j) * nk + k``.

        Examples
        --------
        >>> import numpy as np, hybridvr.curvilinear as hc
        >>> grid = hc.CurvilinearGrid(np.zeros((2, 2, 2, 3)))
        >>> grid.hexahedra().tolist()
        [[0, 4, 6, 2, 1, 5, 7, 3]]
        """
        ni, nj, nk = self.dims
        first = np.arange(self.num_points, dtype=np.int64).reshape(ni, nj, nk)[:-1, :-1, :-1].ravel()
        return first[:, None] + (HEX_CORNERS @ np.array([nj * nk, nk, 1], dtype=np.int64))[None, :]

    def to_unstructured(self):
        """The grid as an :class:`~hybridvr.UnstructuredMesh` of VTK hexahedra (type 12).

        Points flattened in C order, cells in C order (see :meth:`hexahedra`), fields
        carried unchanged. This is how the renderer samples curvilinear grids.

        Examples
        --------
        >>> import numpy as np, hybridvr.curvilinear as hc
        >>> ijk = np.stack(np.meshgrid(*[np.arange(3.0)] * 3, indexing="ij"), axis=-1)
        >>> mesh = hc.CurvilinearGrid(ijk, cell_data={"c": np.arange(8.0)}).to_unstructured()
        >>> mesh.num_cells, set(mesh.cell_types.tolist()), float(mesh.cell_data["c"][-1])
        (8, {12}, 7.0)
        """
        return UnstructuredMesh(self._points.reshape(-1, 3), {"hexahedron": self.hexahedra()},
                                point_data=self._point_data, cell_data=self._cell_data)

    def split(self, n):
        """`n` pieces with about equal cell counts, in the grid's own (C) cell order.

        With ``n <= ni - 1`` the pieces are slabs along axis 0: piece p holds cell
        layers ``i = bounds[p]:bounds[p + 1]`` with ``bounds = np.linspace(0, ni - 1,
        n + 1).astype(int)`` (a contiguous range of cells) and is a CurvilinearGrid
        whose points include the node layer it shares with the next piece (the ghost
        layer), so that the pieces join seamlessly. With more pieces than cell layers,
        the pieces are ``self.to_unstructured().split(n)`` (UnstructuredMesh pieces).
        Either way the pieces' cells, concatenated, are the grid's cells in order.

        Raises
        ------
        InvalidMeshError
            Unless `n` is an integer with ``1 <= n <= num_cells``.

        Examples
        --------
        >>> import numpy as np, hybridvr.curvilinear as hc
        >>> grid = hc.CurvilinearGrid(np.random.default_rng(0).normal(size=(3, 3, 2, 3)))
        >>> [p.dims for p in grid.split(2)]
        [(2, 3, 2), (2, 3, 2)]
        >>> [type(p).__name__ for p in grid.split(3)]
        ['UnstructuredMesh', 'UnstructuredMesh', 'UnstructuredMesh']
        """
        if isinstance(n, bool) or not isinstance(n, numbers.Integral) or not 1 <= n <= self.num_cells:
            raise InvalidMeshError(f"split: n = {n!r}, expected an integer with 1 <= n <= {self.num_cells} "
                                   "(the number of cells)")
        n = int(n)
        ni, nj, nk = self.dims
        if n > ni - 1:
            return self.to_unstructured().split(n)
        layer_points, layer_cells = nj * nk, (nj - 1) * (nk - 1)
        bounds = np.linspace(0, ni - 1, n + 1).astype(np.int64)
        pieces = []
        for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist()):  # one slab per piece
            piece = CurvilinearGrid.__new__(CurvilinearGrid)
            piece._points = self._points[a:b + 1]
            piece._point_data = {k: v[a * layer_points:(b + 1) * layer_points] for k, v in self._point_data.items()}
            piece._cell_data = {k: v[a * layer_cells:b * layer_cells] for k, v in self._cell_data.items()}
            pieces.append(piece)
        return pieces

    def __repr__(self):
        ni, nj, nk = self.dims
        return f"CurvilinearGrid({ni} x {nj} x {nk} points, {self.num_cells} cells, " \
               f"fields={[*self._point_data, *self._cell_data]})"
