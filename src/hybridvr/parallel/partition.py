"""The image partition, made after stage 1 (PAPER "The hybrid scheme").

1. Every rank counts its work per image tile (samples it wrote, plus the lattice points
   of its deferred elements' boxes over the tile); one allreduce gives the global
   histogram, a dense array over tiles (not over ranks).
2. Weighted recursive bisection cuts the tile grid into `size` rectangles of about
   equal work: a rectangle meant for k parts is cut across its longer side where the
   work to the left reaches k1/k of its total (k1 = k // 2), and so on down to one part.
3. Parts are relabelled to the ranks that already hold most of their samples: each
   rank reports only its few best parts (sparse, O(P) values in all), and a greedy
   matching takes the largest (samples, rank, part) pairs first; parts no rank
   claimed go to the ranks left over, in order.
"""

from __future__ import annotations

import numpy as np

TOP_PARTS = 4  # parts each rank reports for the relabelling


def bisect_tiles(weights, parts):
    """Part index (tiles_y, tiles_x) int32 of each tile: `parts` rectangles of about
    equal total weight.

    Examples
    --------
    >>> bisect_tiles(np.ones((2, 4)), 2).tolist()
    [[0, 0, 1, 1], [0, 0, 1, 1]]
    """
    weights = np.asarray(weights, dtype=np.float64)
    owner = np.zeros(weights.shape, dtype=np.int32)
    # Every tile weighs a little, so empty regions still split evenly.
    weights = weights + 1e-9 * max(1.0, weights.sum()) / weights.size
    stack = [(0, weights.shape[0], 0, weights.shape[1], parts, 0)]
    while stack:
        y0, y1, x0, x1, k, first = stack.pop()
        if k == 1 or (y1 - y0) * (x1 - x0) == 1:
            owner[y0:y1, x0:x1] = first
            continue
        k_low = k // 2
        block = weights[y0:y1, x0:x1]
        along_x = (x1 - x0) >= (y1 - y0)
        profile = block.sum(axis=0 if along_x else 1)
        cumulative = np.cumsum(profile)
        target = cumulative[-1] * k_low / k
        # The cut (a count of columns or rows on the low side) whose work is nearest the target.
        near = np.searchsorted(cumulative, target)
        options = [c for c in (near, near + 1) if 1 <= c <= len(profile) - 1] or [1]
        cut = int(min(options, key=lambda c: abs(cumulative[c - 1] - target)))
        if along_x:
            stack += [(y0, y1, x0, x0 + cut, k_low, first), (y0, y1, x0 + cut, x1, k - k_low, first + k_low)]
        else:
            stack += [(y0, y0 + cut, x0, x1, k_low, first), (y0 + cut, y1, x0, x1, k - k_low, first + k_low)]
    return owner


def best_parts(part_of_tile, own_samples_per_tile, parts):
    """This rank's TOP_PARTS (part, samples) pairs: the parts holding most of its samples."""
    per_part = np.bincount(part_of_tile.ravel(), weights=own_samples_per_tile.ravel(), minlength=parts)
    order = np.argsort(-per_part, kind="stable")[:TOP_PARTS]
    return [(int(p), float(per_part[p])) for p in order if per_part[p] > 0]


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
