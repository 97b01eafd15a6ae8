"""The previews' stand-in for a large tet mesh: its fields resampled once on a uniform grid,
which the direct sampler renders in milliseconds (ParaView's level of detail does the
same kind of thing while the mouse moves: a lighter representation, then the real one).

A grid node inside a tet takes the tet's linear interpolation of each point field (the
value the raster sampler would take there) and the tet's value of each cell field; a node
on a face shared by several tets takes their mean; a node inside no tet is NaN, which
renders transparent. Under MPI each rank resamples its piece on the same global grid and
one allreduce of (sums, counts) gives rank 0 the whole grid.
"""

from __future__ import annotations

import math

import numpy as np

#: Tets above which ``preview_grid="auto"`` builds the stand-in (below, a preview of the
#: mesh itself is fast enough).
AUTO_MIN_TETS = 100_000
#: Grid nodes along the data's longest side with ``preview_grid="auto"``.
AUTO_NODES = 64
#: Tets located at a time (bounds the candidate arrays: about 20 node candidates a tet).
CHUNK_TETS = 131_072
VTK_TETRA = 10
#: Barycentric slack of "inside": a node on a face belongs to both tets.
INSIDE_EPS = 1e-9


def grid_dims(bounds, nodes):
    """Nodes per axis of a grid over `bounds` with `nodes` along the longest side (at
    least 2 a side; None when the bounds are flat along an axis).

    Examples
    --------
    >>> grid_dims((0, 2, 0, 1, 0, 0.5), 9)
    (9, 5, 3)
    """
    extents = [bounds[2 * a + 1] - bounds[2 * a] for a in range(3)]
    longest = max(extents)
    if not all(e > 0 for e in extents):
        return None
    step = longest / (nodes - 1)
    return tuple(max(2, int(round(e / step)) + 1) for e in extents)


def is_tet_mesh(data):
    """True for an UnstructuredMesh of tetrahedra only."""
    from ..mesh import UnstructuredMesh

    return isinstance(data, UnstructuredMesh) and bool(np.all(np.asarray(data.cell_types) == VTK_TETRA))


def _columns(values):
    values = np.asarray(values, dtype=np.float64)
    return values.reshape(len(values), -1)


