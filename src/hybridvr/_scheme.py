"""One rank's share of a frame in the hybrid scheme: its piece, its sample store, and the
messages it sends and receives. ``hybridvr.render`` runs these steps for every rank a
process plays, with a collective between steps (see hybridvr.parallel.comm)."""

from __future__ import annotations

import functools
from collections import Counter
from dataclasses import dataclass

import numpy as np

from . import _core
from ._memory import STORE_BYTES_PER_SAMPLE
from .parallel import partition
from .parallel.comm import message_bytes


@dataclass(frozen=True)
class Scene:
    """What every rank needs, identical everywhere (from the global scene pass)."""

    frame: object
    core_frame: object  # frame.core, the _core.Frame every core call takes
    tables: object
    unit_distance: float
    field_specs: tuple
    large_element_samples: int
    nearest: bool
    early_termination: float
    background_depth: object
    piece_sampler: type  # a class of hybridvr._pieces
    bounds: tuple
    reference: np.ndarray  # world point the direct path's coordinates are relative to
    world_basis: np.ndarray  # (4, 3) eye - reference, right, up, forward
    kernel: dict = None  # kernel sampler settings (None for the other samplers)
    infinity_stand_ins: tuple = ()  # per field spec, the finite (low, high) sampled for -inf and +inf
    slice_range: object = None  # (H, W, 2) int32 slices [first, last) the clip planes keep, or None
    background_image: object = None  # (H, W, 3) under the volume (with any outline drawn in), or None
    lines: object = None  # (H, W) bool: where the outline's lines are in background_image, or None

    @property
    def opacity_channel(self):
        return len(self.field_specs) - 1

    @functools.cached_property
    def composite_options(self):
        """The core's CompositeOptions of this frame (tables, channels, kernel), made once."""
        kernel = {} if self.kernel is None else dict(
            weight_channel=len(self.field_specs), fade_weight=self.kernel["fade_weight"],
            value_offsets=list(self.kernel["offsets"]))
        return _core.CompositeOptions(self.tables.core(), color_channel=0, opacity_channel=self.opacity_channel,
                                      unit_distance=self.unit_distance, early_termination=self.early_termination,
                                      background_depth=self.background_depth, slice_range=self.slice_range,
                                      **kernel)

    @property
    def fused(self):
        """Whether stage 3 is fused with compositing (always but for the nearest rule
        of a sampler that supports it, which samples whole tiles first)."""
        return not (self.nearest and self.piece_sampler.supports_nearest)

    def store(self):
        f = self.frame
        if self.kernel is not None:  # running totals sum(w v) per field, then sum(w)
            return _core.SampleStore(f.width, f.height, f.samples, len(self.field_specs) + 1, additive=True)
        return _core.SampleStore(f.width, f.height, f.samples, len(self.field_specs))


