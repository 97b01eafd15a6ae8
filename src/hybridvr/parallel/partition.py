"""The image partition, made after stage 1 (PAPER "The hybrid scheme"; docs/parallel.md).

1. **Work per tile.** The samples stage 1 wrote in a tile are known exactly (the store's
   tile histogram). Stage 3's are predicted with *probe rays*, one per s x s pixel block
   (ProbeGrid), cast through every deferred item (tets, the tets of a hexahedron, wedge
   or pyramid, kernel spheres, grid bricks): per probe ray and depth bin, the slices the
   ray spends inside the item (exact along the ray) and their optical depth (the opacity
   transfer function at the item's interpolated value). These dense arrays over probe
   rays x depth bins (not over ranks) are summed over all ranks in one allreduce. Stage 3
   fused with compositing stops sampling a ray once its opacity reaches the termination
   value, checked after every depth window, so a probe ray's window counts only while
   the optical depth in front of it is below -ln(1 - early_termination): a small volume
   render of the frame at probe resolution predicts where rays stop. Kernel spheres
   overlap, and a sample counts once: their bins hold the union of the chords (each
   placed at random in the bin) and the mean value.
2. **Parts.** The tiles, in Hilbert order, are cut into `parts` chains, each ending at
   the exact prefix nearest its share of the weight left; then the heaviest part trades
   tiles (a move, or a swap of a heavier tile for a lighter one) with a lighter part near
   it on the curve, until the heaviest is within TOLERANCE of the mean or no trade helps.
3. **Relabelling.** Parts go to the ranks that already hold most of what they need: each
   rank reports its TOP_PARTS best parts by its own stage-1 samples there plus
   ELEMENT_SAMPLES per own deferred item overlapping the part (sparse, O(P) values in
   all); a greedy matching takes the largest (value, rank, part) triples first; parts no
   rank claimed go to the ranks left over, in order.
"""

from __future__ import annotations

import numpy as np

from .. import _core

TOP_PARTS = 4  # parts each rank reports for the relabelling
ELEMENT_SAMPLES = 32  # relabelling: a deferred item not sent is worth this many samples
TOLERANCE = 1.01  # the trading stops once the heaviest part is within this of the mean
REACH = 3  # parts trade tiles with the parts up to this far along the curve
MIN_PROBE_RAYS = 16384  # probe rays in a frame: this many (fewer for few parts), and
PROBE_RAYS_PER_PART = 32  # at least this many per part
MAX_PROBE_SPACING = 16  # pixels between probe rays, at most (one tile)
PROBED_ITEMS_PER_RAY = 64  # a rank with more elements than this per probe ray probes every k-th
BATCH = 1 << 20  # (item, probe ray) pairs per numpy batch
OPAQUE_DEPTH = -np.log(1e-7)  # optical depth the probes give an opaque entry (a = 1 - 1e-7)

# ----------------------------------------------------------------------------- probes

