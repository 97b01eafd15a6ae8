"""Point clouds (particles, SPH, N-body output): :class:`PointCloud` and the nearest
neighbour distances (:func:`nearest_distances`) its default kernel radius comes from.

A point cloud has no cells: the kernel sampler (DESIGN "Kernel-based sampling") lets
every point contribute its own value inside a sphere of radius ``radius``. Where no
radius is given, the renderer estimates one from the data: ``radius_factor`` times the
mean distance of a seeded random subset of points to their nearest neighbour (see
:meth:`PointCloud.estimate_radius`).
"""

from __future__ import annotations

import numbers

import numpy as np
from scipy.spatial import cKDTree

from . import _validate
from .errors import InvalidMeshError, InvalidParameterError
from .mesh import select_field

__all__ = ["PointCloud", "nearest_distances"]


def _coordinates(value, name):
    """(M, 3) finite float64 coordinates; unlike points_array, M = 0 is allowed."""
    array = _validate.real_array(value, name)
    if array.ndim == 2 and array.shape == (0, 3):
        return np.zeros((0, 3), dtype=np.float64)
    return _validate.points_array(array, name)


def _exclude_array(exclude, num_probes, num_points):
    if exclude is None:
        return np.full(num_probes, -1, dtype=np.int64)
    array = _validate.real_array(exclude, "exclude", error=InvalidParameterError)
    if array.shape != (num_probes,) or (array.size and not np.issubdtype(array.dtype, np.integer)):
        raise InvalidParameterError(
            f"exclude: shape {array.shape} dtype {array.dtype}, expected ({num_probes},) integers: one per probe")
    array = array.astype(np.int64)
    bad = (array < -1) | (array >= num_points)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidParameterError(
            f"exclude[{i}] = {array[i]}, expected -1 or an index in [0, {num_points}) of positions")
    return array


def nearest_distances(positions, probes, *, exclude=None):
    """Distance from each probe to the nearest point of `positions` other than itself.

    "Itself" is decided by index, not by distance: a probe that is point ``exclude[m]``
    of `positions` skips that one point only, so a duplicate (another point at the same
    place) gives a legitimate distance of 0.

    Parameters
    ----------
    positions : (N, 3) float ndarray
        The points searched (N may be 0).
    probes : (M, 3) float ndarray
        The points asked about (M may be 0).
    exclude : (M,) int ndarray, optional
        For each probe, its index in `positions`, or -1 when it is not one of them.
        Default: all -1 (probes are not among `positions`).

    Returns
    -------
    (M,) float64 ndarray
        Euclidean distances; ``inf`` where there is no other point.

    Raises
    ------
    InvalidMeshError
        Non-finite or misshapen `positions` / `probes`, naming the array and index.
    InvalidParameterError
        `exclude` of the wrong shape or with an index outside ``[-1, N)``.

    Notes
    -----
    One :class:`scipy.spatial.cKDTree` query with ``k=2`` (exact): the nearest point other
    than ``exclude[m]`` is always one of the two nearest. This is the local building
    block of the renderer's default radius, which picks its probes by global index and
    takes the minimum over the pieces of every rank.

    Examples
    --------
    >>> import numpy as np
    >>> pts = np.array([[0., 0, 0], [1, 0, 0], [1, 0, 0], [3, 0, 0]])
    >>> nearest_distances(pts, pts, exclude=np.arange(4)).tolist()
    [1.0, 0.0, 0.0, 2.0]
    >>> nearest_distances(pts[:1], pts[:1], exclude=[0]).tolist()
    [inf]
    """
    positions = _coordinates(positions, "positions")
    probes = _coordinates(probes, "probes")
    exclude = _exclude_array(exclude, len(probes), len(positions))
    if len(probes) == 0 or len(positions) == 0:
        return np.full(len(probes), np.inf)
    # Built for a few thousand queries: an unbalanced tree with big leaves builds 3x faster
    # (0.76 s against 2.28 s for 2 M points) and its answers are as exact.
    tree = cKDTree(positions, leafsize=64, balanced_tree=False, compact_nodes=False)
    distance, index = tree.query(probes, k=2)
    return np.where(index[:, 0] == exclude, distance[:, 1], distance[:, 0])