class ImageUnits:
    """The blocks of pixels the image partition hands out: tiles (the sample store's
    TILE_SIZE x TILE_SIZE), or quarter tiles when there are too few tiles per rank for
    a balanced partition (a heavy tile is then shared by up to four ranks; every ray is
    still sampled and composited by one rank, so the picture is the same).

    Examples
    --------
    >>> units = ImageUnits(40, 20, quarters=True)
    >>> units.size, units.units_x, units.units_y, units.num_units
    (8, 5, 3, 15)
    >>> tiles, masks = units.tiles_with_masks(np.array([0, 1, 5, 2]))
    >>> tiles.tolist(), masks.tolist()
    ([0, 1], [7, 1])
    """

    def __init__(self, width, height, quarters=False):
        self.width, self.height = width, height
        self.quarters = bool(quarters)
        self.size = int(_core.QUARTER_SIZE if quarters else _core.TILE_SIZE)
        self.units_x, self.units_y = -(-width // self.size), -(-height // self.size)
        self.num_units = self.units_x * self.units_y
        self.tiles_x = -(-width // _core.TILE_SIZE)

    def tiles_with_masks(self, units):
        """The store tiles holding `units` (sorted, int32) and per tile the uint8 mask of
        its quarters among them (15: all, as for whole tiles)."""
        units = np.asarray(units, dtype=np.int64)
        if not self.quarters:
            tiles = np.unique(units).astype(np.int32)
            return tiles, np.full(len(tiles), 15, np.uint8)
        uy, ux = np.divmod(units, self.units_x)
        tile = (uy // 2) * self.tiles_x + ux // 2
        bit = np.left_shift(1, 2 * (uy % 2) + ux % 2)
        tiles, inverse = np.unique(tile, return_inverse=True)
        masks = np.zeros(len(tiles), np.int64)
        np.bitwise_or.at(masks, inverse, bit)
        return tiles.astype(np.int32), masks.astype(np.uint8)

    def unit_of_pixel(self, pixel):
        h, w = np.divmod(np.asarray(pixel, dtype=np.int64), self.width)
        return (h // self.size) * self.units_x + w // self.size


def _keep_runs(runs, values, channels, keep):
    """The runs (R, 3) with keep[r] and their values (count x channels floats each)."""
    if keep.all():
        return runs, values
    return runs[keep], values[np.repeat(keep, runs[:, 2] * channels)]


class RankFrame:
    """One rank: its piece (sampled by the piece's sampler, see hybridvr._pieces), its
    sample store and its counters."""

    def __init__(self, rank, piece, scene, first_global_id):
        self.rank, self.scene = rank, scene
        self.sampler = scene.piece_sampler(piece, scene, first_global_id)
        self.store = scene.store()
        self.stats = Counter(values_inf=self.sampler.values_inf)

    # --- stage 1 ---------------------------------------------------------------------
    def stage1(self, store_budget=None):
        """Stage 1 with the paper's threshold, lowered (more items deferred to the
        memory-bounded stage 3) when stage 1's samples would not fit `store_budget`."""
        threshold = self.scene.large_element_samples
        if store_budget is not None and not self._stage1_surely_fits(threshold, store_budget):
            threshold = stage1_threshold(self.sampler.all_footprints()[:, 6], threshold, store_budget,
                                         self.store.channels)
        self.stage1_threshold = threshold
        self.sampler.stage1(self.store, self.stats, threshold)

    def _stage1_surely_fits(self, threshold, budget, probes=20_000, margin=1.5):
        """Whether `margin` x the stage-1 store estimated from every k-th item (about
        `probes` of them) fits `budget`: then the exact threshold (every item's footprint,
        a fifth of stage 1's time for small elements) is not needed."""
        step = max(1, self.sampler.num_items // probes)
        if step == 1:
            return False  # few items: the exact count is cheap
        points = self.sampler.all_footprints(step)[:, 6]
        estimate = float(points[(points > 0) & (points <= threshold)].sum()) * step
        return margin * estimate * STORE_BYTES_PER_SAMPLE * self.store.channels <= budget

    @property
    def deferred(self):
        return self.sampler.deferred

    @functools.cached_property
    def footprints(self):
        """Screen footprints (n, 7) of the deferred items (only needed with 2+ ranks)."""
        return self.sampler.footprints()

    units = None  # ImageUnits of the image partition (set before it is made)

    @functools.cached_property
    def footprint_units(self):
        """(deferred item, unit) pairs of every image unit each deferred item's box
        overlaps (see footprint_tiles; used by the relabelling and the exchange)."""
        element, unit = footprint_tiles(self.footprints, self.units.units_x, self.units.size)
        return element, unit

    def tile_work(self, grid, out):
        """This rank's share of the image partition's inputs: adds its deferred items'
        probe-ray slice counts and optical depths (hybridvr.parallel.partition.ProbeGrid)
        into `out`, and returns its stage-1 samples per image unit (num_units,)."""
        self.unit_samples = self.store.tile_sample_counts(self.units.size)
        partition.probe_items(self.sampler, self.scene, self.footprints, grid, out)
        return self.unit_samples

    # --- stage 2: the exchange -----------------------------------------------------------
    def outgoing(self, owner_of_unit, size, units_of=None):
        """Messages to every rank: the samples of its image units, and the deferred
        items whose screen box overlaps its units. `units_of` (tiles_of_ranks of
        `owner_of_unit`) can be given when several ranks share it.

        Only the ranks this one holds samples for, or sends items to, are visited: the
        work is proportional to what is sent, not to the number of ranks (under the
        nearest rule, whose candidates are not binned by unit here, every rank is)."""
        messages = [None] * size
        self.sent_elements = self._elements_by_owner(owner_of_unit) if size > 1 else {}
        units_of = tiles_of_ranks(owner_of_unit, size) if units_of is None else units_of
        own_tiles, _ = self.units.tiles_with_masks(units_of[self.rank])
        if self.store.num_candidates:
            destinations = range(size)
        else:
            held = np.flatnonzero(self.store.tile_sample_counts(self.units.size))
            destinations = np.union1d(owner_of_unit[held], np.fromiter(self.sent_elements, np.int64)).astype(int)
        shared_tiles = []
        for q in destinations:
            units = units_of[q]
            if q == self.rank or len(units) == 0:
                continue
            tiles, masks = self.units.tiles_with_masks(units)
            runs, values, cand_ints, cand_floats = self.store.extract(tiles)
            if self.units.quarters and not (masks == 15).all():  # tiles shared by ranks: q's pixels only
                runs, values = _keep_runs(runs, values, self.store.channels,
                                          owner_of_unit[self.units.unit_of_pixel(runs[:, 0])] == q)
                keep = owner_of_unit[self.units.unit_of_pixel(cand_ints[:, 0])] == q
                cand_ints, cand_floats = cand_ints[keep], cand_floats[keep]
            # Tiles wholly q's are done with; shared ones may hold other ranks' pixels too.
            self.store.release(tiles[masks == 15])
            shared_tiles.append(tiles[masks != 15])
            message = {}
            if len(runs) or len(cand_ints):
                message.update(runs=runs, values=values, cand_ints=cand_ints, cand_floats=cand_floats)
                self.stats["samples_sent"] += int(runs[:, 2].sum()) if len(runs) else 0
            elements = self.sent_elements.get(q, ())
            if len(elements):
                message.update(self.sampler.packet(elements))
                self.stats["elements_sent"] += len(elements)
            messages[q] = message or None
            self.stats["bytes_sent"] += message_bytes(messages[q])
        if shared_tiles:
            self.store.release(np.setdiff1d(np.concatenate(shared_tiles), own_tiles).astype(np.int32))
        return messages

    def _elements_by_owner(self, owner_of_unit):
        """{rank: indices into self.deferred} of the deferred items whose box overlaps
        that rank's image units (other ranks only)."""
        element, unit = self.footprint_units
        if not len(element):
            return {}
        elements, owners = partition.item_labels(element, owner_of_unit[unit])
        keep = owners != self.rank
        owners, elements = owners[keep], elements[keep]
        # Group by owner; each group in increasing item order (the packets' order).
        order = np.argsort(owners, kind="stable")
        owners, elements = owners[order], elements[order]
        ranks, first = np.unique(owners, return_index=True)
        return {int(q): np.sort(g, kind="stable") for q, g in zip(ranks, np.split(elements, first[1:]))}

    def incoming(self, messages):
        """Merges received samples; keeps received items ([(source, Received)]) for stage 3."""
        self.received = []
        for source, message in enumerate(messages):
            if not message:
                continue
            self.stats["bytes_received"] += message_bytes(message)
            if "runs" in message:
                self.store.merge(message["runs"], message["values"], message["cand_ints"], message["cand_floats"])
                self.stats["samples_received"] += int(message["runs"][:, 2].sum()) if len(message["runs"]) else 0
            items = self.sampler.unpack(message)
            if items is not None:
                self.received.append((source, items))
                self.stats["elements_received"] += items.count

    # --- stage 3 -------------------------------------------------------------------------
    def _count_kept(self, own_units):
        # Stage-1 samples that stayed here: those in own units (counted before the
        # exchange when there was one), without rescanning the store.
        unit_samples = getattr(self, "unit_samples", None)
        self.samples_kept = int(unit_samples[own_units].sum()) if unit_samples is not None \
            else self.stats["samples_stage1"]

    def stage3_and_composite(self, own_units):
        """Stage 3 fused with compositing (see composite): (own units, their pixel blocks)."""
        self._count_kept(own_units)
        units = self.units or ImageUnits(self.store.width, self.store.height)
        tiles, masks = units.tiles_with_masks(own_units)
        return self.composite(tiles, works=self.sampler.works(getattr(self, "received", [])),
                              quarters=masks if units.quarters else None, blocks_of=(own_units, units))

    def stage3(self, own_tiles):
        """Samples own and received deferred items over this rank's tiles; returns the
        wrote flags to send back to each element's origin (nearest rule)."""
        self._count_kept(own_tiles)
        self.wrote, replies = self.sampler.stage3(self.store, own_tiles, getattr(self, "received", []), self.stats)
        return {source: {"wrote": wrote} for source, wrote in replies.items()}

    def nearest_candidates(self, replies, owner_of_tile, size):
        """Candidates of deferred elements no rank could sample (nearest rule), as
        messages to the owners of their pixels."""
        wrote = self.wrote.copy()
        for source, message in enumerate(replies):
            if message:
                wrote[self.sent_elements[source]] |= message["wrote"].astype(bool)
        self.wrote = wrote
        scratch = self.scene.store()
        self.sampler.add_nearest_candidates(scratch, self.deferred[~wrote])
        messages = [None] * size
        for q, tiles in enumerate(tiles_of_ranks(owner_of_tile, size)):
            _, _, cand_ints, cand_floats = scratch.extract(tiles)
            if len(cand_ints):
                messages[q] = {"runs": np.zeros((0, 3), np.int64), "values": np.zeros(0, np.float32),
                               "cand_ints": cand_ints, "cand_floats": cand_floats}
        return messages

    def merge_candidates(self, messages):
        for message in messages:
            if message:
                self.store.merge(message["runs"], message["values"], message["cand_ints"], message["cand_floats"])

    # --- composite ---------------------------------------------------------------------
    def composite(self, own_tiles, works=None, quarters=None, blocks_of=None):
        """Composites this rank's tiles; returns (tiles, their pixel blocks, TILE_SIZE^2 x 4 each).
        With `works` (stage 3 fused with compositing), samples them on the way, over
        only the `quarters` (a mask per tile) of tiles shared with other ranks. With
        `blocks_of` = (units, ImageUnits), returns (units, their blocks) instead."""
        s = self.scene
        self.stats["samples_nearest"] += self.store.resolve_candidates()
        if works is None:
            rgba, stats = _core.composite(self.store, s.core_frame, s.composite_options, own_tiles)
        else:
            rgba, stats = _core.stage3_composite(works, self.store, s.core_frame, s.composite_options, own_tiles,
                                                 quarters)
        self.stats["samples_stage3"] += stats["samples_written"]
        self.stats["samples_overlapping"] += stats["overlapping_writes"]
        self.stats["kernel_updates"] += stats["kernel_updates"]
        self.stats["samples_nan"] += stats["samples_nan"]
        self.stats["samples_composited"] += stats["samples_composited"]
        self.stats["sample_store_peak_bytes"] = self.store.peak_bytes
        if blocks_of is not None:
            units, layout = blocks_of
            return units, tile_blocks(rgba, units, layout.units_x, layout.size)
        return own_tiles, tile_blocks(rgba, own_tiles, self.store.tiles_x)


def exchange(comm, ranks, owner_of_unit):
    """Stage 2 for the RankFrames `ranks` this process plays: every rank sends the
    samples of other ranks' image units and the deferred items overlapping them."""
    units_of = tiles_of_ranks(owner_of_unit, comm.size)  # once for all the ranks played here
    inboxes = comm.alltoallv([rank.outgoing(owner_of_unit, comm.size, units_of) for rank in ranks])
    for rank, inbox in zip(ranks, inboxes):
        rank.incoming(inbox)


def nearest_stage3(comm, ranks, own_tiles, owner_of_tile):
    """Stage 3 under the nearest rule, before compositing: own and received deferred
    elements sampled over each rank's tiles (`own_tiles`: {rank: tiles}). A deferred
    element can still contain no sample (a sliver with a big box): its origin learns that
    from every rank that sampled it, then sends its candidate to the owner of the
    candidate's pixel."""
    replies = [rank.stage3(own_tiles[rank.rank]) for rank in ranks]
    back = comm.alltoallv([[reply.get(q) for q in range(comm.size)] for reply in replies])
    candidates = comm.alltoallv([rank.nearest_candidates(b, owner_of_tile, comm.size) for rank, b in zip(ranks, back)])
    for rank, inbox in zip(ranks, candidates):
        rank.merge_candidates(inbox)


def stage1_threshold(lattice_points, threshold, budget, channels):
    """The largest deferral threshold <= `threshold` whose stage-1 items (those with at
    most that many lattice points) fit `budget` bytes of sample store, estimated from
    their lattice points (an upper bound of the samples they write).

    Examples
    --------
    >>> stage1_threshold(np.array([10, 20, 30, 500]), 100, 10**9, 1)
    100
    >>> stage1_threshold(np.array([10, 20, 30, 500]), 100, 8 * 35, 1)
    29
    """
    small = np.sort(lattice_points[(lattice_points > 0) & (lattice_points <= threshold)])
    cost = np.cumsum(small, dtype=np.float64) * STORE_BYTES_PER_SAMPLE * channels
    if not len(small) or cost[-1] <= budget:
        return int(threshold)
    fitting = int(np.searchsorted(cost, budget, side="right"))
    # Items with equal counts go together: stop below the first count that does not fit.
    return int(small[fitting] - 1) if fitting < len(small) else int(threshold)


def tiles_of_ranks(owner_of_tile, size):
    """[int32 tiles of rank q for q in range(size)], in increasing order, from one sort
    (not one scan of every tile per rank: ranks can be many).

    Examples
    --------
    >>> [t.tolist() for t in tiles_of_ranks(np.array([1, 0, 1, 2]), 4)]
    [[1], [0, 2], [3], []]
    """
    order = np.argsort(owner_of_tile, kind="stable").astype(np.int32)
    bounds = np.searchsorted(owner_of_tile[order], np.arange(size + 1))
    return [order[bounds[q]:bounds[q + 1]] for q in range(size)]


def footprint_tiles(footprints, tiles_x, size=_core.TILE_SIZE):
    """The (element, tile) pairs of footprints (n, 7) [x0, x1, y0, y1, d0, d1, points]:
    every tile (of `size` pixels, `tiles_x` a row) each element's box overlaps, in
    element order, so each element's pairs are contiguous.

    Examples
    --------
    >>> fp = np.array([[0, 20, 0, 5, 0, 0, 1], [3, 2, 0, 0, 0, 0, 0], [40, 40, 17, 17, 0, 0, 1]])
    >>> [a.tolist() for a in footprint_tiles(fp, tiles_x=3)]
    [[0, 0, 2], [0, 1, 5]]
    """
    return _core.footprint_units(np.ascontiguousarray(footprints, dtype=np.int64).reshape(-1, 7), tiles_x, size)


def tile_blocks(image, tiles, tiles_x, size=_core.TILE_SIZE):
    """(n, size, size, C) blocks of `image` for `tiles` (zero-padded at the border)."""
    h, w = image.shape[:2]
    padded = np.zeros((-(-h // size) * size, -(-w // size) * size) + image.shape[2:], image.dtype)
    padded[:h, :w] = image
    ty, tx = np.divmod(np.asarray(tiles), tiles_x)
    return np.stack([padded[y * size:(y + 1) * size, x * size:(x + 1) * size] for y, x in zip(ty, tx)]) \
        if len(tiles) else np.zeros((0, size, size) + image.shape[2:], image.dtype)


def assemble(blocks_by_rank, height, width, tiles_x, size=_core.TILE_SIZE):
    """The image (height, width, 4) from every rank's (tiles, blocks)."""
    tiles_y = -(-height // size)
    padded = np.zeros((tiles_y * size, tiles_x * size, 4), np.float32)
    for tiles, blocks in blocks_by_rank:
        for tile, block in zip(tiles, blocks):
            y, x = divmod(int(tile), tiles_x)
            padded[y * size:(y + 1) * size, x * size:(x + 1) * size] = block
    return padded[:height, :width]
