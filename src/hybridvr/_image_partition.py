"""Who composites which pixels: the image units (tiles or quarter tiles) and their owner
ranks, from each unit's predicted work (hybridvr.parallel.partition; docs/parallel.md
"Image partition"). The same on every rank; the picture does not depend on it."""

from __future__ import annotations

import numpy as np

from . import _core
from ._scheme import ImageUnits, tiles_of_ranks
from .parallel import partition

#: Below this many tiles per rank the image partition hands out quarter tiles.
QUARTERS_BELOW_TILES_PER_RANK = 32


def image_units(width, height, ranks, fused):
    """The ImageUnits the image partition hands out: quarter tiles when there are fewer
    than QUARTERS_BELOW_TILES_PER_RANK tiles per rank (a single heavy tile would bound
    the balance), else tiles. The nearest rule (not `fused`) needs whole tiles. The
    picture does not depend on the choice."""
    tiles = -(-width // _core.TILE_SIZE) * -(-height // _core.TILE_SIZE)
    return ImageUnits(width, height, quarters=fused and ranks > 1 and tiles < QUARTERS_BELOW_TILES_PER_RANK * ranks)


def image_partition(comm, ranks):
    """(owner_of_unit, {rank: its units}) of the frame's image units, which every rank
    in `ranks` (the RankFrames this process plays) learns as ``rank.units``."""
    scene = ranks[0].scene
    units = image_units(scene.frame.width, scene.frame.height, comm.size, scene.fused)
    for rank in ranks:
        rank.units = units
    owner_of_unit = _owners(comm, ranks, units)
    units_of = tiles_of_ranks(owner_of_unit, comm.size)
    return owner_of_unit, {rank.rank: units_of[rank.rank] for rank in ranks}


def _owners(comm, ranks, units):
    """owner_of_unit (units.num_units,) int32, the same on every rank
    (hybridvr.parallel.partition): predicted work per image unit (stage-1 samples +
    stage-3 samples from probe rays, after early termination), cut into balanced parts,
    relabelled to the ranks holding their data."""
    scene = ranks[0].scene
    if comm.size == 1:
        return np.zeros(units.num_units, dtype=np.int32)
    overlapping = scene.kernel is not None  # kernel spheres overlap; elements and bricks do not
    grid = partition.ProbeGrid(scene.frame, comm.size, scene.background_depth, overlapping=overlapping,
                               unit=units.size)
    # One dense vector per process, not per rank: the ranks this process plays add into
    # it as they go (SimulatedComm plays hundreds), then one allreduce sums the processes.
    probes = np.zeros((3 if overlapping else 2, grid.size))
    samples = np.zeros(units.num_units)
    for rank in ranks:
        samples += rank.tile_work(grid, probes)
    # The process's sum stands for its last rank's contribution, zeros for the others.
    total = comm.allreduce([0] * (len(ranks) - 1) + [np.concatenate([samples, probes.ravel()])], "sum")
    samples, probes = total[:units.num_units], total[units.num_units:].reshape(len(probes), grid.size)
    work = samples + grid.predicted_stage3(probes[0], probes[1], scene.early_termination, scene.fused,
                                           misses=probes[2] if overlapping else None)
    part_of_unit = partition.partition_tiles(work.reshape(units.units_y, units.units_x), comm.size).ravel()
    reports = comm.allgather([partition.best_parts(part_of_unit, rank.unit_samples, comm.size, rank.footprint_units)
                              for rank in ranks])
    rank_of_part = partition.relabel_parts(reports, comm.size)
    owner_of_unit = rank_of_part[part_of_unit].astype(np.int32)
    predicted = np.bincount(owner_of_unit, weights=work, minlength=comm.size)
    for rank in ranks:
        rank.predicted_work = float(predicted[rank.rank])
    return owner_of_unit