def _radius(value, num_points):
    """None, a positive finite float, or (N,) positive finite float64."""
    if value is None:
        return None
    array = _validate.real_array(value, "radius")
    if array.dtype == bool:
        raise InvalidMeshError("radius: dtype bool, expected positive numbers", array="radius")
    if array.ndim == 0:
        r = float(array)
        if not (np.isfinite(r) and r > 0):
            raise InvalidMeshError(f"radius = {r}, expected a positive finite number", array="radius", value=r)
        return r
    if array.shape != (num_points,):
        raise InvalidMeshError(
            f"radius: shape {array.shape}, expected a scalar or ({num_points},): one radius per point",
            array="radius", value=array.shape)
    array = np.ascontiguousarray(array, dtype=np.float64)
    bad = ~(np.isfinite(array) & (array > 0))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InvalidMeshError(f"radius[{i}] = {array[i]}, expected a positive finite radius",
                               array="radius", index=i, value=float(array[i]))
    return array


def _positive_float(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (np.isfinite(value) and value > 0):
        raise InvalidParameterError(f"{name} = {value!r}, expected a positive finite number")
    return float(value)


class PointCloud:
    """Points with values, rendered by the kernel sampler; each point is one element.

    Parameters
    ----------
    positions : (N, 3) float ndarray
        Point coordinates, finite, N >= 1.
    point_data : dict of str to (N,) or (N, k) ndarray, optional
        Per-point fields (float32 or float64; vectors render their magnitude).
    radius : float or (N,) float ndarray, optional
        Kernel radius R_max of every point (scalar) or of each point, positive and
        finite. Default: estimated by the renderer (see :meth:`estimate_radius`).
    radius_factor : float, default 2.0
        Multiplier of the mean nearest-neighbour distance when `radius` is None.

    Raises
    ------
    InvalidMeshError
        Naming the array and the first bad index and value: misshapen or non-finite
        positions, a field of the wrong length, a radius that is not positive and finite.
    InvalidParameterError
        A `radius_factor` that is not a positive finite number.

    Notes
    -----
    The rendering scheme counts elements; a point is one element, so
    :attr:`num_cells` is :attr:`num_points`.

    Examples
    --------
    >>> import numpy as np, hybridvr.points as hp
    >>> cloud = hp.PointCloud([[0., 0, 0], [1, 0, 0], [0, 2, 0]], {"m": [1., 2, 3]}, radius=0.5)
    >>> cloud.num_points, cloud.bounds
    (3, (0.0, 1.0, 0.0, 2.0, 0.0, 0.0))
    >>> cloud.field("m").values.tolist()
    [1.0, 2.0, 3.0]
    """

    def __init__(self, positions, point_data=None, radius=None, *, radius_factor=2.0):
        self._positions = _validate.points_array(positions, "positions")
        n = len(self._positions)
        if point_data is not None and not isinstance(point_data, dict):
            raise InvalidMeshError(f"point_data: expected a dict of name -> (N,) array, got {type(point_data).__name__}",
                                   array="point_data")
        self._point_data = {str(name): _validate.field_array(values, f"point_data[{name!r}]", length=n, what="point")
                            for name, values in (point_data or {}).items()}
        self._radius = _radius(radius, n)
        self._radius_factor = _positive_float(radius_factor, "radius_factor")

    @property
    def positions(self):
        """(N, 3) float64 C-contiguous coordinates."""
        return self._positions

    @property
    def point_data(self):
        """dict of str to (N,) or (N, k) float ndarray."""
        return self._point_data

    @property
    def radius(self):
        """None (estimated when rendering), a float, or (N,) float64 ndarray, as given."""
        return self._radius

    @property
    def radius_factor(self):
        return self._radius_factor

    @property
    def num_points(self):
        return len(self._positions)

    @property
    def num_cells(self):
        """The number of elements the rendering scheme counts: one per point."""
        return self.num_points

    @property
    def bounds(self):
        """(xmin, xmax, ymin, ymax, zmin, zmax) of the positions."""
        lo, hi = self._positions.min(axis=0), self._positions.max(axis=0)
        return tuple(float(v) for pair in zip(lo, hi) for v in pair)

    def field(self, spec=None):
        """The :class:`~hybridvr.mesh.SelectedField` named by `spec` (per node).

        See :func:`hybridvr.mesh.select_field`; FieldError when there is no field.
        """
        return select_field(self._point_data, {}, spec)

    def split(self, n):
        """`n` pieces with about equal point counts, in the data's own order.

        Piece k holds points ``bounds[k]:bounds[k + 1]`` with ``bounds =
        np.linspace(0, num_points, n + 1).astype(int)`` (as
        :meth:`hybridvr.UnstructuredMesh.split`), the matching field slices, the
        radius slice (or the scalar radius) and the same `radius_factor`.

        Raises
        ------
        InvalidMeshError
            Unless `n` is an integer with ``1 <= n <= num_points``.

        Examples
        --------
        >>> import numpy as np, hybridvr.points as hp
        >>> cloud = hp.PointCloud(np.zeros((5, 3)), radius=np.arange(1.0, 6.0))
        >>> [p.radius.tolist() for p in cloud.split(2)]
        [[1.0, 2.0], [3.0, 4.0, 5.0]]
        """
        if isinstance(n, bool) or not isinstance(n, numbers.Integral) or not 1 <= n <= self.num_points:
            raise InvalidMeshError(f"split: n = {n!r}, expected an integer with 1 <= n <= {self.num_points} "
                                   "(the number of points)")
        bounds = np.linspace(0, self.num_points, int(n) + 1).astype(np.int64)
        return [self._piece(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]

    def _piece(self, first, stop):
        piece = PointCloud.__new__(PointCloud)
        piece._positions = self._positions[first:stop]
        piece._point_data = {k: v[first:stop] for k, v in self._point_data.items()}
        piece._radius = self._radius[first:stop] if isinstance(self._radius, np.ndarray) else self._radius
        piece._radius_factor = self._radius_factor
        return piece

    def estimate_radius(self, probes=10000, seed=0):
        """``radius_factor`` x the mean nearest-neighbour distance of sampled points.

        The probes are a random subset of `probes` points drawn with
        ``numpy.random.default_rng(seed)`` (all points if there are fewer); each probe's
        distance to its nearest other point comes from :func:`nearest_distances`.
        The paper suggests a radius of 1.5 to 3 times the typical spacing, hence the
        default factor of 2. This is the local estimate; the renderer computes the same
        over all pieces (probes by global index) so that the image does not depend on
        the number of ranks.

        Parameters
        ----------
        probes : int, default 10000
            How many points to probe (>= 1).
        seed : int, default 0
            Seed (>= 0) of the subset; the same seed gives the same radius.

        Returns
        -------
        float

        Raises
        ------
        InvalidMeshError
            With a single point (no neighbour to measure), or when every probed point
            has a duplicate (mean distance 0): give ``radius=`` instead.
        InvalidParameterError
            For a bad `probes` or `seed`.

        Examples
        --------
        >>> import numpy as np, hybridvr.points as hp
        >>> cloud = hp.PointCloud(np.arange(12.0).reshape(4, 3), radius_factor=1.5)
        >>> round(cloud.estimate_radius() / 27 ** 0.5, 12)
        1.5
        """
        probes = _validate.int_in_range(probes, "probes", 1, 2**62)
        seed = _validate.int_in_range(seed, "seed", 0, 2**63 - 1)
        n = self.num_points
        if n == 1:
            raise InvalidMeshError("positions: a single point has no nearest neighbour to estimate a radius from; "
                                   "give radius=", array="positions")
        if probes >= n:
            chosen = np.arange(n, dtype=np.int64)
        else:
            chosen = np.sort(np.random.default_rng(seed).choice(n, size=probes, replace=False)).astype(np.int64)
        distances = nearest_distances(self._positions, self._positions[chosen], exclude=chosen)
        mean = float(distances[np.isfinite(distances)].mean())
        if not mean > 0:
            raise InvalidMeshError(f"positions: all {len(chosen)} probed points coincide with another point "
                                   "(mean nearest distance 0); give radius=", array="positions")
        return self._radius_factor * mean

    def __repr__(self):
        if self._radius is None:
            radius = "estimated"
        elif isinstance(self._radius, np.ndarray):
            radius = "per point"
        else:
            radius = f"{self._radius:g}"
        return (f"PointCloud({self.num_points} points, radius={radius}, radius_factor={self._radius_factor:g}, "
                f"fields={list(self._point_data)})")
