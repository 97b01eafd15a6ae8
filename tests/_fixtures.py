"""Synthetic cells and meshes, a driver for the rasterizer core, and a vectorized
version of the oracle's containment test (checked against tests/_oracle.py in
tests/test_rasterize.py) so that sample-by-sample comparisons stay fast."""
import itertools
import math
import os
import sys
from dataclasses import dataclass, field

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))

import _oracle  # noqa: E402
from hybridvr import _core  # noqa: E402

TET, HEX, WEDGE, PYRAMID = 10, 12, 13, 14
TYPES = (TET, HEX, WEDGE, PYRAMID)
TYPE_NAMES = {TET: "tet", HEX: "hex", WEDGE: "wedge", PYRAMID: "pyramid"}

UNIT = {
    TET: [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)],
    HEX: [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],
    WEDGE: [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (0, 1, 1)],
    PYRAMID: [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0.5, 0.5, 1)],
}
# A node order that describes the same solid with the opposite orientation.
MIRROR_ORDER = {TET: [0, 2, 1, 3], HEX: [4, 5, 6, 7, 0, 1, 2, 3], WEDGE: [3, 4, 5, 0, 1, 2],
                PYRAMID: [0, 3, 2, 1, 4]}

HEX_CORNERS = np.array(UNIT[HEX], dtype=np.int64)
# Hexahedron faces (VTK order, outward normals) as corner indices.
HEX_FACES = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]


def kuhn_tets():
    """The 6 Kuhn tets of a cube (corner indices), shared main diagonal: conforming."""
    index = {tuple(c): i for i, c in enumerate(HEX_CORNERS.tolist())}
    rows = []
    for perm in itertools.permutations(range(3)):
        path = [np.zeros(3, dtype=int)]
        for axis in perm:
            path.append(path[-1] + np.eye(3, dtype=int)[axis])
        rows.append([index[tuple(p.tolist())] for p in path])
    return rows


# --------------------------------------------------------------------------------------
# Meshes
# --------------------------------------------------------------------------------------
@dataclass
class Mesh:
    points: np.ndarray
    connectivity: np.ndarray
    offsets: np.ndarray
    cell_types: np.ndarray

    @classmethod
    def from_cells(cls, points, cells):
        """cells: list of (vtk type, node ids)."""
        conn = np.array([i for _, ids in cells for i in ids], dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum([len(ids) for _, ids in cells])]).astype(np.int64)
        types = np.array([t for t, _ in cells], dtype=np.uint8)
        return cls(np.ascontiguousarray(points, dtype=np.float64), conn, offsets, types)

    @classmethod
    def single(cls, ctype, points):
        return cls.from_cells(points, [(ctype, list(range(len(points))))])

    @property
    def num_cells(self):
        return len(self.cell_types)

    def cell_nodes(self, i):
        return self.connectivity[self.offsets[i]:self.offsets[i + 1]]

    @property
    def bounds(self):
        lo, hi = self.points.min(axis=0), self.points.max(axis=0)
        return tuple(float(v) for pair in zip(lo, hi) for v in pair)

    def oracle_args(self):
        return self.points, self.connectivity, self.offsets, self.cell_types


def demo_mesh(data, key, ctype):
    cells = np.asarray(data[key], dtype=np.int64)
    return Mesh.from_cells(data["points"], [(ctype, row) for row in cells.tolist()])


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def random_cell(rng, ctype, *, jitter=0.1, inverted="none", thin=None):
    """A random cell: the unit cell with jittered nodes, optionally squashed along z
    (`thin`), rotated, scaled, moved, and optionally inverted by a mirrored node
    order ("order") or by reflected coordinates ("reflect")."""
    pts = np.array(UNIT[ctype], dtype=np.float64)
    pts = pts + rng.uniform(-jitter, jitter, pts.shape)
    if thin is not None:
        pts[:, 2] *= thin
    pts = (pts - pts.mean(axis=0)) @ random_rotation(rng).T * rng.uniform(0.7, 1.4)
    pts = pts + rng.uniform(-0.3, 0.3, 3)
    if inverted == "reflect":
        pts[:, 0] = -pts[:, 0]
    elif inverted == "order":
        pts = pts[MIRROR_ORDER[ctype]]
    elif inverted != "none":
        raise ValueError(inverted)
    return pts


