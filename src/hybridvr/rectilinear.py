"""Rectilinear and uniform grids: :class:`RectilinearGrid`.

A grid is sampled directly (``sampler="direct"``, PAPER "Rectilinear fast path"): each
sample's cell is found from the axis coordinates and the value interpolated
trilinearly, without turning cells into hexahedra.
"""

from __future__ import annotations

import numpy as np

from . import _validate
from .errors import InvalidMeshError, InvalidParameterError
from .mesh import UnstructuredMesh, select_field

ORDERS = ("xyz", "zyx")


def _axis(value, name):
    """A strictly increasing, finite axis of at least 2 node coordinates, float64."""
    array = _validate.real_array(value, name)
    if array.ndim != 1 or array.size < 2:
        raise InvalidMeshError(f"{name}: shape {array.shape}, expected (n,) with n >= 2 node coordinates", array=name)
    array = np.ascontiguousarray(array, dtype=np.float64)
    bad = ~np.isfinite(array)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidMeshError(f"{name}[{i}] = {array[i]}, expected a finite coordinate", array=name, index=i,
                               value=float(array[i]))
    steps = np.diff(array)
    if (steps <= 0).any():
        i = int(np.flatnonzero(steps <= 0)[0])
        raise InvalidMeshError(f"{name}[{i + 1}] = {array[i + 1]} <= {name}[{i}] = {array[i]}: coordinates must be "
                               "strictly increasing", array=name, index=i + 1, value=float(array[i + 1]))
    return array


def _grid_field(value, name, dims, order):
    """A field as an (nx, ny, nz[, k]) view (no copy) of the user's array.

    Accepts arrays shaped like `dims` (order "xyz"), reversed (order "zyx", as many
    simulation codes and image stacks write them), or flat in VTK's x-fastest order.
    """
    array = _validate.real_array(value, name)
    if not np.issubdtype(array.dtype, np.floating):
        array = array.astype(np.float64)
    n = int(np.prod(dims))
    if array.ndim in (1, 2) and array.shape[0] == n and n > 1:  # flat, x fastest
        vector = array.shape[1:]
        return array.reshape(tuple(dims[::-1]) + vector).transpose((2, 1, 0) + tuple(range(3, 3 + len(vector))))
    shaped = tuple(dims) if order == "xyz" else tuple(dims[::-1])
    if array.shape[:3] == shaped and array.ndim in (3, 4):
        return array if order == "xyz" else array.transpose((2, 1, 0) + ((3,) if array.ndim == 4 else ()))
    raise InvalidMeshError(
        f"{name}: shape {array.shape}, expected {shaped} (order={order!r}), {shaped} + (k,) for a vector, "
        f"or ({n},) flat with x fastest", array=name, value=array.shape)


