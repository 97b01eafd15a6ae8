"""hybridvr.mesh.field_summary / histogram_bars: the numbers `hybridvr info` shows per field."""

import numpy as np
import pytest

from hybridvr.mesh import field_summary, histogram_bars


def test_percentiles_and_histogram_match_closed_forms():
    values = np.arange(1001, dtype=np.float64)  # 0..1000: the q-th percentile is 10 q
    values = np.concatenate([values, [np.nan, np.inf, -np.inf]])
    summary = field_summary(np.random.default_rng(3).permutation(values), bins=10)
    assert (summary["min"], summary["p1"], summary["p50"], summary["p99"], summary["max"]) == (0, 10, 500, 990, 1000)
    assert summary["finite"] == 1001 and summary["nonfinite"] == 3
    assert summary["counts"].tolist() == [100] * 9 + [101]  # the last bin holds its right edge
    np.testing.assert_allclose(summary["edges"], np.linspace(0, 1000, 11))


def test_a_constant_and_an_empty_field():
    constant = field_summary(np.full(7, 2.5), bins=4)
    assert constant["min"] == constant["p50"] == constant["max"] == 2.5 and constant["counts"].sum() == 7
    empty = field_summary([np.nan, np.nan], bins=4)
    assert empty["min"] is None and empty["p99"] is None and empty["nonfinite"] == 2
    assert histogram_bars(empty["counts"]) == "    "


def test_bars_are_log_scaled_and_keep_a_tail_visible():
    counts = [5_000_000, 0, 3, 0, 1]
    bars = histogram_bars(counts)
    assert len(bars) == 5 and bars[0] == "█" and bars[1] == bars[3] == " "
    assert bars[2] != " " and bars[4] != " "  # 3 values and 1 value next to five million
    heights = [" ▁▂▃▄▅▆▇█".index(c) for c in histogram_bars([1, 2, 4, 8, 1000])]
    assert heights == sorted(heights) and heights[-1] == 8


@pytest.mark.parametrize("bins", [1, 24])
def test_histogram_counts_every_finite_value(bins):
    values = np.random.default_rng(8).lognormal(size=5000)
    summary = field_summary(values, bins=bins)
    assert summary["counts"].sum() == 5000 and len(summary["counts"]) == bins
    assert len(histogram_bars(summary["counts"])) == bins
