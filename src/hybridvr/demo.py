"""Built-in deterministic synthetic data sets for demos, tests and benchmarks.

Both meshes start from the same structured ``n x n x n`` grid of points on
``[-1, 1]^3`` whose interior nodes are moved at random (from a seeded
:func:`numpy.random.default_rng`), so that the cells are irregular but the
result is the same on every machine.  Each interior node moves to a uniformly
random point of a ball of radius ``jitter`` grid spacings.  Should a move leave
any Kuhn tet or hexahedron corner tet with under 5% of its regular volume, the
moves of that cell's nodes are halved until none does, so every cell is valid
for any seed.  Nodes on the box faces are not moved: the mesh fills the box.

The other data kinds have demos of their own, returned as objects rather than dicts:
:func:`demo_grid`, a uniform grid of the same ``density`` field;
:func:`demo_curvilinear`, a left-handed body of revolution whose innermost cells
collapse onto its axis (what real curvilinear grids look like); and
:func:`demo_points`, Plummer-like clusters of particles.
"""

from __future__ import annotations

import itertools
import math
import numbers

import numpy as np

from hybridvr.errors import InvalidMeshError, InvalidParameterError

__all__ = ["demo_curvilinear", "demo_density", "demo_grid", "demo_hexes", "demo_points", "demo_tets", "tet_volumes"]

# VTK hexahedron corner order as (dx, dy, dz) offsets in a grid cube.
_HEX_CORNERS = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
                         (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)])


def _kuhn_table():
    """The 6 Kuhn tets of a cube as corner indices into ``_HEX_CORNERS``.

    Tet ``p`` walks from corner (0,0,0) to (1,1,1) along the axes in the order
    of permutation ``p``.  Every cube shares the main diagonal and splits each of
    its faces along the same diagonal as its neighbour, so the mesh conforms.
    """
    index = {tuple(c): i for i, c in enumerate(_HEX_CORNERS.tolist())}
    rows = []
    for perm in itertools.permutations(range(3)):
        path = [np.zeros(3, dtype=int)]
        for axis in perm:
            path.append(path[-1] + np.eye(3, dtype=int)[axis])
        row = [index[tuple(p.tolist())] for p in path]
        # Odd permutations come out negatively oriented; a swap makes all positive.
        if np.linalg.det(np.array(path[1:]) - path[0]) < 0:
            row[2], row[3] = row[3], row[2]
        rows.append(row)
    return np.array(rows, dtype=np.int64)


def _corner_table():
    """Each hexahedron corner with its three edge neighbours, positively oriented."""
    index = {tuple(c): i for i, c in enumerate(_HEX_CORNERS.tolist())}
    rows = []
    for c in _HEX_CORNERS.tolist():
        row = [index[tuple(c)]] + [index[tuple(1 - v if a == ax else v for a, v in enumerate(c))]
                                   for ax in range(3)]
        if np.linalg.det(_HEX_CORNERS[row[1:]] - _HEX_CORNERS[row[0]]) < 0:
            row[2], row[3] = row[3], row[2]
        rows.append(row)
    return np.array(rows, dtype=np.int64)


_KUHN = _kuhn_table()
_CORNER_TETS = _corner_table()


def _check_int(value, name, minimum):
    if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < minimum:
        raise InvalidParameterError(f"{name} = {value!r}: must be an integer >= {minimum}")
    return int(value)


def _grid(n, seed, jitter):
    """Perturbed grid points (x fastest, as VTK) and the cubes as (C, 8) VTK hexes."""
    n = _check_int(n, "n", 2)
    j = float(jitter) if isinstance(jitter, numbers.Real) else math.nan
    if not 0.0 <= j < 0.5:
        raise InvalidParameterError(f"jitter = {jitter!r}: must be in [0, 0.5)")
    axis = np.linspace(-1.0, 1.0, n)
    z, y, x = np.meshgrid(axis, axis, axis, indexing="ij")
    points = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    idx = np.indices((n, n, n))[::-1].reshape(3, -1).T  # (i, j, k) of each point
    interior = np.all((idx > 0) & (idx < n - 1), axis=1)
    m = n - 1
    ci, cj, ck = np.indices((m, m, m))[::-1].reshape(3, -1)
    base = ci + n * (cj + n * ck)
    hexes = (base[:, None] + (_HEX_CORNERS @ np.array([1, n, n * n]))[None, :]).astype(np.int64)
    h = 2.0 / m
    # Draw for every node, interior or not, so a node's offset depends only on seed and n.
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=points.shape)
    direction /= np.maximum(np.linalg.norm(direction, axis=1), 1e-300)[:, None]
    radius = j * h * rng.uniform(size=len(points)) ** (1.0 / 3.0)
    offsets = direction * (radius * interior)[:, None]
    checks = np.concatenate([hexes[:, _KUHN].reshape(-1, 4), hexes[:, _CORNER_TETS].reshape(-1, 4)])
    # Each round halves the moves around bad cells; with no moves the grid is regular and valid.
    for _ in range(60):
        bad = _signed_volumes(points + offsets, checks) < 0.05 * h**3 / 6.0
        if not bad.any():
            return points + offsets, hexes
        offsets[np.unique(checks[bad])] *= 0.5
    return points, hexes


