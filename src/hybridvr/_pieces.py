"""How one rank's piece is sampled: one :class:`PieceSampler` per sampler, with the same steps.

Every sampler reads its piece's fields through ``_sampled_fields.sampled_fields``
(infinite values replaced by finite stand-ins; ``values_inf`` counts them), turns its piece into work items (elements for rasterization, bricks of
cells for the direct path, kernel points for the kernel sampler) and implements the
methods of :class:`PieceSampler`; :class:`hybridvr._scheme.RankFrame` runs them around
the exchange, whatever the sampler. ``MeshPiece`` rasterizes cells, ``GridPiece``
samples a rectilinear grid directly, ``KernelPiece`` spreads points (or element centres)
over their kernels. docs/architecture.md "Adding a sampler" says what a new one writes.
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import numpy as np

from . import _core
from ._kernel import element_kernel_points
from .parallel import partition
from ._sampled_fields import sampled_fields
from .points import PointCloud

#: Deferred cells probed a batch (MeshPiece.probe): their tets' corners stay small.
PROBE_CELLS = 1 << 15


class Received(NamedTuple):
    """Deferred items received from another rank (:meth:`PieceSampler.unpack`): the
    sampler's own container of them (core arrays), and how many items it holds."""

    items: object
    count: int


class PieceSampler(abc.ABC):
    """The steps of one sampler on one rank's piece (items: its units of work).

    A subclass is constructed as ``Sampler(piece, scene, first_global_id)`` (the piece as
    :func:`hybridvr.render` hands it over, the :class:`hybridvr._scheme.Scene`, the
    global id of the piece's first cell) and sets ``deferred`` in :meth:`stage1`.
    Footprints are screen boxes (n, 7) int64: x0, x1, y0, y1, d0, d1, lattice points.
    """

    #: Whether the sampler implements the nearest rule (:meth:`stage3` and
    #: :meth:`add_nearest_candidates`); with False, stage 3 is always fused with compositing.
    supports_nearest = False
    #: int64 indices of the items stage 1 deferred to stage 3 (set by :meth:`stage1`).
    deferred: np.ndarray

    @property
    @abc.abstractmethod
    def num_items(self):
        """The number of work items of the piece (int)."""

    @abc.abstractmethod
    def all_footprints(self, step=1):
        """Footprints (n, 7) of every `step`-th item (for the memory guard)."""

    @abc.abstractmethod
    def stage1(self, store, stats, threshold):
        """Samples the items whose footprint holds at most `threshold` lattice points into
        `store`, adds the counters to `stats` and keeps the others in ``deferred``."""

    @abc.abstractmethod
    def footprints(self):
        """Footprints (n, 7) of the deferred items (for the image partition)."""

    @abc.abstractmethod
    def packet(self, which):
        """The deferred items ``deferred[which]`` as a self-contained message: a dict of
        numpy arrays whose keys no other sampler uses."""

    @abc.abstractmethod
    def unpack(self, message):
        """The :class:`Received` items of a message (one :meth:`packet`), or None when it
        holds none of this sampler's."""

    @abc.abstractmethod
    def works(self, received):
        """Own deferred and `received` ([(source rank, Received)]) items as a list of core
        stage-3 works, for stage 3 fused with compositing (``_core.stage3_composite``),
        which skips rays that are done."""

    @abc.abstractmethod
    def probe(self, footprints, grid, out):
        """Adds the probe-ray arrays of the deferred items (their `footprints`) into `out`
        (hybridvr.parallel.partition.ProbeGrid): for each ray and depth bin the slices
        inside the items and their optical depth (``grid.deposit`` or
        ``partition.cast_tets``); items that overlap (kernel spheres) add slices x value
        and -ln miss probabilities instead (``deposit(..., kappa_of=None)``)."""

    def stage3(self, store, own_tiles, received, stats):
        """The nearest rule's stage 3 (only where supports_nearest): own and received
        items sampled over `own_tiles` before compositing; returns (wrote flags of own
        deferred items, {source: wrote flags of its items})."""
        raise NotImplementedError(f"{type(self).__name__} has no nearest rule (supports_nearest is False)")

    def add_nearest_candidates(self, store, elements):
        """The nearest rule's candidates of the deferred items `elements` that wrote no
        sample (only where supports_nearest)."""
        raise NotImplementedError(f"{type(self).__name__} has no nearest rule (supports_nearest is False)")


