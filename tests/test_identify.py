"""``omr-rt identify`` on logs of the daemon driving firmware-sim over localcan, lockstep and real time.

The simulated robot differs from the controller's [robot] as a real one would:
10 % more mass, 20 % less body inertia, viscous and Coulomb friction on each
wheel. One 30 s excitation run identifies it; the daisy with BV then tracks
better with the identified [robot] than with the nominal one. Bad input gets
one line and exit 2.
"""

import json
import math
import os

import numpy as np
import pytest

from omr_rt import config as config_mod
from omr_rt.cli.main import main
from omr_rt.identification.filtering import overlap_factor
from omr_rt.identification.identify import WINDOW_S, hop_of, regression_of
from omr_rt.identification.leastsquares import robust_solve
from omr_rt.identification.logdata import read_run
from omr_rt.identification.regressor import Geometry
from omr_rt.control.model import RobotModel
from omr_rt.logs.layout import STATE_TOPIC, TX_TOPIC
from omr_rt.logs.reader import McapLog
from omr_rt.logs.writer import LogWriter

from daemonrig import finish, start_daemon, write_config
from simhost import ProcessSim

PLANT = {"mass_kg": 11.83 * 1.1, "body_inertia_kg_m2": 0.0127 * 0.8, "wheel_inertia_kg_m2": 5.82e-4,
         "viscous_friction_nm_s_per_rad": [0.004, 0.005, 0.006], "coulomb_friction_nm": [0.002, 0.003, 0.0025]}
MISMATCH = ("[plant]\n" + "".join(f"{k} = {v!r}\n" for k, v in PLANT.items() if k != "wheel_inertia_kg_m2")
            + "[trajectory]\nduration_s = 30.0\n")