def demo_density(points):
    """The demo's smooth ``density`` field at ``points`` (N, 3), roughly in [0, 1].

    Three Gaussian blobs plus a thin spherical shell of radius 0.75 whose
    strength varies smoothly over the sphere.

    Examples
    --------
    >>> d = demo_density([[0.0, 0.0, 0.0], [0.4, 0.3, 0.2]])
    >>> d.shape, bool(d[1] > d[0])
    ((2,), True)
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InvalidParameterError(f"points: expected shape (N, 3), got {p.shape}")
    blobs = ((0.40, 0.30, 0.20, 0.22, 0.85),  # centre x, y, z, sigma, height
             (-0.45, -0.20, 0.35, 0.28, 0.70),
             (0.10, -0.40, -0.45, 0.18, 1.00))
    out = np.zeros(len(p))
    for cx, cy, cz, sigma, height in blobs:  # three terms, each vectorized over the points
        r2 = (p[:, 0] - cx) ** 2 + (p[:, 1] - cy) ** 2 + (p[:, 2] - cz) ** 2
        out += height * np.exp(-r2 / (2.0 * sigma * sigma))
    r = np.sqrt(np.einsum("ij,ij->i", p, p))
    modulation = 0.5 + 0.5 * np.sin(6.0 * p[:, 0]) * np.cos(5.0 * p[:, 1] + 3.0 * p[:, 2])
    out += 0.45 * modulation * np.exp(-(((r - 0.75) / 0.05) ** 2))
    return out


def _mesh(points, cells, key):
    # Octant of the cell centroid, as a float field so it renders like any other.
    centroid = points[cells].mean(axis=1)
    region = ((centroid > 0) @ np.array([1, 2, 4])).astype(np.float64)
    return {"points": points, key: cells, "point_data": {"density": demo_density(points)},
            "cell_data": {"region": region}}


def demo_tets(n=None, *, target_tets=200_000, seed=0, jitter=0.3):
    """A conforming tetrahedral mesh of ``[-1, 1]^3`` with a smooth field.

    Each cube of a perturbed ``n x n x n`` point grid is split into 6 tets
    along its main diagonal (Kuhn/Freudenthal), which neighbouring cubes agree
    on, so every interior face is shared by exactly two tets.

    Parameters
    ----------
    n : int, optional
        Points per axis (>= 2); the mesh has ``6 * (n - 1)**3`` tets.  Default:
        the ``n`` whose tet count is closest to ``target_tets``.
    target_tets : int, default 200_000
        Wanted number of tets; ignored when ``n`` is given.
    seed : int, default 0
        Seed of the node perturbation; the same seed gives identical arrays.
    jitter : float, default 0.3
        Largest distance an interior node moves, in grid spacings (0 gives a
        regular grid).  In [0, 0.5).

    Returns
    -------
    dict
        ``"points"`` (N, 3) float64; ``"tetra"`` (M, 4) int64 in VTK order,
        all positively oriented (see :func:`tet_volumes`); ``"point_data"``:
        ``{"density": (N,) float64}`` (see :func:`demo_density`);
        ``"cell_data"``: ``{"region": (M,) float64}``, the octant (0-7) of the
        tet's centroid.

    Examples
    --------
    >>> mesh = demo_tets(4)
    >>> mesh["points"].shape, mesh["tetra"].shape
    ((64, 3), (162, 4))
    >>> round(float(tet_volumes(mesh["points"], mesh["tetra"]).sum()), 9)
    8.0
    """
    if n is None:
        target = _check_int(target_tets, "target_tets", 1)
        r = (target / 6.0) ** (1.0 / 3.0)
        m = min({max(1, math.floor(r)), max(1, math.ceil(r))},
                key=lambda m: abs(6 * m**3 - target))
        n = m + 1
    points, hexes = _grid(n, seed, jitter)
    tetra = hexes[:, _KUHN].reshape(-1, 4)
    return _mesh(points, tetra, "tetra")


def demo_hexes(n=40, *, seed=0, jitter=0.3):
    """A hexahedral mesh of ``[-1, 1]^3`` with the same field as :func:`demo_tets`.

    Parameters
    ----------
    n : int, default 40
        Points per axis (>= 2); the mesh has ``(n - 1)**3`` hexahedra.
    seed, jitter
        As for :func:`demo_tets`.

    Returns
    -------
    dict
        ``"points"`` (N, 3) float64; ``"hexahedron"`` (M, 8) int64 in VTK
        order (bottom face 0-1-2-3 counter-clockwise seen from +z, then the top
        face above it); ``"point_data"`` and ``"cell_data"`` as for :func:`demo_tets`.

    Examples
    --------
    >>> mesh = demo_hexes(3)
    >>> mesh["hexahedron"].shape
    (8, 8)
    >>> mesh["hexahedron"][0].tolist()
    [0, 1, 4, 3, 9, 10, 13, 12]
    """
    points, hexes = _grid(n, seed, jitter)
    return _mesh(points, hexes, "hexahedron")


def demo_grid(n=64, *, seed=0):
    """A uniform grid of ``[-1, 1]^3`` with the same field as :func:`demo_tets`.

    Uniform: every axis is ``numpy.linspace(-1, 1, n)`` (spacing ``2 / (n - 1)``, the
    unperturbed nodes of :func:`demo_tets`, with the ends exactly at -1 and 1), so it
    is what ``RectilinearGrid.uniform((n, n, n), origin=(-1, -1, -1))`` gives up to
    rounding. Rendered by the direct sampler (``sampler="auto"``). Nothing is random.

    Parameters
    ----------
    n : int, default 64
        Nodes per axis (>= 2); the grid has ``(n - 1)**3`` cells.
    seed : int, default 0
        Accepted for the same call signature as the other demos; a uniform grid has
        nothing to perturb, so every seed gives identical arrays.

    Returns
    -------
    hybridvr.rectilinear.RectilinearGrid
        (Not a dict, unlike :func:`demo_tets`.) Point field ``"density"``, shaped
        (n, n, n) and indexed [i, j, k] = (x, y, z) (:func:`demo_density` at the
        nodes), and cell field ``"region"``, (n-1, n-1, n-1) float64: the octant (0-7)
        of each cell's centre, as for :func:`demo_tets`.

    Examples
    --------
    >>> grid = demo_grid(5)
    >>> grid.dims, grid.num_cells, grid.bounds
    ((5, 5, 5), 64, (-1.0, 1.0, -1.0, 1.0, -1.0, 1.0))
    >>> grid.point_data["density"].shape, sorted(set(grid.cell_data["region"].ravel().tolist()))
    ((5, 5, 5), [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    """
    from .rectilinear import RectilinearGrid

    n = _check_int(n, "n", 2)
    _check_int(seed, "seed", 0)
    axis = np.linspace(-1.0, 1.0, n)
    nodes = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1)  # (n, n, n, 3)
    density = demo_density(nodes.reshape(-1, 3)).reshape(n, n, n)
    centre = 0.5 * (axis[:-1] + axis[1:]) > 0
    region = (centre[:, None, None] * 1 + centre[None, :, None] * 2 + centre[None, None, :] * 4).astype(np.float64)
    return RectilinearGrid(axis, axis, axis, point_data={"density": density}, cell_data={"region": region})


def _jittered_stations(lo, hi, count, rng, amount=0.25):
    """`count` increasing stations from lo to hi, interior ones moved by up to `amount` steps."""
    stations = np.linspace(lo, hi, count)
    stations[1:-1] += amount * (hi - lo) / (count - 1) * rng.uniform(-1.0, 1.0, count - 2)
    return stations


def demo_curvilinear(n=(24, 48, 24), *, seed=0):
    """A curvilinear grid of a solid, twisted bulb: a body of revolution about the z axis.

    Node (i, j, k) sits at cylindrical coordinates ``r = s_i R(z_k)``,
    ``theta = 2 pi j / (ntheta - 1) + 0.25 z_k``, ``z_k``, with ``s_0 = 0`` (the
    first node layer is the axis: cells ``i = 0`` collapse onto it, nodes 0 = 3 and
    4 = 7) and ``z_k`` decreasing from 1 to -1, so the (i, j, k) ordering is
    left-handed and every cell is inverted, as in many real grids. The layer
    ``j = ntheta - 1`` repeats ``j = 0`` exactly (the seam). The profile is
    ``R(z) = 0.9 (0.55 + 0.45 cos(pi z / 2))``; interior stations ``s_i`` and
    ``z_k`` are moved at random (seeded) by up to a quarter step.

    Parameters
    ----------
    n : (int, int, int), default (24, 48, 24)
        Nodes (nr, ntheta, nz) along r, theta and z; nr >= 2, ntheta >= 4, nz >= 2.
    seed : int, default 0
        Seed of the station perturbation; the same seed gives identical arrays.

    Returns
    -------
    hybridvr.curvilinear.CurvilinearGrid
        (Not a dict, unlike :func:`demo_tets`.) Point field ``"density"``
        (:func:`demo_density` at the nodes) and cell field ``"region"``, the octant
        (0-7) of each cell's node average.

    Examples
    --------
    >>> grid = demo_curvilinear((4, 9, 5))
    >>> grid.dims, grid.num_cells
    ((4, 9, 5), 96)
    >>> bool((grid.points[0, :, :, :2] == 0).all())  # the axis
    True
    """
    from .curvilinear import CurvilinearGrid

    dims = tuple(n) if isinstance(n, (tuple, list)) else ()
    if len(dims) != 3 or not all(isinstance(d, numbers.Integral) and not isinstance(d, bool) for d in dims) \
            or dims[0] < 2 or dims[1] < 4 or dims[2] < 2:
        raise InvalidParameterError(f"n = {n!r}: must be (nr, ntheta, nz) integers with nr >= 2, ntheta >= 4, nz >= 2")
    nr, nt, nz = (int(d) for d in dims)
    rng = np.random.default_rng(seed)
    s = _jittered_stations(0.0, 1.0, nr, rng)
    z = _jittered_stations(1.0, -1.0, nz, rng)  # decreasing: left-handed
    theta = 2.0 * np.pi * np.arange(nt) / (nt - 1)
    radius = 0.9 * (0.55 + 0.45 * np.cos(0.5 * np.pi * z))
    angle = theta[:, None] + 0.25 * z[None, :]  # (nt, nz)
    rr = s[:, None, None] * radius[None, None, :]  # (nr, 1, nz)
    points = np.stack([rr * np.cos(angle)[None], rr * np.sin(angle)[None],
                       np.broadcast_to(z, (nr, nt, nz))], axis=-1)
    points[:, -1] = points[:, 0]  # close the seam exactly
    points[0, :, :, :2] = 0.0  # exactly on the axis (no -0.0)
    corners = [points[a:a + nr - 1, b:b + nt - 1, c:c + nz - 1] for a, b, c in _HEX_CORNERS]
    centroid = np.mean(corners, axis=0).reshape(-1, 3)
    region = ((centroid > 0) @ np.array([1, 2, 4])).astype(np.float64)
    return CurvilinearGrid(points, point_data={"density": demo_density(points.reshape(-1, 3))},
                           cell_data={"region": region})


# Plummer-like clusters: centre, scale a, share of the points, bulk velocity, spin about z.
_CLUSTERS = (((-0.35, -0.30, 0.10), 0.16, 0.40, (0.3, 0.1, 0.0), 1.5),
             ((0.40, 0.25, -0.20), 0.22, 0.30, (-0.2, 0.0, 0.1), -1.0),
             ((0.10, 0.45, 0.50), 0.08, 0.15, (0.0, -0.3, 0.0), 3.0),
             ((0.05, -0.35, -0.50), 0.10, 0.15, (0.1, 0.2, -0.2), 2.0))


def demo_points(n=100_000, *, seed=0):
    """A point cloud of four Plummer-like clusters inside ``[-1, 1]^3``.

    Each cluster's radii follow the Plummer profile (density proportional to
    ``(1 + r^2 / a^2)^(-5/2)``), truncated where the cluster would leave the box;
    points are drawn from :func:`numpy.random.default_rng` (`seed`) and stored
    cluster by cluster.

    Parameters
    ----------
    n : int, default 100_000
        Number of points (>= 1).
    seed : int, default 0
        The same seed gives identical arrays.

    Returns
    -------
    hybridvr.points.PointCloud
        (Not a dict, unlike :func:`demo_tets`.) ``radius=None`` (estimated when
        rendering); point fields ``"density"``, the smooth sum of the clusters'
        Plummer densities scaled to about 1 at the densest centre, and
        ``"velocity"`` (N, 3): each cluster's bulk velocity plus a spin about z and a
        seeded random dispersion that falls off with radius.

    Examples
    --------
    >>> cloud = demo_points(1000)
    >>> cloud.num_points, cloud.point_data["velocity"].shape
    (1000, (1000, 3))
    >>> bool(max(abs(b) for b in cloud.bounds) <= 1.0)
    True
    """
    from .points import PointCloud

    n = _check_int(n, "n", 1)
    rng = np.random.default_rng(seed)
    centre = np.array([c[0] for c in _CLUSTERS])
    scale = np.array([c[1] for c in _CLUSTERS])
    share = np.array([c[2] for c in _CLUSTERS])
    bulk = np.array([c[3] for c in _CLUSTERS])
    spin = np.array([c[4] for c in _CLUSTERS])
    label = np.repeat(np.arange(len(_CLUSTERS)), rng.multinomial(n, share / share.sum()))
    r_max = 1.0 - np.abs(centre).max(axis=1)
    inside = r_max**3 / (r_max**2 + scale**2) ** 1.5  # Plummer mass fraction within r_max
    u = inside[label] * (1.0 - rng.random(n))  # in (0, inside]: inverse-CDF sampling
    radius = scale[label] / np.sqrt(u ** (-2.0 / 3.0) - 1.0)
    direction = rng.normal(size=(n, 3))
    direction /= np.maximum(np.linalg.norm(direction, axis=1), 1e-300)[:, None]
    offset = radius[:, None] * direction
    positions = np.clip(centre[label] + offset, -1.0, 1.0)
    density = _plummer_density(positions, centre, scale, share) / _plummer_density(centre, centre, scale, share).max()
    swirl = spin[label][:, None] * np.stack([-offset[:, 1], offset[:, 0], np.zeros(n)], axis=1)
    dispersion = 0.1 * (1.0 + (radius / scale[label]) ** 2) ** -0.25
    velocity = bulk[label] + swirl + dispersion[:, None] * rng.normal(size=(n, 3))
    return PointCloud(positions, {"density": density, "velocity": velocity})


def _plummer_density(points, centre, scale, share):
    out = np.zeros(len(points))
    for c, a, m in zip(centre, scale, share):  # four terms, each vectorized over the points
        r2 = np.sum((points - c) ** 2, axis=1)
        out += m / a**3 * (1.0 + r2 / a**2) ** -2.5
    return out


def tet_volumes(points, tetra):
    """Signed volumes of tetrahedra, positive when VTK considers them well oriented.

    The volume is ``det[p1 - p0, p2 - p0, p3 - p0] / 6``: positive when p3 lies
    on the side of triangle (p0, p1, p2) that its right-hand normal points to.

    Parameters
    ----------
    points : array_like, shape (N, 3)
    tetra : array_like of int, shape (M, 4)

    Returns
    -------
    ndarray, shape (M,), float64

    Examples
    --------
    >>> tet_volumes([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 1, 2, 3], [0, 2, 1, 3]])
    array([ 0.16666667, -0.16666667])
    """
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(tetra)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InvalidMeshError(f"points: expected shape (N, 3), got {p.shape}", array="points")
    if t.ndim != 2 or t.shape[1] != 4 or (t.size and not np.issubdtype(t.dtype, np.integer)):
        raise InvalidMeshError(f"tetra: expected (M, 4) integers, got shape {t.shape} of "
                               f"{t.dtype}", array="tetra")
    bad = (t < 0) | (t >= len(p))
    if bad.any():
        i, k = (int(v) for v in np.argwhere(bad)[0])
        raise InvalidMeshError(f"tetra[{i}, {k}] = {int(t[i, k])}, but there are only {len(p)} "
                               "points", array="tetra", index=(i, k), value=int(t[i, k]))
    return _signed_volumes(p, t)


def _signed_volumes(p, t):
    p0 = p[t[:, 0]]
    a, b, c = p[t[:, 1]] - p0, p[t[:, 2]] - p0, p[t[:, 3]] - p0
    return np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