class ProbeGrid:
    """Probe rays (one per `spacing` x `spacing` pixel block, through its centre pixel)
    x stage-3 depth windows, and the frame they sample.

    Examples
    --------
    >>> import hybridvr
    >>> frame = hybridvr.Camera((0, 0, 5), (0, 0, 0), view_up=(0, 1, 0)).frame((-1, 1, -1, 1, -1, 1), 64, 48, 100)
    >>> grid = ProbeGrid(frame, parts=4)
    >>> grid.spacing, grid.rays_x, grid.rays_y, grid.bins, grid.size
    (4, 16, 12, 2, 384)
    """

    def __init__(self, frame, parts, background_depth=None, overlapping=False, unit=_core.TILE_SIZE):
        self.frame = frame
        w, h = frame.width, frame.height
        spacing = min(MAX_PROBE_SPACING, unit)  # at least one probe ray per image unit
        # Enough rays for every part to get PROBE_RAYS_PER_PART, and MIN_PROBE_RAYS (but
        # no more than 2048 a part, or one per 4 x 4 pixels on small images, where a
        # probe costs about as much as a sample).
        wanted = max(min(MIN_PROBE_RAYS, w * h // 16, 2048 * parts), PROBE_RAYS_PER_PART * parts)
        while spacing > 1 and -(-w // spacing) * -(-h // spacing) < wanted:
            spacing //= 2
        self.spacing = spacing
        self.rays_x, self.rays_y = -(-w // spacing), -(-h // spacing)
        # Depth bins: stage 3's windows, or a quarter of one for overlapping items (the
        # union of their chords is estimated per bin).
        self.window = int(_core.STAGE3_WINDOW)
        self.bin = self.window // (4 if overlapping else 1)
        self.bins = -(-frame.samples // self.bin)
        self.size = self.rays_x * self.rays_y * self.bins
        # Each probe ray stands for its block of pixels (smaller at the right and bottom).
        self.px = np.minimum(np.arange(self.rays_x) * spacing + spacing // 2, w - 1)
        self.py = np.minimum(np.arange(self.rays_y) * spacing + spacing // 2, h - 1)
        block_x = np.minimum(spacing, w - np.arange(self.rays_x) * spacing)
        block_y = np.minimum(spacing, h - np.arange(self.rays_y) * spacing)
        self.ray_pixels = (block_y[:, None] * block_x[None, :]).ravel().astype(np.float64)
        # The image partition's units (tiles or quarter tiles) each probe ray falls in.
        units_x = -(-w // unit)
        unit_y, unit_x = self.py // unit, self.px // unit
        self.tile_of_ray = (unit_y[:, None] * units_x + unit_x[None, :]).ravel()
        self.num_tiles = units_x * -(-h // unit)
        # Camera-space ray of each probe, from (x0, y0, 0) along (dx, dy, 1), and the
        # slices in front of background geometry: the core's, as stage 3 samples them.
        core_frame = frame.core
        w = np.tile(self.px, self.rays_y).astype(np.float64)
        h = np.repeat(self.py, self.rays_x).astype(np.float64)
        self.x0, self.y0, self.dx, self.dy, cos_theta = _core.pixel_rays(core_frame, w, h)
        self.perspective = bool(frame.perspective)
        self.secant = 1.0 / cos_theta  # ray length per unit depth
        # Last slice (exclusive) each probe ray may sample.
        if background_depth is None:
            self.end_slice = np.full(w.size, frame.samples, dtype=np.int64)
        else:
            distance = np.asarray(background_depth, dtype=np.float64)[self.py[:, None], self.px[None, :]].ravel()
            self.end_slice = _core.slices_before(core_frame, w, h, distance)

    def ray_spans(self, footprints):
        """(first x, count x, first y, count y) of the probe rays whose pixel lies in each
        footprint's pixel box (footprints (n, 7)), and their number (n,)."""
        fp = np.asarray(footprints, dtype=np.int64).reshape(-1, 7)
        fx = np.searchsorted(self.px, fp[:, 0], side="left")
        nx = np.maximum(np.searchsorted(self.px, fp[:, 1], side="right") - fx, 0)
        fy = np.searchsorted(self.py, fp[:, 2], side="left")
        ny = np.maximum(np.searchsorted(self.py, fp[:, 3], side="right") - fy, 0)
        valid = (fp[:, 0] <= fp[:, 1]) & (fp[:, 2] <= fp[:, 3]) & (fp[:, 6] > 0)
        return np.stack([fx, nx, fy, ny]), nx * ny * valid

    def pairs(self, spans, count):
        """(item, flat ray index) arrays of every item's probe rays, in batches of about
        BATCH pairs (items with no ray are skipped)."""
        fx, nx, fy, ny = spans
        items = np.flatnonzero(count)
        if not len(items):
            return
        cumulative = np.cumsum(count[items])
        ends = np.searchsorted(cumulative, np.arange(BATCH, cumulative[-1], BATCH), side="left") + 1
        for a, b in zip([0, *ends], [*ends, len(items)]):
            chunk = items[a:b]
            c = count[chunk]
            item = np.repeat(chunk, c)
            k = np.arange(len(item)) - np.repeat(np.cumsum(c) - c, c)
            width = nx[item]
            yield item, (fy[item] + k // width) * self.rays_x + fx[item] + k % width

    def deposit(self, out, ray, z_lo, z_hi, alpha, beta, kappa_of, weight=1.0):
        """Adds segments [z_lo, z_hi] (camera depth) along probe rays `ray` into `out`
        (counts, then optical depths, each of `size`): the slices inside each segment per
        window and their optical depth, the opacity value along a segment being
        alpha z + beta (evaluated at the middle of each window's piece). With `kappa_of`
        None (overlapping items), the second array gets slices x value instead."""
        f = self.frame
        z_lo, z_hi = np.maximum(z_lo, f.near), np.minimum(z_hi, f.far)
        keep = z_lo <= z_hi  # (False for NaN)
        ray, alpha, beta = ray[keep], alpha[keep], beta[keep]
        s_lo = np.maximum(np.ceil((z_lo[keep] - f.near) / f.dz - 0.5), 0).astype(np.int64)
        s_hi = np.minimum(np.floor((z_hi[keep] - f.near) / f.dz - 0.5).astype(np.int64), self.end_slice[ray] - 1)
        keep = s_hi >= s_lo
        ray, s_lo, s_hi, alpha, beta = ray[keep], s_lo[keep], s_hi[keep], alpha[keep], beta[keep]
        b0, b1 = s_lo // self.bin, s_hi // self.bin
        pieces = b1 - b0 + 1
        seg = np.repeat(np.arange(len(ray)), pieces)
        depth_bin = b0[seg] + np.arange(pieces.sum()) - np.repeat(np.cumsum(pieces) - pieces, pieces)
        first = np.maximum(s_lo[seg], depth_bin * self.bin)
        last = np.minimum(s_hi[seg], depth_bin * self.bin + self.bin - 1)
        slices = (last - first + 1).astype(np.float64)
        z_mid = f.near + (0.5 * (first + last) + 0.5) * f.dz
        value = alpha[seg] * z_mid + beta[seg]
        r = ray[seg]
        # Overlapping items (kappa_of None) add up values: the sample's value is their mean.
        tau = slices * (value if kappa_of is None else kappa_of(value) * self.secant[r] * (f.dz / self.unit_distance))
        cell = r * self.bins + depth_bin
        out[0] += np.bincount(cell, weights=slices * weight, minlength=self.size)
        out[1] += np.bincount(cell, weights=tau * weight, minlength=self.size)
        if kappa_of is None:
            # Overlapping chords: a slice of the bin is outside a chord of l slices placed
            # at random with probability 1 - l / L; the third array sums -ln of that.
            length = np.minimum(self.bin, self.frame.samples - depth_bin * self.bin)
            out[2] += np.bincount(cell, weights=-np.log(np.maximum(1.0 - slices / length, 1e-6)), minlength=self.size)

    def set_opacity(self, tables, opacity_channel, unit_distance):
        """Optical depth per unit distance, -ln(1 - a), of the opacity transfer function:
        the compositor's table (``_core.optical_depth_table``), an opaque entry's
        infinite depth capped at OPAQUE_DEPTH (the probes add depths up)."""
        kappa = _core.optical_depth_table(tables.opacity_table, tables.opacity_domain)
        lo, hi = tables.opacity_domain
        self._kappa_x = np.linspace(lo, hi, len(kappa))
        self._kappa = np.minimum(kappa, OPAQUE_DEPTH)
        self.unit_distance = float(unit_distance)
        self.opacity_channel = opacity_channel

    def kappa_of(self, values):
        kappa = np.interp(values, self._kappa_x, self._kappa)
        return np.where(np.isnan(kappa), 0.0, kappa)  # NaN samples are transparent

    def predicted_stage3(self, counts, tau, early_termination, fused, misses=None):
        """Stage-3 samples per tile (num_tiles,) from the summed probe arrays (`misses`:
        the third array of overlapping items, or None)."""
        counts = counts.reshape(-1, self.bins)
        tau = tau.reshape(-1, self.bins)
        if misses is not None:
            # Kernel spheres overlap: a slice counts once (the union of the chords, each
            # placed at random in its bin), and its value is the mean of the values there.
            length = np.minimum(self.bin, self.frame.samples - np.arange(self.bins) * self.bin)
            union = length * -np.expm1(-misses.reshape(-1, self.bins))
            value = np.where(counts > 0, tau / np.maximum(counts, 1e-300), np.nan)
            step = (self.secant * (self.frame.dz / self.unit_distance))[:, None]
            tau = union * self.kappa_of(value) * step
            counts = union
        if fused and early_termination < 1.0:
            # A window is sampled while the optical depth in front of it is below the limit.
            limit = -np.log1p(-float(early_termination))
            window = np.arange(self.bins) * self.bin // self.window
            per_window = np.zeros((len(tau), window[-1] + 1))
            np.add.at(per_window.T, window, tau.T)
            before = np.cumsum(per_window, axis=1) - per_window
            counts = counts * (before[:, window] < limit)
        per_ray = counts.sum(axis=1) * self.ray_pixels
        return np.bincount(self.tile_of_ray, weights=per_ray, minlength=self.num_tiles)


def probe_items(sampler, scene, footprints, grid, out):
    """Adds the probe-ray arrays of `sampler`'s deferred items (their footprints (n, 7))
    into `out` (its :meth:`hybridvr._pieces.PieceSampler.probe`): (slices, optical
    depths) for elements and bricks; (slices, slices x value, -ln miss probabilities) for
    kernel spheres, which overlap."""
    grid.set_opacity(scene.tables, scene.opacity_channel, scene.unit_distance)
    if len(footprints) == 0:
        return
    sampler.probe(footprints, grid, out)


def cast_tets(xyz, node_values, spans, count, grid, out, weight=1.0):
    """Probe rays through tets with camera-space vertex coordinates xyz = (x, y, z), each
    (4, m); node_values (4, m), or (1, m) for a cell value (in the core: probe.h)."""
    keep = np.flatnonzero(count)
    spans = np.ascontiguousarray(spans[:, keep], dtype=np.int64)
    f = grid.frame
    _core.probe_tets(np.ascontiguousarray(np.stack(xyz)[:, :, keep], dtype=np.float64),
                     np.ascontiguousarray(node_values[:, keep], dtype=np.float64), spans,
                     *(np.ascontiguousarray(a, dtype=np.float64) for a in (grid.x0, grid.y0, grid.dx, grid.dy, grid.secant)),
                     np.ascontiguousarray(grid.end_slice, dtype=np.int64), grid.rays_x, grid.perspective, f.near, f.far, f.dz,
                     f.samples, grid.bin, grid.bins, np.ascontiguousarray(grid._kappa, dtype=np.float64), grid._kappa_x[0], grid._kappa_x[-1],
                     grid.unit_distance, float(weight), out[0], out[1])


# ----------------------------------------------------------------------------- parts

def hilbert_order(tiles_y, tiles_x):
    """Flat tile indices (row-major) in the order of a Hilbert curve over the grid.

    Examples
    --------
    >>> hilbert_order(2, 2).tolist()
    [0, 2, 3, 1]
    """
    n = 1
    while n < max(tiles_y, tiles_x):
        n *= 2
    y, x = np.divmod(np.arange(tiles_y * tiles_x, dtype=np.int64), tiles_x)
    d = np.zeros_like(x)
    s = n // 2
    while s > 0:
        rx, ry = (x & s) > 0, (y & s) > 0
        d += s * s * ((3 * rx) ^ ry)
        flip = ~ry & rx
        x, y = np.where(flip, n - 1 - x, x), np.where(flip, n - 1 - y, y)
        x, y = np.where(~ry, y, x), np.where(~ry, x, y)
        s //= 2
    return np.argsort(d, kind="stable")


def balanced_cuts(weights, parts):
    """Cuts (parts + 1,) of a sequence into `parts` contiguous chains, each ending at the
    exact prefix nearest its share of what is left (the remaining weight over the
    remaining parts), so the slack spreads along the curve.

    Examples
    --------
    >>> balanced_cuts(np.array([1.0, 1, 1, 1, 4]), 2).tolist()
    [0, 4, 5]
    """
    weights = np.asarray(weights, dtype=np.float64)
    n = len(weights)
    prefix = np.concatenate([[0.0], np.cumsum(weights)])
    cuts, start = [0], 0
    for k in range(parts - 1):
        left = parts - k
        target = prefix[start] + (prefix[n] - prefix[start]) / left
        j = int(np.searchsorted(prefix, target))
        lo, hi = start + 1, max(n - (left - 1), min(start + 1, n))  # a tile a chain while tiles last
        options = [c for c in (j - 1, j) if lo <= c <= hi] or [min(max(lo, j), max(hi, start))]
        start = min(options, key=lambda c: abs(prefix[c] - target))
        cuts.append(start)
    cuts.append(n)
    return np.asarray(cuts, dtype=np.int64)


def trade_tiles(weights, part, parts, reach=REACH, tolerance=TOLERANCE, max_trades=None):
    """Improves `part` (tile -> part, parts numbered along the curve): the heaviest part
    gives a tile, or swaps a heavier tile for a lighter one, with a lighter part up to
    `reach` away on the curve (up to 4 x `reach` when none of those helps), choosing the
    trade that leaves the lower maximum of the two, until the heaviest part is within
    `tolerance` of the mean or no trade lowers it. Every trade moves less than the gap
    between the two loads, so the sum of squared loads falls and the loop ends.

    Examples
    --------
    >>> trade_tiles(np.array([3.0, 1, 1, 1]), np.array([0, 0, 1, 1]), 2).tolist()
    [0, 1, 1, 1]
    """
    w = np.asarray(weights, dtype=np.float64).ravel()
    part = np.asarray(part).ravel().copy()
    load = np.bincount(part, weights=w, minlength=parts)
    members = [list(np.flatnonzero(part == k)) for k in range(parts)]
    mean = load.mean()
    stuck = np.zeros(parts, dtype=bool)
    for _ in range(4 * parts if max_trades is None else max_trades):
        p = int(np.argmax(np.where(stuck, -np.inf, load)))
        if stuck[p] or load[p] <= tolerance * mean:
            break
        wp = w[members[p]]
        best = None
        for r in (reach, 4 * reach):
            qs = np.array([q for q in range(max(0, p - r), min(parts, p + r + 1)) if load[q] < load[p]], dtype=np.int64)
            if not len(qs) or not len(wp):
                continue
            gap = load[p] - load[qs]
            # Moving d (0 < d < gap) from p to q leaves max = load[p] - min(d, gap - d).
            moves = np.minimum(wp[:, None], gap[None, :] - wp[:, None])
            sizes = np.array([len(members[q]) for q in qs])
            theirs = np.concatenate([members[q] for q in qs]).astype(np.int64) if sizes.sum() else np.zeros(0, np.int64)
            column = np.repeat(np.arange(len(qs)), sizes)
            d = wp[:, None] - w[theirs][None, :]
            swaps = np.minimum(d, gap[column][None, :] - d)
            i, j = np.unravel_index(int(np.argmax(moves)), moves.shape)
            best = (moves[i, j], qs[j], i, None, wp[i])
            if swaps.size:
                a, b = np.unravel_index(int(np.argmax(swaps)), swaps.shape)
                if swaps[a, b] > best[0]:
                    best = (swaps[a, b], qs[column[b]], a, int(theirs[b]), d[a, b])
            if best[0] > 1e-9 * load[p]:
                break
        if best is None or best[0] <= 1e-9 * load[p]:
            stuck[p] = True
            continue
        _, q, a, tb, moved = best
        ta = members[p][a]
        if tb is None:
            members[p].pop(a)
            members[q].append(ta)
            part[ta] = q
        else:
            members[p][a] = tb
            members[q][members[q].index(tb)] = ta
            part[ta], part[tb] = q, p
        load[p] -= moved
        load[q] += moved
        # p is lighter now: its neighbours may trade with it again.
        stuck[max(0, p - 4 * reach):p + 4 * reach + 1] = False
    return part


def partition_tiles(weights, parts):
    """Part index (tiles_y, tiles_x) int32 of each tile: `parts` groups of about equal
    total weight (chains of the Hilbert order cut at exact prefixes, then trades).

    Examples
    --------
    >>> partition_tiles(np.ones((2, 4)), 2).tolist()
    [[0, 0, 1, 1], [0, 0, 1, 1]]
    """
    weights = np.asarray(weights, dtype=np.float64)
    tiles_y, tiles_x = weights.shape
    order = hilbert_order(tiles_y, tiles_x)
    # Every tile weighs a little, so empty regions still split evenly.
    w = weights.ravel() + 1e-9 * max(1.0, weights.sum()) / weights.size
    cuts = balanced_cuts(w[order], parts)
    part = np.empty(weights.size, dtype=np.int32)
    part[order] = np.repeat(np.arange(parts, dtype=np.int32), np.diff(cuts))
    part = trade_tiles(w, part, parts)
    return part.reshape(weights.shape).astype(np.int32)


def best_parts(part_of_tile, own_samples_per_tile, parts, element_tiles=None):
    """This rank's TOP_PARTS (part, value) pairs: its stage-1 samples in each part plus
    ELEMENT_SAMPLES per own deferred item overlapping it (`element_tiles`: (item, tile)
    arrays), for the parts where that is largest."""
    part_of_tile = np.asarray(part_of_tile).ravel()
    value = np.bincount(part_of_tile, weights=np.asarray(own_samples_per_tile, dtype=np.float64).ravel(),
                        minlength=parts)
    if element_tiles is not None and len(element_tiles[0]):
        element, tile = element_tiles
        _, part = item_labels(element, part_of_tile[tile])  # each (item, part) once
        value = value + ELEMENT_SAMPLES * np.bincount(part, minlength=parts)
    order = np.argsort(-value, kind="stable")[:TOP_PARTS]
    return [(int(p), float(value[p])) for p in order if value[p] > 0]


def item_labels(element, label):
    """The distinct (item, label) pairs of (item, unit) pairs given as `element` and the
    `label` (a rank or a part) of each pair's unit, each item's pairs contiguous (as
    footprint_tiles gives them): (items, labels) int64. Most items lie under one label:
    their pairs are found with one reduceat, and only the others are sorted.

    Examples
    --------
    >>> [a.tolist() for a in item_labels(np.array([0, 0, 1, 1, 1, 2]), np.array([3, 3, 1, 2, 1, 0]))]
    [[0, 2, 1, 1], [3, 0, 1, 2]]
    """
    element, label = np.asarray(element, dtype=np.int64), np.asarray(label, dtype=np.int64)
    if not len(element):
        return element, label
    starts = np.flatnonzero(np.r_[True, element[1:] != element[:-1]])
    lo, hi = np.minimum.reduceat(label, starts), np.maximum.reduceat(label, starts)
    single = lo == hi
    spread = np.repeat(~single, np.diff(np.r_[starts, len(element)]))
    n = int(element.max()) + 1
    keys = np.unique(label[spread] * n + element[spread])  # (label, item) of items under several labels
    return np.concatenate([element[starts][single], keys % n]), np.concatenate([lo[single], keys // n])


def relabel_parts(reports, parts):
    """rank_of_part (parts,) int32 from every rank's best_parts report (list over ranks)."""
    candidates = sorted(((-samples, rank, part) for rank, report in enumerate(reports) for part, samples in report))
    rank_of_part = np.full(parts, -1, dtype=np.int32)
    taken = np.zeros(len(reports), dtype=bool)
    for _, rank, part in candidates:
        if rank_of_part[part] < 0 and not taken[rank]:
            rank_of_part[part], taken[rank] = rank, True
    free_ranks = iter(np.flatnonzero(~taken))
    for part in np.flatnonzero(rank_of_part < 0):
        rank_of_part[part] = next(free_ranks)
    return rank_of_part