def _count(stats, core_stats, stage):
    for key in ("elements_sampled", "elements_deferred", "elements_skipped_degenerate", "elements_culled",
                "elements_transparent"):
        stats[key] += core_stats.get(key, 0)
    stats["samples_" + stage] += core_stats["samples_written"]
    stats["samples_overlapping"] += core_stats.get("overlapping_writes", 0)


def _mesh_arrays(camera_points, world_points, connectivity, offsets, cell_types, fields):
    return _core.MeshArrays(np.ascontiguousarray(camera_points), np.ascontiguousarray(world_points),
                            np.ascontiguousarray(connectivity), np.ascontiguousarray(offsets),
                            np.ascontiguousarray(cell_types), [np.ascontiguousarray(v) for v, _ in fields],
                            [per_node for _, per_node in fields])


class MeshPiece(PieceSampler):
    """An unstructured piece, rasterized (PAPER "Sampler 1"); items are its cells."""

    supports_nearest = True

    def __init__(self, piece, scene, first_global_id):
        self.piece, self.scene, self.first_global_id = piece, scene, first_global_id
        self.fields, self.values_inf = sampled_fields(piece, scene)
        self.camera_points = scene.frame.world_to_camera(piece.points)
        self.mesh = _mesh_arrays(self.camera_points, piece.points, piece.connectivity, piece.offsets,
                                 piece.cell_types, self.fields)

    @property
    def num_items(self):
        return self.piece.num_cells

    def all_footprints(self, step=1):
        return _core.element_footprints(self.mesh, self.scene.core_frame, np.arange(0, self.num_items, step))

    def stage1(self, store, stats, threshold):
        s = self.scene
        self.deferred, core_stats, self._deferred_footprints = _core.rasterize_stage1(
            store, self.mesh, s.core_frame, threshold, s.nearest, s.tables.opacity_table,
            s.tables.opacity_domain, s.opacity_channel, self.first_global_id, skip_transparent=True)
        _count(stats, core_stats, "stage1")

    def footprints(self):
        return self._deferred_footprints

    def packet(self, which):
        """The deferred elements `which` as a self-contained mesh: camera and world
        points (the camera ones as computed here, so every rank samples identical bits)."""
        cells = self.deferred[which]
        offsets = self.piece.offsets
        starts, stops = offsets[cells], offsets[cells + 1]
        lengths = stops - starts
        positions = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths) + np.repeat(starts, lengths)
        used = self.piece.connectivity[positions]
        # The nodes the cells use, in node order, and each use's index among them: a mark
        # per piece node (linear; np.unique would sort or hash millions of entries).
        marked = np.zeros(self.piece.num_points, dtype=bool)
        marked[used] = True
        nodes = np.flatnonzero(marked)
        local = (np.cumsum(marked) - 1)[used]
        packet = {
            "el_camera": self.camera_points[nodes], "el_world": self.piece.points[nodes],
            "el_connectivity": local.astype(np.int64).ravel(),
            "el_offsets": np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
            "el_types": self.piece.cell_types[cells],
        }
        for c, (values, per_node) in enumerate(self.fields):
            packet[f"el_field{c}"] = values[nodes] if per_node else values[cells]
        return packet

    def unpack(self, message):
        if "el_types" not in message:
            return None
        fields = [(message[f"el_field{c}"], per_node) for c, (_, per_node) in enumerate(self.fields)]
        mesh = _mesh_arrays(message["el_camera"], message["el_world"], message["el_connectivity"],
                            message["el_offsets"], message["el_types"], fields)
        return Received(mesh, len(message["el_types"]))

    def stage3(self, store, own_tiles, received, stats):
        """Returns (wrote flags of own deferred elements, {source: wrote flags of its elements})."""
        frame = self.scene.core_frame
        wrote_own, core_stats = _core.rasterize_stage3(store, self.mesh, frame, self.deferred, own_tiles)
        _count(stats, core_stats, "stage3")
        replies = {}
        for source, (mesh, count) in received:
            wrote, core_stats = _core.rasterize_stage3(store, mesh, frame, np.arange(count, dtype=np.int64), own_tiles)
            _count(stats, core_stats, "stage3")
            replies[source] = wrote
        return wrote_own.astype(bool), replies

    def works(self, received):
        frame = self.scene.core_frame
        return [_core.raster_work(self.mesh, frame, self.deferred, self._deferred_footprints)] + \
            [_core.raster_work(mesh, frame, np.arange(count, dtype=np.int64)) for _, (mesh, count) in received]

    def probe(self, footprints, grid, out):
        """Probe rays through the deferred cells, cut into the tets the rasterizer slices
        them into (``_core.element_tets``; the cast is the core's probe_tets)."""
        spans, count = grid.ray_spans(footprints)
        hit = np.flatnonzero(count)  # deferred items with a probe ray in their box
        # Millions of elements a rank (10 M tets on 2 ranks): every k-th hit, counted k
        # times, predicts the per-tile work as well (each ray still crosses 64+ of them) for
        # a k-th of the numpy work.
        step = max(1, len(hit) // (partition.PROBED_ITEMS_PER_RAY * grid.rays_x * grid.rays_y))
        weight = len(hit) / max(1, len(hit[::step]))
        hit = hit[::step]
        channel = self.scene.opacity_channel
        per_node = self.fields[channel][1]
        for first in range(0, len(hit), PROBE_CELLS):  # bounds the tets' memory (12 a hexahedron)
            cells = hit[first:first + PROBE_CELLS]
            tet_cell, corners, values = _core.element_tets(self.mesh, self.deferred[cells], channel)
            owner = cells[tet_cell]  # index into deferred
            partition.cast_tets(corners.transpose(2, 1, 0), values.T if per_node else values[:, :1].T,
                                spans[:, owner], count[owner], grid, out, weight)

    def add_nearest_candidates(self, store, elements):
        s = self.scene
        _core.add_nearest_candidates(store, self.mesh, s.core_frame, elements, s.tables.opacity_table,
                                     s.tables.opacity_domain, s.opacity_channel, self.first_global_id)


class GridPiece(PieceSampler):
    """A rectilinear grid block, sampled directly; items are bricks of cells."""

    supports_nearest = False

    def __init__(self, piece, scene, first_global_id):
        self.scene = scene
        reference, hi = scene.reference, np.asarray(scene.bounds[1::2])
        # Node coordinates relative to the scene's reference point, like the rays.
        self.axes = [np.ascontiguousarray(a - r) for a, r in zip(piece.axes, reference)]
        # The grid's far faces belong to the blocks that reach them (half-open elsewhere).
        self.closed = [bool(a[-1] == h) for a, h in zip(piece.axes, hi)]
        fields, self.values_inf = sampled_fields(piece, scene)
        # The core reads float64 and float32 values as they are (no float64 copy of a
        # float32 grid); other dtypes (float16, longdouble) are converted.
        self.fields = [(v if v.dtype in (np.float32, np.float64) else v.astype(np.float64), p) for v, p in fields]
        self.grid = _core.GridArrays(*self.axes, [v for v, _ in self.fields], [p for _, p in self.fields], self.closed)
        self.cells = [len(a) - 1 for a in self.axes]

    @property
    def num_items(self):
        return len(_core.grid_brick_ranges(self.grid))

    def all_footprints(self, step=1):
        bricks = np.arange(0, self.num_items, step)
        return _core.brick_footprints(self.grid, self.scene.core_frame, self.scene.world_basis, bricks)

    def stage1(self, store, stats, threshold):
        s = self.scene
        self.deferred, core_stats = _core.direct_stage1(store, self.grid, s.core_frame, s.world_basis, threshold,
                                                        s.tables.opacity_table, s.tables.opacity_domain,
                                                        s.opacity_channel, skip_transparent=True)
        _count(stats, core_stats, "stage1")

    def footprints(self):
        return _core.brick_footprints(self.grid, self.scene.core_frame, self.scene.world_basis, self.deferred)

    def packet(self, which):
        """The deferred bricks `which`: their cell counts, far-face flags, node
        coordinates and field blocks, concatenated."""
        ranges = _core.grid_brick_ranges(self.grid)[self.deferred[which]]
        cells = ranges[:, 1::2] - ranges[:, 0::2]
        closed = np.array([[self.closed[a] and r[2 * a + 1] == self.cells[a] for a in range(3)] for r in ranges])
        packet = {"gr_cells": cells.astype(np.int64), "gr_closed": closed.reshape(-1, 3),
                  "gr_axes": np.concatenate([self.axes[a][r[2 * a]:r[2 * a + 1] + 1] for r in ranges for a in range(3)])}
        for c, (values, per_node) in enumerate(self.fields):
            extra = 1 if per_node else 0
            packet[f"gr_field{c}"] = np.concatenate([
                values[r[0]:r[1] + extra, r[2]:r[3] + extra, r[4]:r[5] + extra].ravel() for r in ranges])
        return packet

    def unpack(self, message):
        if "gr_cells" not in message:
            return None
        grids, axis_at, field_at = [], 0, [0] * len(self.fields)
        for cells, closed in zip(message["gr_cells"], message["gr_closed"]):
            axes = []
            for n in cells:
                axes.append(message["gr_axes"][axis_at:axis_at + n + 1])
                axis_at += n + 1
            fields = []
            for c, (_, per_node) in enumerate(self.fields):
                shape = tuple(int(n) + (1 if per_node else 0) for n in cells)
                size = int(np.prod(shape))
                fields.append(message[f"gr_field{c}"][field_at[c]:field_at[c] + size].reshape(shape))
                field_at[c] += size
            grids.append(_core.GridArrays(*axes, fields, [p for _, p in self.fields], [bool(v) for v in closed]))
        return Received(grids, len(grids))

    def works(self, received):
        grids = [self.grid] + [g for _, (brick_grids, _) in received for g in brick_grids]
        bricks = [self.deferred] + [None] * (len(grids) - 1)
        return [_core.direct_work(grids, bricks, self.scene.core_frame, self.scene.world_basis)]


    def probe(self, footprints, grid, out):
        """Probe rays through the deferred bricks (boxes), each at one value: the one at
        the middle of the ray's segment inside it."""
        ranges = _core.grid_brick_ranges(self.grid)[self.deferred]
        axes = self.axes
        lo = np.column_stack([axes[a][ranges[:, 2 * a]] for a in range(3)])
        hi = np.column_stack([axes[a][ranges[:, 2 * a + 1]] for a in range(3)])
        values, _ = self.fields[self.scene.opacity_channel]  # node or cell values: both (i, j, k)-indexed
        eye, right, up, forward = self.scene.world_basis
        for item, ray in grid.pairs(*grid.ray_spans(footprints)):
            origin = eye + grid.x0[ray, None] * right + grid.y0[ray, None] * up
            direction = grid.dx[ray, None] * right + grid.dy[ray, None] * up + forward
            with np.errstate(divide="ignore", invalid="ignore"):
                t0 = (lo[item] - origin) / direction
                t1 = (hi[item] - origin) / direction
            parallel = direction == 0
            inside = (origin >= lo[item]) & (origin <= hi[item])
            t_near = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t0, t1))
            t_far = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t0, t1))
            z_lo, z_hi = t_near.max(axis=1), t_far.min(axis=1)
            # The value at the segment's middle (nearest cell or lower node), constant along it.
            z_mid = 0.5 * (np.maximum(z_lo, self.scene.frame.near) + np.minimum(z_hi, self.scene.frame.far))
            point = origin + np.nan_to_num(z_mid)[:, None] * direction
            index = [np.clip(np.searchsorted(axes[a], point[:, a], side="right") - 1, 0,
                             values.shape[a] - 1) for a in range(3)]
            value = np.asarray(values[index[0], index[1], index[2]], dtype=np.float64)
            grid.deposit(out, ray, z_lo, z_hi, np.zeros(len(item)), value, grid.kappa_of)


