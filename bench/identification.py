"""Identification, and what it is for: the BV daisy on a robot that is not the model, before and after.

The simulated robot (firmware-sim's [plant]) carries 10 % more mass and 20 %
less body inertia than [robot] says, and viscous and Coulomb friction on each
wheel. All runs are the daemon against firmware-sim as two processes over
localcan in lockstep (so they repeat to the bit):

1. a 30 s excitation run, identified by ``omr-rt identify``'s code;
2. the 25 s daisy with BV, starting on the reference, with the nominal
   [robot]; with the identified mass and inertias only (no friction); with the
   identified [robot] (friction too, which the computed torque then cancels).

Rows: the RMS tracking error per axis after 5 s (once the start has settled),
identified beside nominal, over the control steps all three logs hold (in
lockstep the loop outruns its logger on a loaded machine, which then drops
whole steps: counted in the daemon's ``log_dropped_batches``); the errors over
time go to ``logs/identification-daisy.png``.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from omr_rt import config as config_mod
from omr_rt.identification.identify import identify
from omr_rt.identification.logdata import read_run
from omr_rt.identification.output import robot_toml
from omr_rt.logs.layout import STATE_TOPIC
from omr_rt.logs.reader import McapLog

from .common import ROOT, Row, module, private_localcan

PLANT = """[plant]
mass_kg = 13.013
body_inertia_kg_m2 = 0.01016
viscous_friction_nm_s_per_rad = [0.004, 0.005, 0.006]
coulomb_friction_nm = [0.002, 0.003, 0.0025]
[trajectory]
duration_s = 30.0
"""
ON_THE_REFERENCE = "[simulation]\ninitial_pose = [0.84, 0.5, 1.0]\n"  # q_d(0) of the daisy, eq. (41)
SETTLED_S = 5.0
DAISY = ("--trajectory", "daisy", "--duration", "25")  # run it: the daemon would otherwise hold (on_start)
FIGURE = ROOT / "logs" / "identification-daisy.png"


def lockstep_run(folder: Path, name: str, text: str, *args) -> Path:
    """The daemon against firmware-sim in lockstep; returns the log."""
    cfg, log = folder / f"{name}.toml", folder / f"{name}.mcap"
    cfg.write_text(text)
    channel = f"bench-id-{name}"
    sim = module("firmware_sim", "--config", cfg, "--interface", "localcan", "--channel", channel, "--lockstep",
                 stdout=subprocess.DEVNULL)
    daemon = subprocess.run([sys.executable, "-m", "omr_rt.cli.main", "run", "--config", str(cfg), "--interface",
                             "localcan", "--channel", channel, "--lockstep", "--log", str(log), *args],
                            cwd=ROOT, capture_output=True, text=True)
    sim.terminate()
    sim.wait(timeout=30)
    if daemon.returncode != 0:
        raise SystemExit(f"bench: daemon failed: {daemon.stderr.strip() or daemon.stdout[-400:]}")
    return log


def tracking(log: Path):
    """(t, q - q_d) of a run's state channel."""
    t, errors = [], []
    for _, _, m in McapLog(log).messages(topics=[STATE_TOPIC]):
        t.append(m["t"])
        errors.append(np.subtract(m["q"], m["q_d"]))
    return np.array(t), np.array(errors)


def rms_after(t, errors, common, after_s=SETTLED_S):
    """RMS of the errors at the times in ``common`` from ``after_s`` on."""
    mine = np.isin(np.round(t, 6), common) & (t >= after_s)
    return np.sqrt((errors[mine] ** 2).mean(axis=0))


def plot(runs: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 6.5), sharex=True, constrained_layout=True)
    units = (("x", 1e3, "mm"), ("y", 1e3, "mm"), ("phi", 1e3, "mrad"))
    for (label, (t, errors)), style in zip(runs.items(), ("-", "--", "-")):
        for i, (axis, scale, unit) in enumerate(units):
            axes[i].plot(t, errors[:, i] * scale, style, lw=1, label=label)
            axes[i].set_ylabel(f"{axis} - {axis}_d [{unit}]")
    for ax in axes:
        ax.axvspan(0, SETTLED_S, color="0.92")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[1].set_ylim(-3, 3)
    axes[0].set_ylim(-3, 3)
    axes[-1].set_xlabel("t [s] (RMS errors from 5 s on)")
    fig.suptitle("BV daisy on a robot with +10 % mass, -20 % body inertia and wheel friction (lockstep over CAN)")
    path.parent.mkdir(exist_ok=True)
    fig.savefig(path, dpi=70)
    plt.close(fig)


def rows() -> list[Row]:
    private_localcan()
    folder = Path(tempfile.mkdtemp(prefix="omr-bench-identify-"))
    excitation = lockstep_run(folder, "excitation", PLANT, "--trajectory", "excitation", "--duration", "30")
    result = identify([read_run(excitation)])
    identified_text = robot_toml(result)
    (folder / "identified.toml").write_text(identified_text)
    robot = config_mod.load_file(folder / "identified.toml").robot
    inertias = dataclasses.replace(robot, viscous_friction_nm_s_per_rad=(0.0, 0.0, 0.0),
                                   coulomb_friction_nm=(0.0, 0.0, 0.0))
    inertias_text = "[robot]\n" + "".join(f"{k} = {list(v) if isinstance(v, tuple) else v!r}\n"
                                          for k, v in dataclasses.asdict(inertias).items())
    daisy = PLANT + ON_THE_REFERENCE
    logs = {
        "nominal [robot]": lockstep_run(folder, "nominal", daisy, *DAISY),
        "identified mass and inertias, no friction": lockstep_run(folder, "inertias", daisy + inertias_text,
                                                                  *DAISY),
        "identified [robot]": lockstep_run(folder, "identified", daisy + identified_text, *DAISY),
    }
    runs = {label: tracking(log) for label, log in logs.items()}
    plot(runs, FIGURE)
    print(f"bench: identification figure {FIGURE}", file=sys.stderr)
    common = np.round(runs["nominal [robot]"][0], 6)
    for t, _ in runs.values():
        common = np.intersect1d(common, np.round(t, 6))
    print(f"bench: RMS over {np.sum(common >= SETTLED_S)} control steps logged in all three runs", file=sys.stderr)
    rms = {label: rms_after(*run, common) for label, run in runs.items()}
    nominal = rms["nominal [robot]"]
    out = []
    for label in ("identified mass and inertias, no friction", "identified [robot]"):
        for i, (axis, unit, scale) in enumerate((("x", "mm", 1e3), ("y", "mm", 1e3), ("phi", "mrad", 1e3))):
            out.append(Row(f"daisy RMS error {axis} [{unit}], {label}", float(rms[label][i] * scale),
                           float(nominal[i] * scale), "nominal [robot]", "lower"))
    fit = result.fit
    out.append(Row("identify, 30 s excitation: mass error [%]", float(100 * (fit.values[0] / 13.013 - 1)), None,
                   "", "|e| <= 3"))
    out.append(Row("identify, 30 s excitation: body inertia error [%]", float(100 * (fit.values[1] / 0.01016 - 1)),
                   None, "", "|e| <= 3"))
    return out
