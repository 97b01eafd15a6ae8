"""RenderResult.stats is consistent with itself: the top-level counts are the sums over
``stats["ranks"]`` (DESIGN "Stats"), what ranks send is what ranks receive, and the
imbalance figures are max / mean over the per-rank dicts, recomputed here from them.
Under SimulatedComm here; under ``mpiexec -n 3`` in tests/test_mpi.py (the same check)."""
import numpy as np
import pytest

import hybridvr
from hybridvr.demo import demo_grid, demo_points, demo_tets
from hybridvr.parallel import SimulatedComm

#: DESIGN's per-rank counts, which rank 0's top level sums (plus values_inf, see docs/architecture.md).
COUNTS = ("elements_sampled", "elements_deferred", "elements_skipped_degenerate", "samples_stage1", "samples_stage3",
          "kernel_updates", "samples_sent", "samples_received", "elements_sent", "elements_received", "bytes_sent",
          "bytes_received", "sample_store_peak_bytes", "samples_nan", "values_inf")


def _imbalance(work):
    """max / mean over ranks (1 when there is no work at all)."""
    work = np.asarray(work, dtype=np.float64)
    return float(work.max() / work.mean()) if work.mean() > 0 else 1.0


def assert_stats_consistent(stats, ranks):
    per_rank = stats["ranks"]
    assert len(per_rank) == ranks
    for key in COUNTS:
        assert all(isinstance(r[key], int) and r[key] >= 0 for r in per_rank), key
        assert stats[key] == sum(r[key] for r in per_rank), key
    assert stats["samples_sent"] == stats["samples_received"]
    assert stats["elements_sent"] == stats["elements_received"]
    assert stats["bytes_sent"] == stats["bytes_received"]
    want = {
        "stage1": _imbalance([r["samples_stage1"] + r["elements_sampled"] for r in per_rank]),
        "post_exchange": _imbalance([r["samples_kept"] + r["samples_received"] + r["samples_stage3"] for r in per_rank]),
        "predicted": _imbalance([r["predicted_work"] for r in per_rank]),
    }
    for key, value in want.items():
        assert stats["imbalance"][key] == pytest.approx(value, rel=1e-12), key


def _tets():
    d = demo_tets(n=8)
    return hybridvr.UnstructuredMesh(d["points"], {"tetra": d["tetra"]}, point_data=d["point_data"])


DATA = {"tets": _tets, "grid": lambda: demo_grid(16), "points": lambda: demo_points(4000, seed=2)}


@pytest.mark.parametrize("ranks", [1, 3])
@pytest.mark.parametrize("kind", list(DATA))
def test_top_level_stats_are_sums_over_ranks(kind, ranks):
    result = hybridvr.render(DATA[kind](), width=48, height=40, samples=48, large_element_samples=20,
                             comm=SimulatedComm(ranks))
    stats = result.stats
    assert stats["samples_stage1"] + stats["samples_stage3"] > 1000
    if ranks > 1:
        assert stats["samples_sent"] + stats["elements_sent"] > 0  # the exchange did something
    assert_stats_consistent(stats, ranks)
