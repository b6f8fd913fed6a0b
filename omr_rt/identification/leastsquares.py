"""Linear least squares with confidence intervals, and the refusal of unexcited parameters.

theta = argmin |A theta - u|^2, solved on the column-scaled regressor
A S^-1 (S = diag of column norms) by SVD; the condition number reported is that
of A S^-1, which does not depend on the parameters' units. The covariance is
s^2 (A^T A)^-1 times the windows' overlap factor, s^2 = |residual|^2 / (n - p);
the 95 % intervals are theta_j +- t(0.975, n - p) sigma_j.

Windows hit by an event the model has no term for (a torque frame that
reached the boards a step late, a stalled machine, on a robot a slipping
wheel or a bump) are left out: :func:`robust_solve` fits, drops the windows
whose residual exceeds :data:`OUTLIER_SIGMAS` robust standard deviations
(1.4826 times the median absolute residual), and fits again until no window
changes side; more than :data:`MAX_LEFT_OUT` of them left out is refused.

A parameter is refused as not excited (one line naming it) when its column is
zero or numerically dependent on the others (the scaled regressor's condition
number above :data:`MAX_CONDITION`), or when its interval stays wide: a
physical parameter (mass, inertias) whose 95 % half-width exceeds
:data:`MAX_RELATIVE_HALF_WIDTH` of its value, or one whose value is not
positive; a friction coefficient whose half-width, times its regressor's RMS,
exceeds :data:`MAX_TORQUE_SHARE` of the torques' RMS (friction may well be
near zero, so it is judged by what its uncertainty does to the torque). The
delay is a nuisance parameter and is not judged.

Pure: arrays in, a :class:`Fit` out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import IdentificationError
from .regressor import COULOMB, DELAY, PARAMETERS, VISCOUS, parameter_label

MAX_CONDITION = 1e6
OUTLIER_SIGMAS = 4.0
MAX_LEFT_OUT = 0.5
MAX_ROUNDS = 20
MAX_RELATIVE_HALF_WIDTH = 0.1
MAX_TORQUE_SHARE = 0.02
PHYSICAL = (0, 1, 2)  # mass, body inertia, wheel inertia: must be positive and well known


def student_t_975(dof: int) -> float:
    """The 97.5 % quantile of Student's t with ``dof`` degrees of freedom (Cornish-Fisher
    expansion about the normal 1.95996; better than 1e-3 from dof 10 on)."""
    z = 1.959963984540054
    return (z + (z ** 3 + z) / (4 * dof) + (5 * z ** 5 + 16 * z ** 3 + 3 * z) / (96 * dof ** 2)
            + (3 * z ** 7 + 19 * z ** 5 + 17 * z ** 3 - 15 * z) / (384 * dof ** 3))


@dataclass(frozen=True)
class Fit:
    """theta in the order of :data:`~omr_rt.identification.regressor.PARAMETERS`."""

    values: np.ndarray
    sigma: np.ndarray  # standard errors
    half_width: np.ndarray  # 95 %
    residual_rms: float  # of the filtered equations [N m s] per row
    relative_residual: float  # |residual| / |u|
    condition_number: float
    rows: int  # equations used
    prediction: np.ndarray  # A theta, for every equation given
    used: np.ndarray | None = None  # which equations were used (robust_solve)

    @property
    def low(self) -> np.ndarray:
        return self.values - self.half_width

    @property
    def high(self) -> np.ndarray:
        return self.values + self.half_width


def solve(A: np.ndarray, u: np.ndarray, overlap: float = 1.0) -> Fit:
    """The least-squares fit of u = A theta with its intervals; raises IdentificationError when
    the regressor cannot tell a parameter (zero or dependent columns, too few rows)."""
    rows, p = A.shape
    if rows < p + 10:
        raise IdentificationError(f"too little data: {rows} filtered equations for {p} parameters")
    norms = np.linalg.norm(A, axis=0)
    for j in range(p):
        if not norms[j] > 1e-12 * (norms.max() or 1.0):
            raise IdentificationError(f"{parameter_label(j)} is not excited: its regressor is zero "
                                      f"({_why_zero(j)})")
    scaled = A / norms
    U, s, Vt = np.linalg.svd(scaled, full_matrices=False)
    condition = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
    if not condition <= MAX_CONDITION:
        weakest = int(np.argmax(np.abs(Vt[-1])))
        raise IdentificationError(f"{parameter_label(weakest)} is not excited: its regressor is nearly a "
                                  f"combination of the others' (condition number {condition:.3g} > "
                                  f"{MAX_CONDITION:.0e}); record a run that excites it (omr-rt run "
                                  "--trajectory excitation)")
    scaled_theta = Vt.T @ ((U.T @ u) / s)
    theta = scaled_theta / norms
    prediction = A @ theta
    residual = u - prediction
    dof = rows - p
    variance = float(residual @ residual) / dof * overlap
    covariance_diag = (Vt.T ** 2 @ (1.0 / s ** 2)) / norms ** 2 * variance
    sigma = np.sqrt(covariance_diag)
    return Fit(theta, sigma, student_t_975(dof) * sigma, float(np.sqrt(np.mean(residual ** 2))),
               float(np.linalg.norm(residual) / (np.linalg.norm(u) or 1.0)), condition, rows, prediction)


def _why_zero(j: int) -> str:
    name, wheel, _ = PARAMETERS[j]
    if wheel is not None:
        return f"wheel {wheel + 1} never turned"
    if j == DELAY:
        return "the torques never changed"
    return "no rotation" if name == "body_inertia_kg_m2" else "no acceleration"


def check_excitation(fit: Fit, A: np.ndarray, u: np.ndarray, wheel_of_row: np.ndarray) -> None:
    """Refuse, with one line naming it, the first parameter the data does not pin down."""
    for j in PHYSICAL:
        value, half = fit.values[j], fit.half_width[j]
        if not value > 0 or half > MAX_RELATIVE_HALF_WIDTH * value:
            raise IdentificationError(
                f"{parameter_label(j)} is not excited enough: {value:.4g} +- {half:.2g} (95 %), "
                f"more than {MAX_RELATIVE_HALF_WIDTH:.0%} of its value; record a run that excites it "
                "(omr-rt run --trajectory excitation)")
    for j in range(VISCOUS.start, COULOMB.stop):
        wheel = PARAMETERS[j][1]
        mine = wheel_of_row == wheel
        torque_rms = float(np.sqrt(np.mean(u[mine] ** 2)))
        share = fit.half_width[j] * float(np.sqrt(np.mean(A[mine, j] ** 2))) / (torque_rms or 1.0)
        if share > MAX_TORQUE_SHARE:
            raise IdentificationError(
                f"{parameter_label(j)} is not excited enough: {fit.values[j]:.3g} +- {fit.half_width[j]:.2g} "
                f"(95 %) moves wheel {wheel + 1}'s torque by {share:.1%} (more than {MAX_TORQUE_SHARE:.0%}); "
                "record a run that excites it (omr-rt run --trajectory excitation)")


def robust_solve(A: np.ndarray, u: np.ndarray, group: int = 3, overlap: float = 1.0) -> Fit:
    """:func:`solve` on all equations, then without the groups of ``group`` consecutive equations
    (a window's wheels) whose largest residual is an outlier, until the kept set is stable."""
    groups = len(u) // group
    keep = np.ones(groups, dtype=bool)
    for _ in range(MAX_ROUNDS):
        rows = np.repeat(keep, group)
        fit = solve(A[rows], u[rows], overlap)
        residual = np.abs(u - A @ fit.values).reshape(groups, group).max(axis=1)
        scale = 1.4826 * float(np.median(residual[keep]))
        again = residual <= OUTLIER_SIGMAS * scale
        if np.array_equal(again, keep):
            break
        if again.sum() < (1 - MAX_LEFT_OUT) * groups:
            raise IdentificationError(
                f"the data does not fit the model: more than {MAX_LEFT_OUT:.0%} of the windows are outliers "
                f"(residual above {OUTLIER_SIGMAS:g} robust sigmas)")
        keep = again
    return Fit(fit.values, fit.sigma, fit.half_width, fit.residual_rms, fit.relative_residual,
               fit.condition_number, fit.rows, A @ fit.values, np.repeat(keep, group))
