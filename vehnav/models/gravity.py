"""Gravity gradient ``N^e = d g_e / d r_e`` of eq (3) and eq (18), from the one normal-gravity
model of `vehnav.frames` (never a second gravity model).

Central differences of `vehnav.frames.normal_gravity_e` with a 1 m step (one vectorized
call, 6 points per position). Normal gravity is smooth at this scale: the truncation error
is ~1e-19 s^-2 and round-off ~1e-14 s^-2, against entries of ~3e-6 s^-2. The result
includes the centrifugal part (``diag(w^2, w^2, 0)``) because ``normal_gravity_e`` does.
"""

from __future__ import annotations

import numpy as np

from vehnav import frames


def gravity_gradient_e(r_e, step_m: float = 1.0) -> np.ndarray:
    """``N^e`` [1/s^2] at ECEF position(s) ``r_e`` (..., 3) -> (..., 3, 3); ``N[i, j] = dg_i/dr_j``."""
    r = np.asarray(r_e, dtype=float)
    d = step_m * np.eye(3)
    pts = np.concatenate([r[..., None, :] + d, r[..., None, :] - d], axis=-2)  # (..., 6, 3)
    g = frames.normal_gravity_e(pts)
    cols = (g[..., :3, :] - g[..., 3:, :]) / (2.0 * step_m)  # (..., j, i)
    return np.swapaxes(cols, -1, -2)
