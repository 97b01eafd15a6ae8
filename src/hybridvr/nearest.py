"""Nearest-value interpolation, for label volumes: every sample takes the value of the
nearest node (or of its cell, for cell fields), never a blend of two labels.

A rectilinear grid's node field becomes a cell field of its dual grid, whose cells are the
boxes of points nearest each node (faces half-way between nodes, the outer ones on the
grid's bounds); cell fields are constant over each cell already, for every data kind.
Under MPI each rank's block converts on its own: the halves of a boundary node's box that
two neighbouring blocks make carry the same value, so the picture does not depend on the
split.
"""

from __future__ import annotations

import numpy as np

from .errors import InvalidParameterError

__all__ = ["INTERPOLATIONS", "nearest_interpolation", "dual_grid"]

INTERPOLATIONS = ("linear", "nearest")


def dual_grid(grid):
    """The grid whose cell (i, j, k) is the box of points nearest node (i, j, k) of `grid`
    (a RectilinearGrid), with `grid`'s node fields as its cell fields (views, no copy).

    Examples
    --------
    >>> from hybridvr import RectilinearGrid
    >>> grid = RectilinearGrid.uniform((3, 2, 2), point_data={"label": np.arange(12.0)})
    >>> dual = dual_grid(grid)
    >>> dual.axes[0].tolist(), dual.dims, dual.bounds == grid.bounds
    ([0.0, 0.5, 1.5, 2.0], (4, 3, 3), True)
    """
    from .rectilinear import RectilinearGrid

    axes = [np.concatenate([a[:1], 0.5 * (a[:-1] + a[1:]), a[-1:]]) for a in grid.axes]
    dual = RectilinearGrid(*axes, cell_data=dict(grid.point_data))
    if hasattr(grid, "read_notes"):
        from .io import _common

        dual = _common.attach(dual, list(grid.read_notes))
    return dual


def nearest_interpolation(data, field=None, opacity_field=None):
    """`data` (or each piece of a list) made to render with nearest-value interpolation
    of the fields `field` and `opacity_field` (specs as :func:`hybridvr.render` takes them).

    A RectilinearGrid whose fields are node fields becomes its :func:`dual_grid`. Cell
    fields are returned as they are (constant over each cell). Node fields of other kinds
    have no nearest rule here.

    Raises
    ------
    InvalidParameterError
        For node fields of an UnstructuredMesh or CurvilinearGrid, for a PointCloud (the
        kernel sampler averages neighbouring points by design), and for a node colour field
        with a cell opacity field (or the other way round).
    """
    from .points import PointCloud
    from .rectilinear import RectilinearGrid

    if isinstance(data, (list, tuple)):
        return type(data)(nearest_interpolation(piece, field, opacity_field) for piece in data)
    if isinstance(data, PointCloud):
        raise InvalidParameterError("interpolation='nearest': a PointCloud has no nodes or cells; the kernel "
                                    "sampler spreads each point over its radius (use interpolation='linear')")
    color = data.field(field)
    opacity = data.field(opacity_field) if opacity_field is not None else color
    if not color.per_node and not opacity.per_node:
        return data
    if color.per_node != opacity.per_node:
        raise InvalidParameterError(
            f"interpolation='nearest': field {color.name!r} and opacity field {opacity.name!r} are one node and one "
            "cell field; give two of the same centering")
    if not isinstance(data, RectilinearGrid):
        raise InvalidParameterError(
            f"interpolation='nearest': {color.name!r} is a node field of a {type(data).__name__}; nearest-node "
            "sampling is for rectilinear grids (cell fields of any data are constant per cell already)")
    return dual_grid(data)
