"""Slow, plain numpy reference ("oracle") for point location in unstructured meshes.

Everything here is written for clarity, not speed: Python loops over samples and
cells, no acceleration structure except a bounding-box skip.

Owner codes returned by :func:`locate_samples`:
    >= 0  index of the single cell that strictly contains the sample
    -1    no cell contains the sample
    -2    more than one cell strictly contains the sample
    -3    the sample lies within ``boundary_tol`` of some cell's surface (tests ignore it)
"""
import math

import numpy as np

VTK_TETRA, VTK_HEXAHEDRON, VTK_WEDGE, VTK_PYRAMID = 10, 12, 13, 14

NODE_COUNT = {VTK_TETRA: 4, VTK_HEXAHEDRON: 8, VTK_WEDGE: 6, VTK_PYRAMID: 5}

# Faces as local node indices, VTK order.  Quads are split later (see split_quad).
FACES = {
    VTK_TETRA: [(0, 1, 3), (1, 2, 3), (2, 0, 3), (0, 2, 1)],
    VTK_HEXAHEDRON: [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4),
                     (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)],
    VTK_WEDGE: [(0, 1, 2), (3, 5, 4), (0, 3, 4, 1), (1, 4, 5, 2), (2, 5, 3, 0)],
    VTK_PYRAMID: [(0, 3, 2, 1), (0, 1, 4), (1, 2, 4), (2, 3, 4), (3, 0, 4)],
}

# Parametric start point for the Newton inversion.
PCENTER = {
    VTK_TETRA: (0.25, 0.25, 0.25),
    VTK_HEXAHEDRON: (0.5, 0.5, 0.5),
    VTK_WEDGE: (1.0 / 3.0, 1.0 / 3.0, 0.5),
    VTK_PYRAMID: (0.5, 0.5, 0.2),
}


# --------------------------------------------------------------------------
# Shape functions and their derivatives (rows: nodes, columns: d/dr, d/ds, d/dt)
# --------------------------------------------------------------------------
def shape_functions(cell_type, p):
    r, s, t = p
    if cell_type == VTK_TETRA:
        return np.array([1 - r - s - t, r, s, t])
    if cell_type == VTK_HEXAHEDRON:
        return np.array([(1 - r) * (1 - s) * (1 - t), r * (1 - s) * (1 - t),
                         r * s * (1 - t), (1 - r) * s * (1 - t),
                         (1 - r) * (1 - s) * t, r * (1 - s) * t,
                         r * s * t, (1 - r) * s * t])
    if cell_type == VTK_WEDGE:
        tri = [1 - r - s, r, s]
        return np.array([tri[0] * (1 - t), tri[1] * (1 - t), tri[2] * (1 - t),
                         tri[0] * t, tri[1] * t, tri[2] * t])
    if cell_type == VTK_PYRAMID:
        return np.array([(1 - r) * (1 - s) * (1 - t), r * (1 - s) * (1 - t),
                         r * s * (1 - t), (1 - r) * s * (1 - t), t])
    raise ValueError(f"unsupported cell type {cell_type}")


