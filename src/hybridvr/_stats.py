"""The counters of a frame (``RenderResult.stats``): every rank's, their sums, the
seconds per stage and the load imbalance."""

from __future__ import annotations

import time

import numpy as np

#: Counters summed over the ranks (each rank's are in ``stats["ranks"]``).
SUMMED = ("elements_sampled", "elements_deferred", "elements_skipped_degenerate", "elements_culled",
          "elements_transparent",
          "samples_stage1", "samples_stage3", "samples_nearest", "samples_overlapping", "samples_sent",
          "samples_received", "elements_sent", "elements_received", "bytes_sent", "bytes_received",
          "sample_store_peak_bytes", "samples_nan", "samples_composited", "kernel_updates", "values_inf")
#: The stages of a frame, as ``stats["seconds"]`` names them (with ``"total"``, the whole call).
STAGES = ("scene", "stage1", "partition", "exchange", "stage3", "composite", "collect")


def collect_stats(comm, ranks, seconds, passes):
    """The frame's stats dict, the same on every rank (one allgather)."""
    per_rank = comm.allgather([{**{key: int(rank.stats[key]) for key in SUMMED},
                                "samples_kept": int(rank.samples_kept),
                                "stage1_threshold": int(rank.stage1_threshold),
                                "predicted_work": float(getattr(rank, "predicted_work", 0.0))} for rank in ranks])
    stats = {key: sum(r[key] for r in per_rank) for key in SUMMED}
    stats.update(passes=passes, ranks=per_rank)
    stats["seconds"] = {name: seconds.get(name, 0.0) for name in STAGES}
    # The whole render() call: the stages, and what comes between and before them.
    stats["seconds"]["total"] = time.perf_counter() - seconds.started

    def imbalance(work):
        work = np.asarray(work, dtype=np.float64)
        return float(work.max() / work.mean()) if work.mean() > 0 else 1.0

    stats["imbalance"] = {
        "stage1": imbalance([r["samples_stage1"] + r["elements_sampled"] for r in per_rank]),
        "post_exchange": imbalance([r["samples_kept"] + r["samples_received"] + r["samples_stage3"] for r in per_rank]),
        # What the image partition expected post_exchange to be (1.0 with one rank).
        "predicted": imbalance([r["predicted_work"] for r in per_rank]),
    }
    return stats