def resample_sums(mesh, bounds, dims):
    """(sums, counts) of `mesh`'s fields at the nodes of the grid over `bounds` with
    `dims` nodes: ``sums[name]`` (nodes, components), ``counts`` (nodes,) of the tets
    that hold each node (x fastest, as VTK image data)."""
    dims = np.asarray(dims, dtype=np.int64)
    low = np.asarray(bounds[0::2], dtype=np.float64)
    step = (np.asarray(bounds[1::2], dtype=np.float64) - low) / (dims - 1)
    nodes = int(np.prod(dims))
    point_fields = {name: _columns(v) for name, v in mesh.point_data.items()}
    cell_fields = {name: _columns(v) for name, v in mesh.cell_data.items()}
    sums = {name: np.zeros((nodes, v.shape[1])) for name, v in (*point_fields.items(), *cell_fields.items())}
    counts = np.zeros(nodes)
    tets = np.asarray(mesh.connectivity, dtype=np.int64).reshape(-1, 4)
    points = np.asarray(mesh.points, dtype=np.float64)
    for first in range(0, len(tets), CHUNK_TETS):
        cells = np.arange(first, min(first + CHUNK_TETS, len(tets)))
        corners = points[tets[cells]]  # (n, 4, 3)
        a, b, c = (corners[:, k] - corners[:, 0] for k in (1, 2, 3))
        rows = np.stack([np.cross(b, c), np.cross(c, a), np.cross(a, b)], axis=1)  # det * inverse, by rows
        det = np.einsum("ij,ij->i", a, rows[:, 0])
        # The grid nodes in each tet's bounding box: i0..i1 per axis.
        i0 = np.clip(np.ceil((corners.min(axis=1) - low) / step - 1e-9), 0, dims - 1).astype(np.int64)
        i1 = np.clip(np.floor((corners.max(axis=1) - low) / step + 1e-9), 0, dims - 1).astype(np.int64)
        span = np.where(det[:, None] != 0, np.maximum(i1 - i0 + 1, 0), 0)
        per_tet = span.prod(axis=1)
        if not per_tet.any():
            continue
        owner = np.repeat(np.arange(len(cells)), per_tet)
        local = np.arange(owner.size) - np.repeat(np.cumsum(per_tet) - per_tet, per_tet)
        sy, sz = span[owner, 1], span[owner, 2]
        index = i0[owner] + np.stack([local // (sy * sz), (local // sz) % sy, local % sz], axis=1)
        position = low + index * step
        d = position - corners[owner, 0]
        weights = np.einsum("ijk,ik->ij", rows[owner], d) / det[owner, None]  # barycentric 1..3
        weights = np.concatenate([1.0 - weights.sum(axis=1, keepdims=True), weights], axis=1)
        inside = np.all(weights >= -INSIDE_EPS, axis=1)
        owner, index, weights = owner[inside], index[inside], weights[inside]
        flat = index[:, 0] + dims[0] * (index[:, 1] + dims[1] * index[:, 2])
        counts += np.bincount(flat, minlength=nodes)
        corner_ids = tets[cells[owner]]

        def add(total, values):
            for k in range(values.shape[1]):
                total[:, k] += np.bincount(flat, weights=values[:, k], minlength=nodes)
        for name, values in point_fields.items():
            add(sums[name], np.einsum("ij,ijk->ik", weights, values[corner_ids]))
        for name, values in cell_fields.items():
            add(sums[name], values[cells[owner]])
    return sums, counts


def preview_grid(mesh, bounds, dims, comm=None):
    """The RectilinearGrid stand-in of `mesh` (this rank's piece, with a multi-rank
    `comm`: every rank calls it, rank 0 gets the whole grid) over `bounds` with `dims`
    nodes per axis.

    Examples
    --------
    >>> import hybridvr
    >>> points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    >>> tet = hybridvr.UnstructuredMesh(points, {"tetra": [[0, 1, 2, 3]]}, point_data={"x": points[:, 0]})
    >>> grid = preview_grid(tet, tet.bounds, (3, 3, 3))
    >>> grid.point_data["x"][:, 0, 0]  # the nodes x = 0, 0.5, 1 on the tet's edge along x
    array([0. , 0.5, 1. ])
    >>> bool(np.isnan(grid.point_data["x"][2, 2, 2]))  # (1, 1, 1) is outside the tet
    True
    """
    from ..rectilinear import RectilinearGrid

    sums, counts = resample_sums(mesh, bounds, dims)
    names = list(sums)
    if comm is not None and comm.size > 1:
        packed = np.concatenate([counts[:, None], *(sums[name] for name in names)], axis=1)
        packed = comm.allreduce([packed], "sum")
        counts, start = packed[:, 0], 1
        for name in names:
            width = sums[name].shape[1]
            sums[name], start = packed[:, start:start + width], start + width
    with np.errstate(invalid="ignore", divide="ignore"):
        fields = {}
        for name in names:
            mean = sums[name] / counts[:, None]
            mean[counts == 0] = np.nan
            fields[name] = mean[:, 0] if mean.shape[1] == 1 else mean
    low = np.asarray(bounds[0::2], dtype=np.float64)
    step = (np.asarray(bounds[1::2], dtype=np.float64) - low) / (np.asarray(dims) - 1)
    return RectilinearGrid.uniform(tuple(int(d) for d in dims), origin=low, spacing=step, point_data=fields)


def wanted_dims(setting, data, bounds, comm):
    """Grid dims of the stand-in for `setting` ("auto", 0 or a node count), or None for
    no stand-in (not a tet mesh on every rank, too few tets for "auto", flat data). A
    collective call under MPI (every rank, same order)."""
    if setting == 0 or setting is None:
        return None
    not_tets = comm.allreduce([not is_tet_mesh(data)], "or")
    tets = comm.allreduce([int(data.num_cells) if not not_tets else 0], "sum")
    if not_tets or tets == 0 or (setting == "auto" and tets < AUTO_MIN_TETS):
        return None
    nodes = AUTO_NODES if setting == "auto" else int(setting)
    if not math.isfinite(nodes) or nodes < 2:
        return None
    return grid_dims(bounds, nodes)