class KernelPiece(PieceSampler):
    """Points or elements, sampled by their kernels (PAPER "Sampler 2"); items are
    points (a PointCloud's) or elements (centre, radius and centre value of each)."""

    supports_nearest = False

    def __init__(self, piece, scene, first_global_id):
        self.scene = scene
        k = scene.kernel
        fields, self.values_inf = sampled_fields(piece, scene)
        if isinstance(piece, PointCloud):
            world = piece.positions
            radius = piece.radius if piece.radius is not None else k["point_radius"]
            radii = np.broadcast_to(np.asarray(radius, dtype=np.float64), (piece.num_points,))
            values = [v for v, _ in fields]
        else:
            world, radii, values = element_kernel_points(piece.points, piece.connectivity, piece.offsets, fields)
        self.centers = scene.frame.world_to_camera(world)
        self.radii = np.ascontiguousarray(radii, dtype=np.float64)
        self.values = [np.ascontiguousarray(v, dtype=np.float64) for v in values]
        self.points = self._points(self.centers, self.radii, self.values)

    def _points(self, centers, radii, values):
        return _core.KernelPoints(np.ascontiguousarray(centers), radii, values, list(self.scene.kernel["offsets"]))

    def _options(self):
        k = self.scene.kernel
        return k["kernel"], k["epsilon"], k["min_radius"]

    @property
    def num_items(self):
        return len(self.radii)

    def all_footprints(self, step=1):
        return _core.kernel_footprints(self.points, self.scene.core_frame, np.arange(0, self.num_items, step),
                                       self.scene.kernel["min_radius"])

    def stage1(self, store, stats, threshold):
        s = self.scene
        kernel, epsilon, min_radius = self._options()
        self.deferred, core_stats = _core.kernel_stage1(store, self.points, s.core_frame, kernel, epsilon, min_radius,
                                                        threshold)
        _count(stats, core_stats, "stage1")
        stats["kernel_updates"] += core_stats["kernel_updates"]

    def footprints(self):
        return _core.kernel_footprints(self.points, self.scene.core_frame, self.deferred, self.scene.kernel["min_radius"])

    def packet(self, which):
        items = self.deferred[which]
        packet = {"kp_centers": self.centers[items], "kp_radii": self.radii[items]}
        for c, values in enumerate(self.values):
            packet[f"kp_values{c}"] = values[items]
        return packet

    def unpack(self, message):
        if "kp_radii" not in message:
            return None
        values = [message[f"kp_values{c}"] for c in range(len(self.values))]
        return Received(self._points(message["kp_centers"], message["kp_radii"], values), len(message["kp_radii"]))

    def works(self, received):
        frame = self.scene.core_frame
        kernel, epsilon, min_radius = self._options()
        work = [(self.points, self.deferred)] + [(points, np.arange(n, dtype=np.int64)) for _, (points, n) in received]
        return [_core.kernel_work(points, frame, items, kernel, epsilon, min_radius) for points, items in work]

    def probe(self, footprints, grid, out):
        """Probe rays through the deferred kernel spheres (radius floored as the core
        floors it: ``_core.kernel_radii``), which overlap: chords, values and miss probabilities."""
        items = self.deferred
        centers = self.centers[items]
        radii = _core.kernel_radii(self.points, self.scene.core_frame, items, self.scene.kernel["min_radius"])
        values = np.asarray(self.values[self.scene.opacity_channel], dtype=np.float64)[items]
        for item, ray in grid.pairs(*grid.ray_spans(footprints)):
            c, r = centers[item], radii[item]
            d = np.column_stack([grid.dx[ray], grid.dy[ray], np.ones(len(ray))])
            o = np.column_stack([grid.x0[ray], grid.y0[ray], np.zeros(len(ray))]) - c
            # |o + z d|^2 = r^2
            a, b, cc = (d * d).sum(axis=1), (o * d).sum(axis=1), (o * o).sum(axis=1) - r * r
            disc = b * b - a * cc
            root = np.sqrt(np.maximum(disc, 0.0))
            z_lo = np.where(disc > 0, (-b - root) / a, np.inf)
            z_hi = np.where(disc > 0, (-b + root) / a, -np.inf)
            grid.deposit(out, ray, z_lo, z_hi, np.zeros(len(item)), values[item], None)