def record(folder, name, extra, *args, lockstep=True, duration=30):
    """A run of the daemon against firmware-sim as two processes; returns its log."""
    folder.mkdir(exist_ok=True)
    cfg = write_config(folder, extra, name=f"{name}.toml", base=False)
    channel, log = f"id{name}", folder / f"{name}.mcap"
    sim = ProcessSim(channel, cfg, lockstep=lockstep)
    flags = ["--lockstep"] if lockstep else []
    try:
        code, summary, err = finish(start_daemon(channel, cfg, *flags, "--duration", duration, *args, log=log))
        assert code == 0, (err, summary and summary["exit_reason"])
    finally:
        sim.stop()
    return log


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The module's recordings share a folder, and a localcan folder of their own (the per-test one
    comes too late for a module fixture)."""
    folder = tmp_path_factory.mktemp("identify")
    bus = tmp_path_factory.mktemp("identify-bus")
    bus.chmod(0o700)
    previous = os.environ.get("OMR_LOCALCAN_DIR")
    os.environ["OMR_LOCALCAN_DIR"] = str(bus)
    yield folder
    if previous is None:
        os.environ.pop("OMR_LOCALCAN_DIR", None)
    else:
        os.environ["OMR_LOCALCAN_DIR"] = previous


@pytest.fixture(scope="module")
def lockstep_log(runs):
    return record(runs, "lockstep", MISMATCH, "--trajectory", "excitation")


# a shared machine stalls for hundreds of ms now and then: limits that ride it out (the fit leaves the
# stalled intervals out; the faults are not what this is about)
STALLS = "[daemon]\nmax_encoder_age_s = 1.0\nheartbeat_timeout_s = 2.0\n[firmware_sim]\nwatchdog_timeout_s = 1.0\n"


@pytest.fixture(scope="module")
def realtime_log(runs):
    return record(runs, "realtime", MISMATCH + STALLS, "--trajectory", "excitation", lockstep=False)


def identify(capsys, *args):
    code = main(["identify", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def identified(capsys, log, *args):
    code, out, err = identify(capsys, log, "--json", *args)
    assert code == 0, err
    return json.loads(out)


def assert_recovers_the_plant(result):
    errors = {k: np.round(100 * (np.divide(result[k]["value"], v) - 1), 4).tolist() for k, v in PLANT.items()}
    print(f"identified, error [%]: {errors}; left out {result['left_out']} of "
          f"{result['equations'] + result['left_out']} equations")
    for key in ("mass_kg", "body_inertia_kg_m2", "wheel_inertia_kg_m2"):
        assert result[key]["value"] == pytest.approx(PLANT[key], rel=0.03), key
        low, high = result[key]["ci95"]
        assert low < result[key]["value"] < high
    for key in ("viscous_friction_nm_s_per_rad", "coulomb_friction_nm"):
        assert result[key]["value"] == pytest.approx(PLANT[key], rel=0.10), key
        assert len(result[key]["ci95"]) == 2 and len(result[key]["ci95"][0]) == 3
    assert result["condition_number"] < 1e3 and result["residual"] < 1e-3  # N m
    assert abs(result["torque_delay_s"]["value"]) < 1e-4


def test_identifies_the_plant_from_a_lockstep_run(capsys, lockstep_log):
    result = identified(capsys, lockstep_log)
    assert_recovers_the_plant(result)
    # lockstep: the windows fit to float32 rounding, which grows with the speeds: a few lie beyond
    # four robust sigmas of the others' and are left out
    assert result["left_out"] < 0.1 * (result["equations"] + result["left_out"])


def test_identifies_the_plant_from_a_realtime_run(capsys, realtime_log):
    result = identified(capsys, realtime_log)
    assert_recovers_the_plant(result)
    # windows hit by a torque that reached the boards a step late, or a stall, are left out
    assert result["left_out"] < 0.5 * (result["equations"] + result["left_out"])


def test_a_table_a_plot_and_a_robot_section_the_daemon_takes(capsys, lockstep_log, tmp_path):
    code, out, err = identify(capsys, lockstep_log, "--plot", tmp_path / "fit.png", "--write-config",
                              tmp_path / "robot.toml")
    assert code == 0, err
    assert "mass_kg" in out and "+10.0 %" in out and "-20.0 %" in out and "condition number" in out
    assert (tmp_path / "fit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    robot = config_mod.load_file(tmp_path / "robot.toml").robot  # the loader's checks pass
    for key, value in PLANT.items():
        assert getattr(robot, key) == pytest.approx(value, rel=0.03 if "friction" not in key else 0.1), key
    assert robot.wheel_radius_m == 0.0625 and robot.wheel_angles_deg == (30.0, -90.0, 150.0)
    assert main(["check-config", str(tmp_path / "robot.toml")]) == 0


def tracking_errors(log, after_s=5.0):
    """{control step: q - q_d} of a run after ``after_s`` (once the start, the same for both, has settled)."""
    return {round(m["t"] * 1000): np.subtract(m["q"], m["q_d"])
            for _, _, m in McapLog(log).messages(topics=[STATE_TOPIC]) if m["t"] >= after_s}


def rms_over(errors, steps):
    return np.sqrt(np.mean([errors[k] ** 2 for k in steps], axis=0))


def test_the_identified_robot_tracks_the_daisy_better(capsys, runs, lockstep_log, tmp_path):
    """The same BV daisy on the mismatched plant, over localcan in lockstep: nominal [robot], then the
    identified one, both entering it by the shaped approach from rest."""
    assert main(["identify", str(lockstep_log), "--write-config", str(tmp_path / "robot.toml")]) == 0
    capsys.readouterr()
    robot = (tmp_path / "robot.toml").read_text()
    # entered by the shaped approach (the built-in default), so both start on the reference
    nominal = record(tmp_path, "nominal", MISMATCH, "--trajectory", "daisy", duration=25)
    better = record(tmp_path, "identified", MISMATCH + robot, "--trajectory", "daisy", duration=25)
    # in lockstep the loop may outrun its logger on a loaded machine, which then drops whole steps:
    # compare the steps both logs hold
    errors_before, errors_after = tracking_errors(nominal), tracking_errors(better)
    steps = sorted(errors_before.keys() & errors_after.keys())
    assert len(steps) > 2000
    before, after = rms_over(errors_before, steps), rms_over(errors_after, steps)
    print(f"RMS tracking error (x, y, phi): nominal {before}, identified {after}")
    assert np.all(after < 0.2 * before), (before, after)
    assert before[2] > 0.01  # the friction the nominal model leaves out: phi lags by centiradians


@pytest.fixture(scope="module")
def short_lockstep_log(runs):
    return record(runs, "short", "", "--trajectory", "daisy", duration=4)


def test_bad_input_gets_one_line_and_exit_2(capsys, runs, short_lockstep_log, tmp_path):
    still = record(runs, "still", "[trajectory]\nname = \"constant\"\n[trajectory.constant]\npose = [0.0, 0.0, 0.0]\n",
                   "--trajectory", "constant", duration=2)
    ct = record(runs, "ct", "[trajectory]\napproach = \"none\"\n", "--controller", "ct", "--trajectory", "daisy",
                duration=3)
    cut = tmp_path / "cut.mcap"
    data = short_lockstep_log.read_bytes()
    cut.write_bytes(data[:len(data) // 2])
    without_torques = tmp_path / "no-torques.mcap"
    copy_without_torques(short_lockstep_log, without_torques)
    offline = tmp_path / "offline.mcap"
    assert main(["simulate", "--duration", "2", "--log", str(offline), "--json"]) == 0
    capsys.readouterr()
    cases = {
        still: "no motion: no wheel turned",
        cut: "the file was not finished",
        ct: "a CT run: the velocities leave the run's bounds",
        without_torques: "no torque frames (Set_Input_Torque in /can/tx) for wheel 1",
        offline: "no CAN frames",
        tmp_path / "missing.mcap": "cannot read log",
    }
    for path, message in cases.items():
        code, out, err = identify(capsys, path, "--json")
        assert code == 2 and out == "", (path, err)
        assert err.startswith("omr-rt: error: ") and err.count("\n") == 1 and message in err, err
        assert "Traceback" not in err


def copy_without_torques(source, target):
    """The same log with the Set_Input_Torque frames left out (as a capture filtered by id)."""
    first = McapLog(source)
    for _ in first.messages(topics=["/none"]):
        pass
    writer = LogWriter(target)
    for name, data in first.metadata.items():
        writer.add_metadata(name, data)
    for topic, log_time, message in McapLog(source).messages():
        if topic == TX_TOPIC and message["id"] & 0x1F == 0x0E:
            continue
        writer.add(topic, log_time, message)
    writer.finish()


def test_a_run_without_rotation_does_not_excite_the_inertias(capsys, runs):
    circle = record(runs, "circle", "[trajectory.circle]\nheading_amplitude_rad = 0.0\n", "--trajectory", "circle",
                    duration=5)
    code, out, err = identify(capsys, circle)
    assert code == 2 and out == ""
    assert "is not excited" in err and ("wheel_inertia" in err or "body_inertia" in err), err


@pytest.mark.slow
def test_noisy_encoders_widen_the_intervals_which_still_cover_the_truth(capsys, runs):
    """Velocity noise and counts (0.005 rev/s, 8192 cpr) on the same 30 s: the mass and the friction
    are still found, each within its interval; the inertias are not pinned down and are refused."""
    noisy = record(runs, "noisy", MISMATCH + "[firmware_sim]\nvelocity_noise_rev_s = 0.005\nencoder_cpr = 8192\n"
                   "watchdog_timeout_s = 0.5\n", "--trajectory", "excitation")
    code, out, err = identify(capsys, noisy)
    assert code == 2 and "inertia_kg_m2 is not excited enough" in err, err
    run = read_run(noisy)
    geometry = Geometry.from_model(RobotModel.from_config(run.config.robot))
    A, u, _, _ = regression_of(run, geometry)
    fit = robust_solve(A.reshape(-1, A.shape[-1]), u.reshape(-1), 3, overlap_factor(hop_of(run, WINDOW_S)))
    truth = [PLANT["mass_kg"], PLANT["body_inertia_kg_m2"], PLANT["wheel_inertia_kg_m2"],
             *PLANT["viscous_friction_nm_s_per_rad"], *PLANT["coulomb_friction_nm"], 0.0]
    inside = (fit.low <= truth) & (truth <= fit.high)
    assert inside.sum() >= 9, (fit.values, fit.half_width)  # 95 % intervals: one of ten may miss
    assert fit.half_width[0] < 0.1 * truth[0] and np.all(fit.half_width[3:6] < 0.2 * np.array(truth[3:6]))
    assert not math.isnan(fit.condition_number)
