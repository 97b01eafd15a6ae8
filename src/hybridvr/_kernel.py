"""Kernel-based sampling helpers (PAPER "Sampler 2", DESIGN "Kernel-based sampling").

The core (``hybridvr._core.kernel_stage1`` / ``kernel_stage3``) splats points into an
additive sample store; this module turns mesh elements into such points and holds the
numpy reference of the weight functions the tests compare the core against.
"""

from __future__ import annotations

import numpy as np

WEIGHTS = ("paper", "inverse_square", "wendland")

#: R_max of an element: this factor times the distance from its bounding box's centre to a corner.
ELEMENT_RADIUS_FACTOR = 1.5


def weight(kernel, D, epsilon=0.1):
    """Kernel weight ``w(D)`` at relative distances ``D = d / R`` (zero for ``D >= 1``).

    Parameters
    ----------
    kernel : {'paper', 'inverse_square', 'wendland'}
        ``'paper'``: ``1 / (D + e) - 1 / (1 + e)``; ``'inverse_square'``:
        ``1 / max(D, 0.05)**2 - 1``; ``'wendland'``: ``(1 - D)**4 (4 D + 1)``.
    D : array_like of float
        Distance to the point divided by its radius, ``>= 0``.
    epsilon : float, optional
        The paper kernel's ``e`` (peak ``1 / e - 1 / (1 + e)`` at ``D = 0``).

    Returns
    -------
    ndarray of float64
        The weights, the shape of `D`.

    Raises
    ------
    ValueError
        If `kernel` is not one of :data:`WEIGHTS`.

    Examples
    --------
    >>> print(weight("paper", [0.0, 0.5, 1.0, 2.0], epsilon=0.1).round(4))
    [9.0909 0.7576 0.     0.    ]
    >>> print(weight("wendland", [0.0, 0.5]), weight("inverse_square", [0.0, 0.5]))
    [1.     0.1875] [399.   3.]
    """
    D = np.asarray(D, dtype=np.float64)
    inside = D < 1.0
    if kernel == "paper":
        w = 1.0 / (D + epsilon) - 1.0 / (1.0 + epsilon)
    elif kernel == "inverse_square":
        w = 1.0 / np.maximum(D, 0.05) ** 2 - 1.0
    elif kernel == "wendland":
        w = (1.0 - D) ** 4 * (4.0 * D + 1.0)
    else:
        raise ValueError(f"kernel = {kernel!r}, expected one of {', '.join(map(repr, WEIGHTS))}")
    return np.where(inside, w, 0.0)


def element_kernel_points(world_points, connectivity, offsets, fields):
    """The kernel points of mesh elements: centre, radius R_max and value of each.

    Parameters
    ----------
    world_points : (N, 3) float64 ndarray
        Node coordinates (world space).
    connectivity : (K,) int64 ndarray
        Node ids of every element, element after element.
    offsets : (M + 1,) int64 ndarray
        Element ``i``'s nodes are ``connectivity[offsets[i]:offsets[i + 1]]``.
    fields : sequence of (values, per_node)
        Each field's values, ``(N,)`` for a node field (``per_node=True``) or ``(M,)``
        for a cell field.

    Returns
    -------
    centers : (M, 3) float64 ndarray
        Centre of each element's world bounding box.
    radii : (M,) float64 ndarray
        R_max: 1.5 x the distance from that centre to a corner of the box.
    values : list of (M,) float64 ndarray
        Per field: the node values averaged over the element's nodes (a NaN node gives
        a NaN element), or the cell values as given.

    Raises
    ------
    ValueError
        If an element has no nodes or the arrays disagree in length.

    Examples
    --------
    >>> points = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0, 0, 2], [2, 2, 2]], float)
    >>> connectivity = np.array([0, 1, 2, 3, 1, 2, 3, 4])
    >>> offsets = np.array([0, 4, 8])
    >>> centers, radii, (node_mean, cell) = element_kernel_points(
    ...     points, connectivity, offsets, [(np.arange(5.0), True), (np.array([7.0, 8.0]), False)])
    >>> print(centers)
    [[1. 1. 1.]
     [1. 1. 1.]]
    >>> print(radii.round(4), node_mean, cell)
    [2.5981 2.5981] [1.5 2.5] [7. 8.]
    """
    world_points = np.asarray(world_points, dtype=np.float64)
    connectivity = np.asarray(connectivity, dtype=np.int64)
    offsets = np.asarray(offsets, dtype=np.int64)
    counts = np.diff(offsets)
    m = len(counts)
    if m and (counts.min() < 1 or offsets[0] != 0 or offsets[-1] > len(connectivity)):
        bad = int(np.flatnonzero(counts < 1)[0]) if counts.min() < 1 else 0
        raise ValueError(f"offsets[{bad}:{bad + 2}] = {offsets[bad:bad + 2].tolist()}: every element needs "
                         f"at least one node, offsets must start at 0 and end <= len(connectivity) = "
                         f"{len(connectivity)}")
    if m == 0:
        return np.zeros((0, 3)), np.zeros(0), [np.zeros(0) for _ in fields]
    starts = offsets[:-1]
    corners = world_points[connectivity[:offsets[-1]]]
    lo = np.minimum.reduceat(corners, starts, axis=0)
    hi = np.maximum.reduceat(corners, starts, axis=0)
    centers = 0.5 * (lo + hi)
    radii = ELEMENT_RADIUS_FACTOR * np.linalg.norm(hi - centers, axis=1)
    values = []
    for k, (field, per_node) in enumerate(fields):
        field = np.asarray(field, dtype=np.float64)
        expected = len(world_points) if per_node else m
        if field.shape != (expected,):
            raise ValueError(f"fields[{k}] has shape {field.shape}, expected ({expected},) "
                             f"({'one per node' if per_node else 'one per element'})")
        if per_node:
            values.append(np.add.reduceat(field[connectivity[:offsets[-1]]], starts) / counts)
        else:
            values.append(field.copy())
    return centers, radii, values