def block_mesh(rng, kind, n=2, *, jitter=0.12, rotate=True):
    """A conforming mesh of an n x n x n block of cubes, every node jittered by up to
    `jitter` cube sizes. kind: "tet" (Kuhn), "hex", "wedge" (2 per cube, same split
    everywhere), "pyramid" (6 per cube around a centre node) or "mixed" (n = 2 only:
    one column of wedges, one of hexes, one of pyramids and one of pyramids split into
    two tets along the diagonal the lexicographic rule picks for their base)."""
    m = n + 1
    axis = np.arange(m, dtype=np.float64)
    z, y, x = np.meshgrid(axis, axis, axis, indexing="ij")
    points = [np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)]
    count = m ** 3

    def gid(i, j, k):
        return i + m * (j + m * k)

    cubes = {}
    for k, j, i in itertools.product(range(n), repeat=3):
        cubes[(i, j, k)] = [gid(i + dx, j + dy, k + dz) for dx, dy, dz in HEX_CORNERS.tolist()]
    centres = {}
    for key, corners in cubes.items():
        centres[key] = count
        count += 1
        points.append(np.array(key, float)[None, :] + 0.5)
    points = np.concatenate(points)
    points = points + rng.uniform(-jitter, jitter, points.shape)
    if rotate:
        points = (points - n / 2) @ random_rotation(rng).T / n
    else:
        points = (points - n / 2) / n

    def column_kind(key):
        if kind != "mixed":
            return kind
        return {(0, 0): "wedge", (1, 0): "hex", (0, 1): "pyramid", (1, 1): "pyramid-tets"}[key[:2]]

    cells = []
    for key, c in cubes.items():
        what = column_kind(key)
        if what == "hex":
            cells.append((HEX, c))
        elif what == "tet":
            cells.extend((TET, [c[q] for q in row]) for row in kuhn_tets())
        elif what == "wedge":
            cells.append((WEDGE, [c[0], c[2], c[1], c[4], c[6], c[5]]))
            cells.append((WEDGE, [c[0], c[3], c[2], c[4], c[7], c[6]]))
        elif what in ("pyramid", "pyramid-tets"):
            apex = centres[key]
            for f in HEX_FACES:
                base = [c[f[0]], c[f[3]], c[f[2]], c[f[1]]]  # apex on the positive side
                if what == "pyramid":
                    cells.append((PYRAMID, base + [apex]))
                else:
                    for tri in _oracle.split_quad(tuple(base), points):
                        cells.append((TET, list(tri) + [apex]))
        else:
            raise ValueError(kind)
    used = sorted({i for _, ids in cells for i in ids})
    remap = -np.ones(len(points), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return Mesh.from_cells(points[used], [(t, remap[ids].tolist()) for t, ids in cells])


# --------------------------------------------------------------------------------------
# Driving the core
# --------------------------------------------------------------------------------------
DEFAULT_TABLE = np.linspace(0.0, 1.0, 16, dtype=np.float32)


@dataclass
class Raster:
    where: np.ndarray     # (K, 3) int32, sorted by (w, h, s)
    values: np.ndarray    # (K, channels) float32
    stats1: dict
    stats3: dict
    deferred: np.ndarray
    store: object
    nearest_filled: int
    keep: list = field(default_factory=list)

    def dense(self, frame):
        """(W, H, S) bool of written samples and (W, H, S, channels) values (NaN empty)."""
        written = np.zeros((frame.width, frame.height, frame.samples), dtype=bool)
        values = np.full(written.shape + (self.values.shape[1],), np.nan, dtype=np.float32)
        w, h, s = self.where.T
        written[w, h, s] = True
        values[w, h, s] = self.values
        return written, values


def rasterize(frame, mesh, fields, per_node, *, large=100, nearest=False, table=DEFAULT_TABLE,
              domain=(0.0, 1.0), opacity_channel=None, first_global_id=0, tiles=None,
              resolve=True):
    fields = [np.ascontiguousarray(f, dtype=np.float64) for f in fields]
    camera_points = np.ascontiguousarray(frame.world_to_camera(mesh.points))
    arrays = _core.MeshArrays(camera_points, mesh.points, mesh.connectivity, mesh.offsets,
                              mesh.cell_types, fields, list(per_node))
    store = _core.SampleStore(frame.width, frame.height, frame.samples, len(fields))
    core_frame = frame.core
    if opacity_channel is None:
        opacity_channel = len(fields) - 1
    deferred, stats1, _ = _core.rasterize_stage1(store, arrays, core_frame, large, nearest,
                                              np.ascontiguousarray(table, dtype=np.float32),
                                              domain, opacity_channel, first_global_id)
    if tiles is None:
        tiles = np.arange(store.num_tiles, dtype=np.int32)
    stats3 = _core.rasterize_stage3(store, arrays, core_frame, deferred, tiles)
    if isinstance(stats3, tuple):  # (wrote per deferred element, stats), as render.py uses it
        wrote, stats3 = stats3
        if nearest:  # a deferred element can contain no sample too
            _core.add_nearest_candidates(store, arrays, core_frame, deferred[wrote == 0],
                                         np.ascontiguousarray(table, dtype=np.float32), domain,
                                         opacity_channel, first_global_id)
    filled = store.resolve_candidates() if (nearest and resolve) else 0
    where, values = store.sample_list()
    order = np.lexsort((where[:, 2], where[:, 1], where[:, 0]))
    return Raster(where[order], values[order], stats1, stats3, deferred, store, filled,
                  [arrays, fields, camera_points])


def sample_grid(frame):
    """World positions (W*H*S, 3) of every sample and its (w, h, s) index, w slowest."""
    w, h, s = np.meshgrid(np.arange(frame.width), np.arange(frame.height),
                          np.arange(frame.samples), indexing="ij")
    w, h, s = w.ravel(), h.ravel(), s.ravel()
    return frame.sample_points(w, h, s), np.stack([w, h, s], axis=1)


# --------------------------------------------------------------------------------------
# Vectorized oracle (same math as _oracle.classify / locate_samples, over many samples)
# --------------------------------------------------------------------------------------
def _segment_distance(x, a, b):
    ab = b - a
    denom = float(np.dot(ab, ab))
    if denom == 0:
        u = np.zeros(len(x))
    else:
        u = np.clip((x - a) @ ab / denom, 0.0, 1.0)
    return np.linalg.norm(x - (a + u[:, None] * ab), axis=1)


def _triangle_distance(x, tri):
    a, b, c = tri
    edges = np.minimum(np.minimum(_segment_distance(x, a, b), _segment_distance(x, b, c)),
                       _segment_distance(x, c, a))
    n = np.cross(b - a, c - a)
    nn = np.linalg.norm(n)
    if not nn > 0:
        return edges
    n = n / nn
    h = (x - a) @ n
    q = x - h[:, None] * n
    inside = np.ones(len(x), dtype=bool)
    for v0, v1 in [(a, b), (b, c), (c, a)]:
        inside &= np.cross(v1 - v0, q - v0) @ n >= 0
    return np.where(inside, np.abs(h), edges)


def _winding(tris, x):
    total = np.zeros(len(x))
    for tri in tris:
        a, b, c = tri[0] - x, tri[1] - x, tri[2] - x
        la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
        det = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, c) * lb
               + np.einsum("ij,ij->i", b, c) * la)
        total += 2.0 * np.arctan2(det, den)
    return total / (4.0 * math.pi)


