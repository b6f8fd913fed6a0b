"""Phase-locked ticks over localcan in real time: the torques go out soon after the data they use.

firmware-sim's own 1 ms clock is started 0.1 ms after the host's whole milliseconds, where a fixed
tick (aligned to those milliseconds) finds every estimate almost a period old. The figures
themselves are in `make bench` (section ticks); this holds them to loose bounds on a shared machine.
"""

import pytest

from daemonrig import finish, start_daemon, write_config
from simhost import ProcessSim

from omr_rt.logs.reader import McapLog


def run(tmp_path, channel, tick):
    cfg = write_config(tmp_path, f"[daemon]\ntick = \"{tick}\"\n[firmware_sim]\nphase_s = 0.0001\n",
                       name=f"{tick}.toml")
    sim = ProcessSim(channel, cfg)
    try:
        code, summary, err = finish(start_daemon(channel, cfg, "--duration", 5, log=tmp_path / f"{tick}.mcap"))
    finally:
        sim.stop()
    assert code == 0, err
    return summary


def ages_once_locked(log) -> list[float]:
    """The data age of every tick after the loop said it locked to the boards' phase [us]."""
    locked_ns, ages = None, []
    for topic, ns, m in McapLog(log).messages(topics=["/omr/events", "/omr/timing"]):
        if topic == "/omr/events" and m["event"] == "tick" and m["detail"].startswith("locked"):
            locked_ns = ns
        elif topic == "/omr/timing" and locked_ns is not None:
            ages.append(m["data_age_us"])
    return ages


def test_phase_locked_ticks_use_fresh_data_where_fixed_ones_use_old(tmp_path, channel):
    import numpy as np

    locked = run(tmp_path, channel, "phase_locked")["data_age_us"]
    fixed = run(tmp_path, channel + "f", "fixed")["data_age_us"]
    # locked: [daemon] phase_guard_s (60 us) after the last estimate; fixed: about 0.9 ms after it. Each
    # held against the other, not to a figure: on a stalled machine the simulated boards send late (CI
    # saw a locked p99 of 837 us; a loaded run here a locked p50 of 281 us against 940 us fixed), which
    # is the boards' figure, not the loop's; `make bench` (section ticks) reports the figures
    assert fixed["p50"] > 600 and locked["p50"] < 0.5 * fixed["p50"], (locked, fixed)
    # once locked, most ticks compute on fresh data; with fixed ticks next to none do
    ages = np.array(ages_once_locked(tmp_path / "phase_locked.mcap"))
    fresh = np.mean(ages < 500.0)
    fixed_ages = np.array([m["data_age_us"] for _, _, m in
                           McapLog(tmp_path / "fixed.mcap").messages(topics=["/omr/timing"])])
    assert len(ages) > 4000 and fresh >= 0.67 and np.mean(fixed_ages < 500.0) < 0.2, \
        (fresh, np.mean(fixed_ages < 500.0), np.percentile(ages, [50, 90, 99]))


def test_replay_computes_the_data_age_the_daemon_measured(tmp_path, channel, cli):
    import json

    summary = run(tmp_path, channel, "phase_locked")
    result = cli("replay", tmp_path / "phase_locked.mcap", "--json")
    assert result.returncode == 0, result.stderr
    replayed = json.loads(result.stdout)["data_age_us"]
    assert replayed["p50"] == pytest.approx(summary["data_age_us"]["p50"], abs=1.0)
    assert replayed["p99"] == pytest.approx(summary["data_age_us"]["p99"], abs=2.0)
