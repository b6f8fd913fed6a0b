"""RunStats: deadline misses and skipped ticks counted exactly, states summarised block by block."""

import pytest

from omr_rt.metrics.runstats import SUMMARY_BLOCK, RunStats

LOWER, UPPER = (-0.2, -0.2, -0.3), (0.25, 0.25, 0.3)


def stats(period_s=0.001):
    return RunStats("bv", "daisy", period_s, LOWER, UPPER)


LATENCIES_US = [0.0, 120.0, 499.9, 500.0, 500.0001, 2500.0, 15_000.0]
MISSED = [0, 0, 0, 0, 1, 2, 50]


@pytest.mark.parametrize("period_s, misses", [(0.001, 3), (0.002, 2), (0.0002, 6), (0.5, 0)])
def test_a_deadline_miss_is_a_wake_up_later_than_half_a_period(period_s, misses):
    """At 1 kHz the limit is 500 us: 500.0001, 2500 and 15000 miss, 500.0 does not. At 500 Hz
    (1000 us) two miss, at 5 kHz (100 us) six, at 2 Hz none."""
    s = stats(period_s)
    for latency, missed in zip(LATENCIES_US, MISSED):
        s.add_timing(latency, 10.0 + latency / 100, missed)
    assert s.ticks == 7 and s.deadline_misses == misses and s.skipped_ticks == 53
    out = s.result()
    assert (out["ticks"], out["deadline_misses"], out["skipped_ticks"]) == (7, misses, 53)
    assert out["wake_latency_us"] == {"p50": 501.0, "p99": 15_000.0, "max": 15_000.0}
    assert out["compute_us"] == {"p50": 16.0, "p99": 160.0, "max": 160.0}


def test_on_time_ticks_are_no_misses():
    s = stats()
    for k in range(10_000):
        s.add_timing(k % 500, 20.0, 0)  # up to 499 us late: inside half a period
    assert s.ticks == 10_000 and s.deadline_misses == 0 and s.skipped_ticks == 0


def test_states_are_summarised_across_block_boundaries():
    """2500 states, 1 ms apart (blocks of 1000). The last velocity outside the bounds is state 999,
    the last of the first block; the last position error >= 0.01 is state 1999, the last of the
    second; the largest torque is at state 2100."""
    s = stats()
    assert SUMMARY_BLOCK == 1000
    for k in range(2500):
        t = k * 0.001
        qdot = (0.3 if k == 999 else 0.1, 0.0, 0.0)
        q = (0.0, 0.02 if k <= 1999 else 0.001, 0.0)
        tau = (-7.5 if k == 2100 else 1.0, 0.5, 0.25)
        s.add_state(t, q, qdot, (0.0, 0.0, 0.0), tau)
    out = s.result(log="x.mcap")
    assert (out["controller"], out["trajectory"], out["dt_s"]) == ("bv", "daisy", 0.001)
    assert out["lower_bounds"] == list(LOWER) and out["upper_bounds"] == list(UPPER)
    assert out["duration_s"] == 2.499
    assert out["time_inside_bounds_s"] == 1.0 and out["time_to_converge_s"] == 2.0
    assert out["max_abs_velocity"] == [0.3, 0.0, 0.0]
    assert out["max_bound_violation"] == pytest.approx([0.05, 0.0, 0.0], abs=1e-15)
    assert out["max_abs_torque"] == [7.5, 0.5, 0.25]
    assert out["final_position_error"] == [0.0, 0.001, 0.0]
    assert out["log"] == "x.mcap"
    assert s.summary.samples == 2500


def test_no_control_step_gives_the_timing_keys_only():
    s = stats()
    s.add_timing(600.0, 30.0, 2)
    s.frames["rx"] = 12
    out = s.result(exit_code=3)
    assert out == {"controller": "bv", "trajectory": "daisy", "ticks": 1, "deadline_misses": 1, "skipped_ticks": 2,
                   "wake_latency_us": {"p50": 600.0, "p99": 600.0, "max": 600.0},
                   "compute_us": {"p50": 30.0, "p99": 30.0, "max": 30.0},
                   "data_age_us": {"p50": 0.0, "p99": 0.0, "max": 0.0},
                   "frames": {"rx": 12, "tx": 0, "invalid": 0, "dropped": 0, "torque_commands": 0, "foreign": 0,
                              "inconsistent": 0, "send_errors": 0},
                   "exit_code": 3}
    out["frames"]["rx"] = 0
    assert s.frames["rx"] == 12  # the result holds a copy


def test_states_are_summarised_a_block_at_a_time():
    """Constant memory: the states wait in a block of SUMMARY_BLOCK, summarised when it is full."""
    s = stats()
    for k in range(SUMMARY_BLOCK - 1):
        s.add_state(k * 0.001, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert s.summary.samples == 0
    s.add_state(1.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert s.summary.samples == SUMMARY_BLOCK
    s.add_state(1.001, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert s.summary.samples == SUMMARY_BLOCK
    s.flush()
    assert s.summary.samples == SUMMARY_BLOCK + 1
    s.flush()  # nothing waits: nothing added
    assert s.summary.samples == SUMMARY_BLOCK + 1


def test_a_new_run_has_counted_nothing():
    s = stats()
    assert (s.ticks, s.deadline_misses, s.skipped_ticks) == (0, 0, 0)
    assert s.frames == {"rx": 0, "tx": 0, "invalid": 0, "dropped": 0, "torque_commands": 0, "foreign": 0,
                        "inconsistent": 0, "send_errors": 0}
