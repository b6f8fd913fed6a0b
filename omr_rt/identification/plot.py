"""The fit drawn: each wheel's torque as sent against the identified model's, and the residual.

Per window of the filtered regression: the mean torque it saw [N m] (u over the
window's weight) and the model's (A theta over the same), windows left out as
outliers marked. One PNG.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .identify import Identification  # noqa: E402


def plot_fit(result: Identification, path: str | Path) -> Path:
    path = Path(path)
    reg, fit = result.regression, result.fit
    scale = 1.0 / reg.window_weight_s
    fig, axes = plt.subplots(4, 1, figsize=(12, 10), sharex=True, constrained_layout=True)
    offset = np.zeros(len(reg.u))  # logs one after the other on the time axis
    end = 0.0
    for run in range(int(reg.run_of_row.max()) + 1):
        mine = reg.run_of_row == run
        offset[mine] = end - reg.time_of_row[mine].min()
        end += reg.time_of_row[mine].max() - reg.time_of_row[mine].min() + 1.0
    t = reg.time_of_row + offset
    for wheel in range(3):
        ax = axes[wheel]
        mine = reg.wheel_of_row == wheel
        ax.plot(t[mine], reg.u[mine] * scale, color="0.5", lw=2.5, label="sent")
        ax.plot(t[mine], fit.prediction[mine] * scale, color="C0", lw=1, label="identified model")
        out = mine & ~fit.used
        if out.any():
            ax.plot(t[out], reg.u[out] * scale, "x", color="C3", label="left out")
        ax.set_ylabel(f"wheel {wheel + 1} torque [N m]")
        ax.legend(loc="upper right", fontsize=8)
    for wheel in range(3):
        mine = (reg.wheel_of_row == wheel) & fit.used
        axes[3].plot(t[mine], (reg.u[mine] - fit.prediction[mine]) * scale, lw=0.8, label=f"wheel {wheel + 1}")
    axes[3].set_ylabel("residual [N m]")
    axes[3].set_xlabel("time [s] (mean of each filter window)")
    axes[3].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"omr-rt identify: {', '.join(Path(r).name for r in result.runs)}; residual "
                 f"{result.residual_nm:.3g} N m RMS, condition number {fit.condition_number:.3g}")
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
