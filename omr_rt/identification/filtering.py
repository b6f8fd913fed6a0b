"""Parallel low-pass filtering and decimation of the regression (after Gautier's identification).

Each interval's equation u_k = A_k theta holds exactly for the plant's step, so
any weighted sum of equations holds too: row n of the filtered regression is
sum_j h_j (A, u)_{nD + j}, a Hann window h of 2D intervals, every D-th. For the
inertia columns this is the momentum change over the window weighted by h, so
the accelerations come from low-pass filtered wheel speeds (noise on a speed
enters through the window's smooth slopes, not through differences of
neighbours), and jitter in the sample times mostly cancels between
neighbouring intervals. Decimating to one row per D intervals leaves rows that
are nearly independent; :func:`overlap_factor` is what the remaining overlap of
neighbouring windows costs the variance, for white equation errors.

Pure: arrays in, arrays out.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view


def hann(hop: int) -> np.ndarray:
    """The window: 2 hop weights, sin^2, summing to hop (windows ``hop`` apart add up to one)."""
    j = np.arange(2 * hop)
    return np.sin(np.pi * (j + 0.5) / (2 * hop)) ** 2


def filter_decimate(values: np.ndarray, hop: int) -> np.ndarray:
    """values (N, ...) -> (W, ...): sum_j h_j values[n hop + j] for every whole window n."""
    window = hann(hop)
    if len(values) < len(window):
        return np.zeros((0, *values.shape[1:]))
    flat = values.reshape(len(values), -1)
    views = sliding_window_view(flat, len(window), axis=0)[::hop]  # (W, columns, 2 hop)
    return (views @ window).reshape(-1, *values.shape[1:])


def overlap_factor(hop: int) -> float:
    """Var(sum of neighbouring rows' errors) / Var(independent rows), for white equation errors:
    1 + 2 rho, rho the correlation of rows one hop apart."""
    window = hann(hop)
    rho = float(window[hop:] @ window[:hop] / (window @ window))
    return 1.0 + 2.0 * rho
