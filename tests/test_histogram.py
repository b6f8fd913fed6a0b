"""The timing histogram against hand-computed percentiles: 1 us bins, upper edges, the exact maximum."""

import pytest

from omr_rt.metrics.histogram import Histogram


def filled(values, top_us=20_000):
    h = Histogram(top_us)
    for v in values:
        h.add(v)
    return h


def test_empty_is_zero():
    h = Histogram()
    assert h.n == 0 and h.percentile(50) == 0.0 and h.summary() == {"p50": 0.0, "p99": 0.0, "max": 0.0}


def test_percentiles_are_upper_bin_edges_capped_by_the_maximum():
    # bins: 0 -> [0.2], 1 -> [1.5, 1.7], 3 -> [3.2], 10 -> [10.9]
    h = filled([3.2, 0.2, 10.9, 1.7, 1.5])
    assert h.n == 5 and h.maximum == 10.9
    assert h.percentile(20) == 1.0  # rank 1: bin 0 holds it, upper edge 1 us
    assert h.percentile(21) == 2.0  # rank 1.05: bin 1
    assert h.percentile(50) == 2.0  # rank 2.5: bin 1 (3 values up to it)
    assert h.percentile(60) == 2.0  # rank 3.0
    assert h.percentile(61) == 4.0  # rank 3.05: bin 3
    assert h.percentile(80) == 4.0
    assert h.percentile(99) == 10.9  # bin 10's edge is 11, above the largest value: the maximum
    assert h.percentile(100) == 10.9
    assert h.summary() == {"p50": 2.0, "p99": 10.9, "max": 10.9}


def test_a_thousand_ticks_p50_p99_and_max():
    """990 ticks of 5.x us, 9 of 120.25 us and one stall of 7654.32 us: p50 and p99 6 us (the 990th
    value is the last 5.x), p99.1 121 us, the maximum exact."""
    values = [5.0 + (k % 10) / 10 for k in range(990)] + [120.25] * 9 + [7654.32]
    h = filled(values)
    assert h.percentile(50) == 6.0
    assert h.percentile(99) == 6.0  # rank 990: the 990th value is the last 5.x
    assert h.percentile(99.1) == 121.0  # rank 991: the first 120.25
    assert h.percentile(99.85) == 121.0  # rank 998.5: the last 120.25
    assert h.percentile(99.95) == 7654.32  # rank 999.5: the stall; bin edge 7655 capped by the maximum
    assert h.summary() == {"p50": 6.0, "p99": 6.0, "max": 7654.3}
    assert sum(h.counts) == 1000 and h.counts[5] == 990 and h.counts[120] == 9 and h.counts[7654] == 1


def test_values_past_the_top_are_kept_in_the_last_bin_and_the_maximum():
    h = filled([1.0, 2.0, 99.9, 100.0, 150.0, 5000.5], top_us=100)
    assert len(h.counts) == 101 and h.counts[1] == 1 and h.counts[2] == 1 and h.counts[99] == 1
    assert h.counts[100] == 3 and h.maximum == 5000.5
    assert h.percentile(100) == 101.0  # the last bin's edge: past the top, only the maximum is exact
    assert h.summary()["max"] == 5000.5


def test_negative_and_zero_values_go_to_the_first_bin():
    h = filled([-3.0, 0.0, 0.5])
    assert h.counts[0] == 3 and h.maximum == 0.5
    assert h.percentile(50) == 0.5  # bin 0's edge 1 us, capped by the maximum
    h.add(0.999)
    h.add(1.0)  # 1 us is the second bin's lower edge
    assert h.counts[0] == 4 and h.counts[1] == 1


def test_summary_rounds_the_maximum_to_a_tenth():
    assert filled([12.34]).summary() == {"p50": 12.34, "p99": 12.34, "max": 12.3}
    assert filled([12.36]).summary()["max"] == pytest.approx(12.4)


def test_the_default_top_is_20_ms():
    h = Histogram()
    for v in (19_999.5, 20_000.0, 25_000.0):
        h.add(v)
    assert len(h.counts) == 20_001 and h.counts[19_999] == 1 and h.counts[20_000] == 2


def test_summary_is_the_50th_and_99th_percentiles():
    """100 values, one per bin 0..99: the p-th percentile is the upper edge of bin p - 1."""
    h = filled([k + 0.5 for k in range(100)])
    assert (h.percentile(49), h.percentile(50), h.percentile(51)) == (49.0, 50.0, 51.0)
    assert (h.percentile(98), h.percentile(99)) == (98.0, 99.0)
    assert h.summary() == {"p50": 50.0, "p99": 99.0, "max": 99.5}