class RectilinearGrid:
    """A grid with per-axis node coordinates (uniform when evenly spaced).

    Parameters
    ----------
    x, y, z : (n,) float ndarray
        Node coordinates along each axis, strictly increasing, at least 2 each.
    point_data : dict of str to ndarray, optional
        Node fields: (nx, ny, nz) indexed [i, j, k] = (x, y, z) by default,
        (nz, ny, nx) with ``order="zyx"``, or flat with x fastest (VTK image data);
        a trailing axis of k components makes a vector field.
    cell_data : dict of str to ndarray, optional
        Cell fields, one less per axis: (nx - 1, ny - 1, nz - 1).
    order : {'xyz', 'zyx'}
        Axis order of the (non-flat) field arrays.

    Fields are kept as views of the given arrays (nothing is copied or modified).

    Raises
    ------
    InvalidMeshError
        Naming the array: an axis not strictly increasing or not finite (with the first
        bad index), a field of the wrong shape (with the expected shapes).

    Examples
    --------
    >>> import numpy as np, hybridvr
    >>> x = np.linspace(0, 1, 5); y = np.linspace(0, 2, 3); z = np.array([0, 0.1, 1.0])
    >>> grid = hybridvr.RectilinearGrid(x, y, z, point_data={"f": np.zeros((5, 3, 3))})
    >>> grid.dims, grid.num_cells, grid.bounds
    ((5, 3, 3), 16, (0.0, 1.0, 0.0, 2.0, 0.0, 1.0))
    """

    def __init__(self, x, y, z, point_data=None, cell_data=None, *, order="xyz"):
        self.axes = (_axis(x, "x"), _axis(y, "y"), _axis(z, "z"))
        _validate.choice(order, "order", ORDERS)
        dims = self.dims
        cells = tuple(d - 1 for d in dims)
        self.point_data = {str(k): _grid_field(v, f"point_data[{k!r}]", dims, order)
                           for k, v in (point_data or {}).items()}
        self.cell_data = {str(k): _grid_field(v, f"cell_data[{k!r}]", cells, order)
                          for k, v in (cell_data or {}).items()}

    @classmethod
    def uniform(cls, dims, origin=(0.0, 0.0, 0.0), spacing=(1.0, 1.0, 1.0), point_data=None, cell_data=None, *,
                order="xyz"):
        """A uniform grid (VTK image data) of `dims` points per axis.

        Examples
        --------
        >>> import hybridvr
        >>> g = hybridvr.RectilinearGrid.uniform((3, 4, 5), spacing=(0.5, 0.5, 0.5))
        >>> g.bounds
        (0.0, 1.0, 0.0, 1.5, 0.0, 2.0)
        """
        dims = np.asarray(dims)
        if dims.shape != (3,) or not np.issubdtype(dims.dtype, np.integer) or (dims < 2).any():
            raise InvalidParameterError(f"dims = {dims.tolist()!r}, expected 3 integers >= 2 (points per axis)")
        origin = _validate.real_array(origin, "origin", error=InvalidParameterError).astype(np.float64)
        spacing = _validate.real_array(spacing, "spacing", error=InvalidParameterError).astype(np.float64)
        if origin.shape != (3,) or not np.isfinite(origin).all():
            raise InvalidParameterError(f"origin = {origin.tolist()!r}, expected 3 finite numbers")
        if spacing.shape != (3,) or not np.isfinite(spacing).all() or (spacing <= 0).any():
            raise InvalidParameterError(f"spacing = {spacing.tolist()!r}, expected 3 finite numbers > 0")
        axes = [origin[a] + spacing[a] * np.arange(int(dims[a])) for a in range(3)]
        return cls(*axes, point_data=point_data, cell_data=cell_data, order=order)

    @property
    def dims(self):
        """Points per axis (nx, ny, nz)."""
        return tuple(len(a) for a in self.axes)

    @property
    def num_points(self):
        return int(np.prod(self.dims))

    @property
    def num_cells(self):
        return int(np.prod([d - 1 for d in self.dims]))

    @property
    def bounds(self):
        """(xmin, xmax, ymin, ymax, zmin, zmax)."""
        return tuple(float(v) for a in self.axes for v in (a[0], a[-1]))

    def field(self, spec=None):
        """The :class:`~hybridvr.mesh.SelectedField` named by `spec`, shaped like the
        grid's nodes (node fields) or cells; float32 scalar fields stay float32 (a large
        grid is not copied to float64: the direct sampler reads float32 as it is)."""
        return select_field(self.point_data, self.cell_data, spec, item_ndim=3, keep_float32=True)

    def split(self, n):
        """`n` blocks of about equal cell counts (recursive bisection of the cell box
        along its longest axis). Each block holds its cells' nodes, so neighbouring
        blocks share a layer of nodes and interpolation is seamless across them; a
        sample on a shared face belongs to one block (cells own ``[x_i, x_{i+1})``).

        Examples
        --------
        >>> import hybridvr
        >>> blocks = hybridvr.RectilinearGrid.uniform((9, 5, 5)).split(4)
        >>> [b.dims for b in blocks]
        [(3, 5, 5), (3, 5, 5), (3, 5, 5), (3, 5, 5)]
        """
        return [self.block(lo, hi) for lo, hi in block_ranges(self.dims, n)]

    def block(self, lo, hi):
        """The cells ``[lo, hi)`` (per axis) as a grid of their own (views, no copies)."""
        piece = RectilinearGrid.__new__(RectilinearGrid)
        piece.axes = tuple(a[l:h + 1] for a, l, h in zip(self.axes, lo, hi))
        nodes = tuple(slice(l, h + 1) for l, h in zip(lo, hi))
        cells = tuple(slice(l, h) for l, h in zip(lo, hi))
        piece.point_data = {k: v[nodes] for k, v in self.point_data.items()}
        piece.cell_data = {k: v[cells] for k, v in self.cell_data.items()}
        return piece

    def to_unstructured(self):
        """The grid as an :class:`~hybridvr.UnstructuredMesh` of hexahedra (cells with x
        fastest, VTK node order), e.g. to render it with ``sampler="raster"``."""
        nx, ny, nz = self.dims
        x, y, z = np.meshgrid(*self.axes, indexing="ij")
        points = np.stack([x.ravel(order="F"), y.ravel(order="F"), z.ravel(order="F")], axis=1)
        i, j, k = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), np.arange(nz - 1), indexing="ij")
        i, j, k = (a.ravel(order="F") for a in (i, j, k))

        def node(di, dj, dk):
            return (i + di) + nx * ((j + dj) + ny * (k + dk))

        hexes = np.stack([node(0, 0, 0), node(1, 0, 0), node(1, 1, 0), node(0, 1, 0),
                          node(0, 0, 1), node(1, 0, 1), node(1, 1, 1), node(0, 1, 1)], axis=1)

        def flat(v):  # (nx, ny, nz[, k]) -> x fastest
            return v.reshape((-1,) + v.shape[3:], order="F") if v.ndim == 3 else \
                np.stack([v[..., c].ravel(order="F") for c in range(v.shape[3])], axis=1)

        return UnstructuredMesh(points, {"hexahedron": hexes},
                                point_data={k: flat(v) for k, v in self.point_data.items()},
                                cell_data={k: flat(v) for k, v in self.cell_data.items()})

    def __repr__(self):
        fields = [*self.point_data, *self.cell_data]
        return f"RectilinearGrid(dims={self.dims}, bounds={self.bounds}, fields={fields})"