def classify_many(tris, x, boundary_tol=1e-9):
    """Codes per point: 1 in, 0 out, -1 boundary (like _oracle.classify)."""
    x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
    dist = np.full(len(x), np.inf)
    for tri in tris:
        dist = np.minimum(dist, _triangle_distance(x, tri))
    inside = np.abs(_winding(tris, x)) > 0.5
    return np.where(dist <= boundary_tol, -1, np.where(inside, 1, 0))


def locate(mesh, samples, *, point_values=None, cell_values=None, boundary_tol=1e-9):
    """Same contract as _oracle.locate_samples (owner codes -1, -2, -3, >= 0)."""
    samples = np.asarray(samples, dtype=np.float64).reshape(-1, 3)
    count = np.zeros(len(samples), dtype=np.int64)
    last = np.full(len(samples), -1, dtype=np.int64)
    near = np.zeros(len(samples), dtype=bool)
    for i in range(mesh.num_cells):
        ctype = int(mesh.cell_types[i])
        X = mesh.points[mesh.cell_nodes(i)]
        lo, hi = X.min(axis=0), X.max(axis=0)
        tris = _oracle.cell_triangles(ctype, X)
        diag = np.linalg.norm(hi - lo)
        if diag == 0 or abs(_oracle.signed_volume(tris - lo)) <= 1e-12 * diag ** 3:
            continue
        sel = np.flatnonzero(np.all((samples >= lo - boundary_tol) & (samples <= hi + boundary_tol),
                                    axis=1))
        if not len(sel):
            continue
        code = classify_many(tris, samples[sel], boundary_tol)
        count[sel[code == 1]] += 1
        last[sel[code == 1]] = i
        near[sel[code == -1]] = True
    owner = np.where(count > 1, -2, np.where(near, -3, np.where(count == 1, last, -1)))
    values = np.full(len(samples), np.nan)
    for q in np.flatnonzero(owner >= 0):
        i = owner[q]
        if cell_values is not None:
            values[q] = float(cell_values[i])
        elif point_values is not None:
            ids = mesh.cell_nodes(i)
            values[q] = _oracle.interpolate_in_cell(int(mesh.cell_types[i]), mesh.points[ids],
                                                    np.asarray(point_values, float)[ids], samples[q])
    return owner, values


