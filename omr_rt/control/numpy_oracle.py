"""A direct numpy transcription of eqs. (2), (8), (19)-(22): the tests' oracle.

Not used by the control path: it is what the tests hold the closed-form float
code against, and the baseline ``make bench`` times it against. It builds the
matrices of the paper literally and inverts B with np.linalg.inv. (Named
"oracle" so that "reference" means one thing here: the desired trajectory.)
"""

from __future__ import annotations

import numpy as np



def input_matrix(robot, phi: float) -> np.ndarray:
    """B(phi) exactly as printed in eq. (2) (row 3 with three entries L/r)."""
    r, L = robot.wheel_radius_m, robot.wheel_distance_m
    s, c, k = np.sin(phi), np.cos(phi), np.sqrt(3.0)
    return np.array([
        [-(s - k * c) / (2 * r), s / r, -(s + k * c) / (2 * r)],
        [(c + k * s) / (2 * r), -c / r, (c - k * s) / (2 * r)],
        [L / r, L / r, L / r],
    ])


def inertia_matrix(robot) -> np.ndarray:
    r, L, J = robot.wheel_radius_m, robot.wheel_distance_m, robot.wheel_inertia_kg_m2
    return np.diag([robot.mass_kg + 3 * J / (2 * r * r)] * 2 + [robot.body_inertia_kg_m2 + 3 * J * L * L / (r * r)])


def coriolis_matrix(robot, qdot: np.ndarray) -> np.ndarray:
    k = 3 * robot.wheel_inertia_kg_m2 / (2 * robot.wheel_radius_m ** 2) * qdot[2]
    return np.array([[0.0, k, 0.0], [-k, 0.0, 0.0], [0.0, 0.0, 0.0]])


def shaping(qdot: np.ndarray, lower, upper, delta) -> np.ndarray:
    """Corrected eq. (11), vectorised."""
    qdot, lower, upper, delta = map(np.asarray, (qdot, lower, upper, delta))
    low_band = 0.5 * (1 - np.cos(np.pi / delta * (qdot - lower - delta)))
    high_band = 0.5 * (-1 + np.cos(np.pi / delta * (qdot - upper + delta)))
    return np.select(
        [qdot < lower, qdot < lower + delta, qdot <= upper - delta, qdot <= upper],
        [1.0, low_band, 0.0, high_band],
        default=-1.0,
    )


def bounded_velocity(robot, kp, kd, lower, upper, delta, lam, q, qdot, qd, vd, ad, bounded=True):
    """(tau, tau_ct, tau_lv) of eqs. (8), (19), (22) with numpy matrices."""
    q, qdot, qd, vd, ad = map(np.asarray, (q, qdot, qd, vd, ad))
    M = inertia_matrix(robot)
    B_inv = np.linalg.inv(input_matrix(robot, q[2]))
    z = ad - np.diag(kd) @ (qdot - vd) - np.diag(kp) @ (q - qd)
    tau_ct = B_inv @ (M @ z + coriolis_matrix(robot, qdot) @ qdot)
    if not bounded:
        return tau_ct, tau_ct, np.zeros(3)
    A = np.diag(np.asarray(lam) + np.abs(z))
    tau_lv = B_inv @ M @ A @ shaping(qdot, lower, upper, delta)
    return tau_ct + tau_lv, tau_ct, tau_lv
