"""Section 4.1 of the paper, reproduced with numbers."""

import json

import pytest
from mcap.reader import make_reader

from omr_rt import config as config_mod
from omr_rt.metrics.summary import summarize
from omr_rt.analysis.simulator import setup_from, simulate


@pytest.fixture(scope="module")
def paper_runs():
    cfg = config_mod.from_dict({}, "<paper>")
    return {k: summarize(simulate(cfg, setup_from(cfg, controller=k))) for k in ("bv", "ct")}


def test_ct_tracks_but_leaves_the_bounds_widely(paper_runs):
    ct = paper_runs["ct"]
    assert ct["time_to_converge_s"] < 1.5
    assert ct["max_abs_velocity"][2] > 1.5  # the paper reports about 1.5 rad/s
    assert min(ct["max_bound_violation"]) > 0.5


def test_bv_keeps_the_bounds_after_a_short_transient(paper_runs):
    bv = paper_runs["bv"]
    bounds = [max(-lo, hi) for lo, hi in zip(bv["lower_bounds"], bv["upper_bounds"])]
    # discrete-time overshoot at a 1 ms step: below 3 % of the bound on every axis
    for violation, bound in zip(bv["max_bound_violation"], bounds):
        assert violation <= 0.03 * bound
    assert bv["time_inside_bounds_s"] <= 0.05


def test_bv_converges_more_slowly_than_ct(paper_runs):
    bv, ct = paper_runs["bv"], paper_runs["ct"]
    assert bv["time_to_converge_s"] is not None and bv["time_to_converge_s"] < 5.0
    assert bv["time_to_converge_s"] > 2 * ct["time_to_converge_s"]
    assert max(bv["final_position_error"]) < 1e-3


def test_rk4_and_model_mismatch():
    cfg = config_mod.from_dict({"plant": {"mass_kg": 14.0}}, "<mismatch>")
    rec = simulate(cfg, setup_from(cfg, controller="bv", duration=10.0, integrator="rk4"))
    s = summarize(rec)
    assert s["time_to_converge_s"] is not None
    assert max(s["max_bound_violation"]) < 0.03 * 0.3


def test_regulation_to_a_constant_pose():
    cfg = config_mod.from_dict({}, "<paper>")
    s = summarize(simulate(cfg, setup_from(cfg, "bv", "constant", 10.0)))
    assert max(s["final_position_error"]) < 1e-4


def test_cli_json_log_and_plot(tmp_path, cli):
    log, plot = tmp_path / "bv.mcap", tmp_path / "bv.png"
    result = cli("simulate", "--duration", "2", "--json", "--log", log, "--plot", plot)
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert set(summary) == {
        "controller", "trajectory", "duration_s", "dt_s", "lower_bounds", "upper_bounds",
        "max_abs_velocity", "max_bound_violation", "time_inside_bounds_s", "time_to_converge_s",
        "max_abs_torque", "final_position_error"}
    assert summary["duration_s"] == 2.0 and summary["dt_s"] == 0.001
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and plot.stat().st_size > 50_000
    # the log decodes with the mcap library and json alone, as Foxglove would
    with open(log, "rb") as fh:
        reader = make_reader(fh)
        summary_rec = reader.get_summary()
        schema_encodings = {s.encoding for s in summary_rec.schemas.values()}
        assert schema_encodings == {"jsonschema"}
        states = [json.loads(m.data) for _, ch, m in reader.iter_messages(topics=["/omr/state"])]
        metadata = list(reader.iter_metadata())
    assert len(states) == 2001
    assert states[0]["t"] == 0.0 and states[-1]["t"] == pytest.approx(2.0)
    assert set(states[5]) == {"t", "q", "qdot", "q_d", "qdot_d", "qddot_d", "tau", "tau_ct", "tau_lv", "f", "a"}
    assert max(abs(v) for v in states[-1]["qdot"]) <= 0.3 * 1.03
    assert metadata[0].name == "omr_rt.config"
    assert summary_rec.statistics.chunk_count >= 2  # a chunk per second of log time


def test_cli_compare_prints_both(cli):
    result = cli("simulate", "--compare", "--duration", "3", "--json")
    assert result.returncode == 0, result.stderr
    runs = json.loads(result.stdout)
    assert [r["controller"] for r in runs] == ["bv", "ct"]
    assert runs[1]["max_bound_violation"][2] > runs[0]["max_bound_violation"][2]


def test_summary_over_blocks_equals_summary_at_once():
    from omr_rt.metrics.summary import SummaryAccumulator

    cfg = config_mod.from_dict({}, "<paper>")
    rec = simulate(cfg, setup_from(cfg, controller="bv", duration=4.0))
    whole = summarize(rec)
    for block in (1, 7, 333, 4001):
        acc = SummaryAccumulator(rec.controller, rec.trajectory, rec.dt_s, rec.lower_bounds, rec.upper_bounds)
        for start in range(0, len(rec.t), block):
            sl = slice(start, start + block)
            acc.add(rec.t[sl], rec.q[sl], rec.qdot[sl], rec.q_d[sl], rec.tau[sl])
        assert acc.result() == whole


@pytest.mark.parametrize("kind", ["bv", "ct"])
def test_known_friction_is_cancelled_and_unknown_friction_costs_tracking(kind):
    friction = "viscous_friction_nm_s_per_rad = [0.004, 0.005, 0.006]\ncoulomb_friction_nm = [0.002, 0.003, 0.0025]\n"
    frictionless = config_mod.load_string("")
    known = config_mod.load_string("[robot]\n" + friction)  # the controller's model has it: eq. (8) cancels it
    unknown = config_mod.load_string("[plant]\n" + friction)  # only the plant has it
    setup = setup_from(frictionless, kind, duration=10.0)
    runs = {name: simulate(cfg, setup) for name, cfg in
            (("frictionless", frictionless), ("known", known), ("unknown", unknown))}
    # with the friction known the closed loop is (9) / (23) again: the same motion, only more torque
    assert abs(runs["known"].q - runs["frictionless"].q).max() < 1e-9
    assert abs(runs["known"].tau - runs["frictionless"].tau).max() > 1e-3
    late = runs["unknown"].t > 5.0  # once converged: the error friction leaves, mostly in phi
    assert abs(runs["unknown"].q - runs["unknown"].q_d)[late].max() > 0.02
    assert abs(runs["known"].q - runs["known"].q_d)[late].max() < 1e-3
