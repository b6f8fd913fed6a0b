"""The run summary against hand-computed values, over block boundaries."""

import numpy as np
import pytest

from omr_rt.metrics.summary import SummaryAccumulator, format_table

LOWER, UPPER = (-0.2, -0.2, -0.3), (0.25, 0.25, 0.3)
T0 = 2.0  # the first sample's time [s]: times are counted from it


def samples():
    """10 samples 0.1 s apart. Velocity outside the bounds at samples 1 (x 0.05 above), 2 (y 0.01
    below) and 4 (x 0.06 below): inside from sample 5 (t = 2.5) on. Position error >= 0.01 until
    sample 6 (x 0.05 through 6, phi 0.02 through 2): converged from sample 7 (t = 2.7) on."""
    t = T0 + 0.1 * np.arange(10)
    qdot = np.tile([0.1, 0.0, 0.1], (10, 1))
    qdot[1, 0], qdot[2, 1], qdot[4, 0] = 0.3, -0.21, -0.26
    q_d = np.zeros((10, 3))
    q = np.zeros((10, 3))
    q[:7, 0], q[7:, 0], q[:3, 2] = 0.05, 0.005, -0.02
    tau = np.tile([0.5, -0.5, 0.1], (10, 1))
    tau[3] = [-2.5, 1.0, 0.0]
    return t, q, qdot, q_d, tau


def summarise(blocks, data=None):
    t, q, qdot, q_d, tau = samples() if data is None else data
    acc = SummaryAccumulator("bv", "daisy", 0.1, LOWER, UPPER)
    for start, stop in blocks:
        acc.add(t[start:stop], q[start:stop], qdot[start:stop], q_d[start:stop], tau[start:stop])
    return acc.result()


WHOLE = [(0, 10)]
SPLITS = [WHOLE, [(0, 5), (5, 10)], [(0, 7), (7, 10)], [(0, 1), (1, 5), (5, 6), (6, 7), (7, 10)],
          [(k, k + 1) for k in range(10)], [(0, 5), (5, 5), (5, 10)]]


@pytest.mark.parametrize("blocks", SPLITS, ids=lambda b: "|".join(f"{s}-{e}" for s, e in b))
def test_hand_computed_summary_for_any_split_into_blocks(blocks):
    """The splits include blocks ending on the last bad sample (4 and 6), whose end is then the
    next block's first time."""
    s = summarise(blocks)
    assert s["controller"] == "bv" and s["trajectory"] == "daisy" and s["dt_s"] == 0.1
    assert s["duration_s"] == 0.9
    assert s["lower_bounds"] == list(LOWER) and s["upper_bounds"] == list(UPPER)
    assert s["max_abs_velocity"] == pytest.approx([0.3, 0.21, 0.1], abs=1e-15)
    assert s["max_bound_violation"] == pytest.approx([0.06, 0.01, 0.0], abs=1e-15)
    assert s["time_inside_bounds_s"] == 0.5
    assert s["time_to_converge_s"] == 0.7
    assert s["max_abs_torque"] == [2.5, 1.0, 0.1]
    assert s["final_position_error"] == [0.005, 0.0, 0.0]


def test_still_outside_or_unconverged_at_the_last_sample_is_none():
    t, q, qdot, q_d, tau = samples()
    qdot[9, 2] = 0.31
    q[9, 1] = -0.01  # exactly the tolerance: not converged
    for blocks in ([(0, 10)], [(0, 9), (9, 10)], [(0, 10), (10, 10)]):
        s = summarise(blocks, (t, q, qdot, q_d, tau))
        assert s["time_inside_bounds_s"] is None and s["time_to_converge_s"] is None
        assert s["max_bound_violation"][2] == pytest.approx(0.01, abs=1e-15)
        assert s["final_position_error"] == [0.005, 0.01, 0.0]


def test_always_inside_and_converged_is_zero():
    t, q, qdot, q_d, tau = samples()
    qdot[:] = 0.0
    q[:] = 0.0099
    s = summarise([(0, 4), (4, 10)], (t, q, qdot, q_d, tau))
    assert s["time_inside_bounds_s"] == 0.0 and s["time_to_converge_s"] == 0.0
    assert s["max_bound_violation"] == [0.0, 0.0, 0.0]


def test_bad_only_at_the_first_sample_ends_at_the_second():
    t, q, qdot, q_d, tau = samples()
    qdot[:] = 0.0
    qdot[0, 1] = 0.26
    q[:] = 0.0
    q[0, 2] = 0.5
    for blocks in ([(0, 10)], [(0, 1), (1, 10)]):
        s = summarise(blocks, (t, q, qdot, q_d, tau))
        assert s["time_inside_bounds_s"] == 0.1 and s["time_to_converge_s"] == 0.1


def test_an_empty_run_has_no_summary():
    acc = SummaryAccumulator("ct", "circle", 0.001, LOWER, UPPER)
    acc.add([], np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
    with pytest.raises(ValueError, match="^empty run$"):
        acc.result()


def test_format_table_puts_runs_side_by_side():
    bv = summarise(WHOLE)
    never = dict(bv, controller="ct", time_inside_bounds_s=None)
    lines = format_table([bv, never]).splitlines()
    assert lines[0].split() == ["controller", "bv", "ct"]
    assert lines[7].split("  ")[0] == "inside bounds after [s]" and lines[7].split()[-2:] == ["0.500", "never"]
    assert lines[8].split()[-2:] == ["0.700", "0.700"]
    assert len(lines) == 11
