"""The paper's figures 4 to 7 from one or more runs, in one PNG.

Columns: x-y path (fig. 4); positions and position errors (fig. 5);
velocities with the bounds dotted and velocity errors (fig. 6); wheel torques
(fig. 7). The first run is drawn solid, the others dash-dotted, as the paper
draws BV and CT.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ..errors import OmrError  # noqa: E402

AXIS_LABELS = (("x [m]", "y [m]", "phi [rad]"), ("xdot [m/s]", "ydot [m/s]", "phidot [rad/s]"))
STYLES = ("-", "-.", "--", ":")


def plot_runs(records, path: str | Path, title: str = "") -> Path:
    path = Path(path)
    fig = plt.figure(figsize=(20, 10), constrained_layout=True)
    grid = fig.add_gridspec(3, 6)
    ax_path = fig.add_subplot(grid[:, 0:2])
    ax_pos = [fig.add_subplot(grid[i, 2]) for i in range(3)]
    ax_err = [fig.add_subplot(grid[i, 3]) for i in range(3)]
    ax_vel = [fig.add_subplot(grid[i, 4]) for i in range(3)]
    ax_tau = [fig.add_subplot(grid[i, 5]) for i in range(3)]
    first = records[0]
    ax_path.plot(first.q_d[:, 0], first.q_d[:, 1], color="0.6", lw=3, label="reference")
    for n, rec in enumerate(records):
        style = STYLES[n % len(STYLES)]
        label = rec.label
        ax_path.plot(rec.q[:, 0], rec.q[:, 1], style, label=label)
        for i in range(3):
            ax_pos[i].plot(rec.t, rec.q[:, i], style, label=label)
            ax_err[i].plot(rec.t, rec.q[:, i] - rec.q_d[:, i], style, label=label)
            ax_vel[i].plot(rec.t, rec.qdot[:, i], style, label=label)
            ax_tau[i].plot(rec.t, rec.tau[:, i], style, label=label)
    for i in range(3):
        ax_pos[i].plot(first.t, first.q_d[:, i], color="0.6", lw=2, zorder=0, label="reference")
        ax_vel[i].plot(first.t, first.qdot_d[:, i], color="0.6", lw=2, zorder=0, label="reference")
        for bound in (first.lower_bounds[i], first.upper_bounds[i]):
            ax_vel[i].axhline(bound, color="k", ls=":", lw=1)
        ax_pos[i].set_ylabel(AXIS_LABELS[0][i])
        ax_err[i].set_ylabel("error " + AXIS_LABELS[0][i])
        ax_vel[i].set_ylabel(AXIS_LABELS[1][i])
        ax_tau[i].set_ylabel(f"tau{i + 1} [N m]")
        for ax in (ax_pos[i], ax_err[i], ax_vel[i], ax_tau[i]):
            ax.grid(True, alpha=0.3)
            if i == 2:
                ax.set_xlabel("t [s]")
    ax_pos[0].set_title("positions (fig. 5)")
    ax_err[0].set_title("position errors (fig. 5)")
    ax_vel[0].set_title("velocities, bounds dotted (fig. 6)")
    ax_tau[0].set_title("wheel torques (fig. 7)")
    ax_vel[0].legend(fontsize=8)
    ax_path.set_title("x-y path (fig. 4)")
    ax_path.set_xlabel("x [m]")
    ax_path.set_ylabel("y [m]")
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_path.grid(True, alpha=0.3)
    ax_path.legend()
    return _save(fig, path, title, dpi=90)


def plot_timing(timing: dict, path: str | Path, title: str = "") -> Path:
    """The loop's timing from a log's /omr/timing: wake-up lateness, compute and data age [us] per
    tick, and their histograms. ``timing``: arrays ``tick``, ``wake_latency_us``, ``compute_us``,
    ``data_age_us`` (any may be missing in an older log)."""
    path = Path(path)
    names = [(k, label) for k, label in (("wake_latency_us", "wake-up lateness [us]"), ("compute_us", "compute [us]"),
                                         ("data_age_us", "data age [us]")) if k in timing and len(timing[k])]
    fig, axes = plt.subplots(len(names), 2, figsize=(14, 3 * len(names)), squeeze=False, constrained_layout=True,
                             gridspec_kw={"width_ratios": [3, 1]})
    for row, (key, label) in enumerate(names):
        values = timing[key]
        axes[row][0].plot(timing["tick"] / 1000.0, values, ",", alpha=0.5)
        axes[row][0].set_ylabel(label)
        axes[row][0].set_yscale("symlog", linthresh=100.0)
        axes[row][0].grid(True, alpha=0.3)
        axes[row][1].hist(values, bins=100, range=(0, max(1.0, float(np.percentile(values, 99.9)))))
        axes[row][1].set_xlabel(f"{label}; p50 {np.percentile(values, 50):.0f}, p99 {np.percentile(values, 99):.0f}")
    axes[-1][0].set_xlabel("tick / 1000")
    return _save(fig, path, title, dpi=80)


def _save(fig, path: Path, title: str, dpi: int) -> Path:
    """Title, write and close a figure; one line (OmrError) if the file cannot be written."""
    if title:
        fig.suptitle(title)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=dpi)
    except OSError as exc:
        raise OmrError(f"cannot write plot {path}: {exc.strerror}") from exc
    finally:
        plt.close(fig)
    return path
