"""Stochastic processes shared by the simulator, the Kalman filter and the factor graph.

The paper models the IMU and GL/YRS biases as first-order Gauss-Markov processes (eq (3):
``-diag(alpha_i)``, ``-diag(beta_i)``, ...). Its exact discretization over ``dt``::

    x_{k+1} = phi x_k + w_k,   phi = exp(-dt / tau),   Var(w_k) = sigma^2 (1 - phi^2)

is written once, here, so that the filter's transition, the graph's between-factors and the
simulator's bias trajectories are the same process.
"""

from __future__ import annotations

import numpy as np


def gauss_markov_discrete(sigma, tau_s, dt_s) -> tuple[np.ndarray, np.ndarray]:
    """``(phi, var_w)`` of the exact discrete first-order Gauss-Markov step with steady-state
    ``sigma`` and time constant ``tau_s`` (per axis, broadcast)."""
    sigma = np.asarray(sigma, dtype=float)
    tau = np.asarray(tau_s, dtype=float)
    if not float(dt_s) > 0:
        raise ValueError(f"dt must be > 0, got {dt_s}")
    if np.any(~(tau > 0)) or np.any(~np.isfinite(tau)):
        raise ValueError(f"Gauss-Markov time constants must be finite and > 0, got {tau}")
    phi = np.exp(-dt_s / tau)
    # 1 - phi^2 = -expm1(-2 dt / tau): accurate for dt << tau
    return phi, sigma**2 * -np.expm1(-2.0 * dt_s / tau)