def block_ranges(dims, n):
    """The cell ranges ``[lo, hi)`` per axis of the `n` blocks that
    :meth:`RectilinearGrid.split` makes of a grid of `dims` nodes, in its order.

    Block b holds nodes ``lo[a]:hi[a] + 1`` along each axis `a` (one shared layer with
    its neighbour), so a reader can fetch exactly that block from a file knowing only
    the grid's dims.

    Raises
    ------
    InvalidMeshError
        Unless `n` is an integer with 1 <= n <= the number of cells.

    Examples
    --------
    >>> block_ranges((9, 5, 5), 2)
    [((0, 0, 0), (4, 4, 4)), ((4, 0, 0), (8, 4, 4))]
    """
    cells = tuple(int(d) - 1 for d in dims)
    count = int(np.prod(cells))
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= count:
        raise InvalidMeshError(f"split: n = {n!r}, expected 1 <= n <= {count} (the number of cells)")
    return _bisect((0, 0, 0), cells, int(n))


def _bisect(lo, hi, n):
    """n boxes [lo, hi) of about equal cell counts covering the box, in a fixed order:
    halve the longest axis and give each half a share of the n boxes proportional to
    its cells (never more boxes than cells)."""
    if n == 1:
        return [(lo, hi)]
    lengths = [h - l for l, h in zip(lo, hi)]
    axis = int(np.argmax(lengths))
    slab = int(np.prod(lengths)) // lengths[axis]  # cells per unit length along `axis`
    cut = lengths[axis] // 2
    first = min(max(round(n * cut / lengths[axis]), 1, n - (lengths[axis] - cut) * slab), n - 1, cut * slab)
    hi_a, lo_b = list(hi), list(lo)
    hi_a[axis] = lo_b[axis] = lo[axis] + cut
    return _bisect(lo, tuple(hi_a), first) + _bisect(tuple(lo_b), hi, n - first)