def shape_derivatives(cell_type, p):
    r, s, t = p
    if cell_type == VTK_TETRA:
        return np.array([[-1, -1, -1], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    if cell_type == VTK_HEXAHEDRON:
        out = []
        for (a, b, c) in [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
                          (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]:
            fr, dr = (r, 1.0) if a else (1 - r, -1.0)
            fs, ds = (s, 1.0) if b else (1 - s, -1.0)
            ft, dt = (t, 1.0) if c else (1 - t, -1.0)
            out.append([dr * fs * ft, fr * ds * ft, fr * fs * dt])
        return np.array(out)
    if cell_type == VTK_WEDGE:
        tri = [1 - r - s, r, s]
        dtri = [(-1.0, -1.0), (1.0, 0.0), (0.0, 1.0)]
        out = []
        for ft, dt in [(1 - t, -1.0), (t, 1.0)]:
            for i in range(3):
                out.append([dtri[i][0] * ft, dtri[i][1] * ft, tri[i] * dt])
        return np.array(out)
    if cell_type == VTK_PYRAMID:
        return np.array([
            [-(1 - s) * (1 - t), -(1 - r) * (1 - t), -(1 - r) * (1 - s)],
            [(1 - s) * (1 - t), -r * (1 - t), -r * (1 - s)],
            [s * (1 - t), r * (1 - t), -r * s],
            [-s * (1 - t), (1 - r) * (1 - t), -(1 - r) * s],
            [0.0, 0.0, 1.0]])
    raise ValueError(f"unsupported cell type {cell_type}")


def forward_map(cell_type, cell_points, p):
    """World position of parametric point p."""
    return shape_functions(cell_type, p) @ np.asarray(cell_points, float)


def invert_map(cell_type, cell_points, x, max_iter=200):
    """Parametric coordinates p with forward_map(p) == x, by damped Newton."""
    X = np.asarray(cell_points, float)
    x = np.asarray(x, float)
    size = np.linalg.norm(X.max(axis=0) - X.min(axis=0))
    tol = 1e-14 * max(size, np.abs(X).max(), 1e-300)
    p = np.array(PCENTER[cell_type], float)
    for _ in range(max_iter):
        residual = forward_map(cell_type, X, p) - x
        if np.linalg.norm(residual) <= tol:
            return p
        J = X.T @ shape_derivatives(cell_type, p)  # J[i, j] = d x_i / d p_j
        step = np.linalg.lstsq(J, -residual, rcond=None)[0]
        biggest = np.abs(step).max()
        if biggest > 0.5:  # clamp large steps
            step *= 0.5 / biggest
        p = p + step
    residual = forward_map(cell_type, X, p) - x
    if np.linalg.norm(residual) <= 1e3 * tol:
        return p
    raise RuntimeError(f"Newton did not converge (type {cell_type}, x={x}, "
                       f"residual {np.linalg.norm(residual):.3e})")


def interpolate_in_cell(cell_type, cell_points, node_values, x):
    """Isoparametric interpolation of node_values at world point x."""
    p = invert_map(cell_type, cell_points, x)
    return float(shape_functions(cell_type, p) @ np.asarray(node_values, float))


# --------------------------------------------------------------------------
# Containment geometry
# --------------------------------------------------------------------------
def split_quad(quad, coords):
    """Two triangles of quad (4 node ids, cyclic), split along the diagonal
    through the lexicographically smallest (x, then y, then z) vertex."""
    a, b, c, d = quad
    keys = [tuple(coords[n]) for n in quad]
    smallest = min(range(4), key=lambda i: keys[i])  # first one on ties
    if smallest in (0, 2):  # diagonal a-c
        return [(a, b, c), (a, c, d)]
    return [(a, b, d), (b, c, d)]  # diagonal b-d


def surface_triangles(faces, coords):
    """(T, 3, 3) array of triangle vertex coordinates for a list of faces
    (tuples of indices into coords)."""
    coords = np.asarray(coords, float)
    tris = []
    for face in faces:
        if len(face) == 3:
            tris.append(tuple(face))
        elif len(face) == 4:
            tris.extend(split_quad(face, coords))
        else:
            raise ValueError(f"face with {len(face)} nodes")
    return np.array([[coords[i] for i in tri] for tri in tris], float)


def cell_triangles(cell_type, cell_points):
    return surface_triangles(FACES[cell_type], cell_points)


def winding_number(tris, x):
    """Generalized winding number of the closed triangle surface around x
    (sum of signed solid angles / 4 pi, Van Oosterom & Strackee)."""
    total = 0.0
    for tri in tris:
        a, b, c = tri[0] - x, tri[1] - x, tri[2] - x
        la, lb, lc = np.linalg.norm(a), np.linalg.norm(b), np.linalg.norm(c)
        det = np.dot(a, np.cross(b, c))
        den = la * lb * lc + np.dot(a, b) * lc + np.dot(a, c) * lb + np.dot(b, c) * la
        total += 2.0 * math.atan2(det, den)
    return total / (4.0 * math.pi)


def signed_volume(tris):
    """Volume enclosed by the triangle surface (sign depends on orientation)."""
    return sum(np.dot(t[0], np.cross(t[1], t[2])) for t in tris) / 6.0


def point_segment_distance(x, a, b):
    ab = b - a
    denom = np.dot(ab, ab)
    u = 0.0 if denom == 0 else min(max(np.dot(x - a, ab) / denom, 0.0), 1.0)
    return np.linalg.norm(x - (a + u * ab))


def point_triangle_distance(x, tri):
    a, b, c = tri
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n)
    if nn > 0:
        n = n / nn
        h = np.dot(x - a, n)
        q = x - h * n  # projection onto the plane
        inside = all(np.dot(np.cross(v1 - v0, q - v0), n) >= 0
                     for v0, v1 in [(a, b), (b, c), (c, a)])
        if inside:
            return abs(h)
    return min(point_segment_distance(x, a, b), point_segment_distance(x, b, c),
               point_segment_distance(x, c, a))


def classify(tris, x, boundary_tol=1e-9):
    """'in', 'out' or 'boundary' for point x and a closed triangle surface."""
    if min(point_triangle_distance(x, t) for t in tris) <= boundary_tol:
        return "boundary"
    return "in" if abs(winding_number(tris, x)) > 0.5 else "out"


# --------------------------------------------------------------------------
# Public entry points
# --------------------------------------------------------------------------
def locate_samples(points, connectivity, offsets, cell_types, sample_points, *,
                   point_values=None, cell_values=None, boundary_tol=1e-9):
    points = np.asarray(points, float)
    connectivity = np.asarray(connectivity, np.int64)
    offsets = np.asarray(offsets, np.int64)
    cell_types = np.asarray(cell_types)
    samples = np.asarray(sample_points, float).reshape(-1, 3)
    if point_values is not None and cell_values is not None:
        raise ValueError("give point_values or cell_values, not both")
    if len(offsets) != len(cell_types) + 1:
        raise ValueError("offsets must have one more entry than cell_types")

    # Per cell: node ids, bounding box, surface triangles (None = degenerate).
    cells = []
    for i, ctype in enumerate(cell_types):
        ids = connectivity[offsets[i]:offsets[i + 1]]
        if len(ids) != NODE_COUNT[int(ctype)]:
            raise ValueError(f"cell {i}: type {ctype} needs {NODE_COUNT[int(ctype)]} nodes")
        X = points[ids]
        lo, hi = X.min(axis=0), X.max(axis=0)
        tris = cell_triangles(int(ctype), X)
        diag = np.linalg.norm(hi - lo)
        if diag == 0 or abs(signed_volume(tris - lo)) <= 1e-12 * diag ** 3:
            tris = None  # ~zero volume: contains nothing
        cells.append((int(ctype), ids, lo - boundary_tol, hi + boundary_tol, tris))

    owner = np.full(len(samples), -1, np.int64)
    values = np.full(len(samples), np.nan)
    for q, x in enumerate(samples):
        inside, near = [], False
        for i, (ctype, ids, lo, hi, tris) in enumerate(cells):
            if tris is None or np.any(x < lo) or np.any(x > hi):
                continue
            where = classify(tris, x, boundary_tol)
            if where == "in":
                inside.append(i)
            elif where == "boundary":
                near = True
        if len(inside) > 1:
            owner[q] = -2
        elif near:
            owner[q] = -3
        elif len(inside) == 1:
            owner[q] = inside[0]

        i = owner[q]
        if i >= 0:
            ctype, ids = cells[i][0], cells[i][1]
            if cell_values is not None:
                values[q] = float(cell_values[i])
            elif point_values is not None:
                values[q] = interpolate_in_cell(ctype, points[ids],
                                                np.asarray(point_values, float)[ids], x)
    return owner, values


def linear_field(points, a=0.25, b=(1.0, -2.0, 0.5)):
    """a + b . x for each row of points."""
    return a + np.asarray(points, float) @ np.asarray(b, float)