def centroid_cones_consistent(ctype, pts):
    """True when every cone from the node average to a (split) face triangle has the
    orientation of the whole cell, i.e. the cell is star-shaped about its node average
    as seen through its face triangles. See test_rasterize's known-bug test."""
    pts = np.asarray(pts, dtype=np.float64)
    tris = _oracle.cell_triangles(ctype, pts)
    c = pts.mean(axis=0)
    vols = np.array([np.dot(t[0] - c, np.cross(t[1] - c, t[2] - c)) for t in tris])
    diag = np.linalg.norm(pts.max(axis=0) - pts.min(axis=0))
    return bool(np.all(vols * np.sign(vols.sum()) >= -1e-12 * diag ** 3))


def mesh_cones_consistent(mesh):
    return all(centroid_cones_consistent(int(mesh.cell_types[i]), mesh.points[mesh.cell_nodes(i)])
               for i in range(mesh.num_cells))


def paper_frame(width=16, height=16, samples=16):
    """A parallel frame whose screen space is world space shifted and flipped:
    world (x, y, z) = (X - (W/2 - 0.5), (H/2 - 0.5) - Y, 9 - D) exactly, with unit
    sample spacing (parallel_scale = H/2, W = H). Returns (frame, screen_to_world)."""
    from hybridvr import Camera

    if width != height:
        raise ValueError("square images only")
    camera = Camera((0.0, 0.0, 10.0), (0.0, 0.0, 0.0), view_up=(0.0, 1.0, 0.0),
                    parallel_projection=True, parallel_scale=height / 2.0,
                    clipping_range=(0.5, 0.5 + samples))
    frame = camera.frame((-1.0, 1.0, -1.0, 1.0, -1.0, 1.0), width, height, samples)
    cx, cy = width / 2.0 - 0.5, height / 2.0 - 0.5

    def screen_to_world(screen):
        screen = np.asarray(screen, dtype=np.float64)
        return np.stack([screen[..., 0] - cx, cy - screen[..., 1], 9.0 - screen[..., 2]], axis=-1)

    return frame, screen_to_world
