"""A small `max_memory` makes the render defer more items to the memory-bounded stage 3
(stage 1's threshold drops) and go through the store in several depth windows; the
image must keep every byte (DESIGN "Determinism"), for every data kind: the tets'
check is in tests/test_render.py, grids, curvilinear grids and points are here."""
import numpy as np
import pytest

import hybridvr
from hybridvr.demo import demo_curvilinear, demo_grid, demo_points

#: Per kind: the data, the render's size (more than one depth window of 64 slices) and
#: the budget that does not fit stage 1. A grid's bricks are 8+ cells wide: its image is
#: small and its threshold high, so that stage 1 has bricks to give up.
CASES = {
    "grid": (lambda: demo_grid(64), dict(width=48, height=48, samples=160, large_element_samples=4000), "100KB"),
    "curvilinear": (lambda: demo_curvilinear((20, 30, 20)), dict(width=96, height=96, samples=200), "1MB"),
    "points": (lambda: demo_points(60_000, seed=4), dict(width=96, height=96, samples=200), "1MB"),
}


@pytest.mark.parametrize("kind", list(CASES))
def test_memory_passes_keep_the_image(kind):
    make, kw, budget = CASES[kind]
    data = make()
    free = hybridvr.render(data, max_memory="20GB", **kw)
    tight = hybridvr.render(data, max_memory=budget, **kw)
    threshold = kw.get("large_element_samples", 100)
    assert free.stats["ranks"][0]["stage1_threshold"] == threshold and free.stats["elements_sampled"] > 0
    assert tight.stats["ranks"][0]["stage1_threshold"] < threshold  # stage 1 did not fit: more went to stage 3
    assert tight.stats["elements_deferred"] > free.stats["elements_deferred"]
    assert tight.stats["sample_store_peak_bytes"] < free.stats["sample_store_peak_bytes"]
    assert tight.stats["passes"] == free.stats["passes"] == -(-kw["samples"] // hybridvr._core.STAGE3_WINDOW) > 1
    assert free.rgba[..., 3].max() > 0.3
    if kind == "points":
        # Kernel totals are float32 sums: a point moved from stage 1 to stage 3 adds in
        # another order, which changes the last bits (DESIGN allows 1/255 for the kernel).
        assert np.abs(tight.rgba - free.rgba).max() <= 1e-6
    else:
        assert tight.rgba.tobytes() == free.rgba.tobytes()
