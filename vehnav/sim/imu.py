"""IMU synthesis (HG1700 class): exact interval averages of the true specific force and
angular rate, plus the sensor error model.

Sample ``k`` is stamped at the end of its interval, ``t_k``, and is the increment over
``(t_k - dt, t_k]`` divided by ``dt`` (an HG1700 outputs delta-v and delta-theta):
``f_k = (1/dt) int f_b dt`` and ``w_k = (1/dt) int w_ib_b dt`` of the body-frame
quantities, with

    f_b    = R_b_e (a_e + 2 Omega x v_e + Omega x (Omega x r_e) - gravitation_e(r_e))
    w_ib_b = R_b_e w_ie_e + w_eb_b

integrated by Gauss-Legendre quadrature on each interval (the truth is a polynomial spline
with a knot at every sample time, so each interval is one smooth piece).

Errors (`ImuErrors`): first-order Gauss-Markov biases (steady-state sigma, tau), white
noise from the root PSDs (ARW, VRW) as ``sigma = psd / sqrt(dt)`` per averaged sample,
optional random-constant scale factors. The Gauss-Markov discretization
``b_k+1 = exp(-dt/tau) b_k + sigma sqrt(1 - exp(-2 dt/tau)) w_k`` is exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vehnav.config import ImuSpec
from vehnav.models.processes import gauss_markov_discrete
from vehnav.sim.trajectory import Trajectory, angular_rate_ib_b, specific_force_b

GAUSS_NODES = 4          # exact for polynomials to degree 7; ample over 10 ms of the smooth truth


def ideal_imu(traj: Trajectory, t_s: np.ndarray, dt_s: float):
    """Error-free averaged (specific force [m/s^2], angular rate [rad/s]) in b at ``t_s``."""
    def both(kin):
        return np.hstack([specific_force_b(kin), angular_rate_ib_b(kin)])

    x, w = np.polynomial.legendre.leggauss(GAUSS_NODES)
    t_s = np.asarray(t_s, float)
    f = np.empty((t_s.size, 3))
    g = np.empty((t_s.size, 3))
    chunk = 20000
    for i0 in range(0, t_s.size, chunk):
        te = t_s[i0:i0 + chunk]
        tn = (te[:, None] - 0.5 * dt_s) + (0.5 * dt_s) * x[None, :]
        vals = both(traj.kinematics(tn.ravel())).reshape(te.size, GAUSS_NODES, 6)
        avg = 0.5 * np.einsum("j,njk->nk", w, vals)
        f[i0:i0 + chunk], g[i0:i0 + chunk] = avg[:, :3], avg[:, 3:]
    return f, g


def gauss_markov(rng: np.random.Generator, n: int, dim: int, dt_s: float, sigma, tau_s: float) -> np.ndarray:
    """First-order Gauss-Markov sequence (n, dim), stationary from the start.

    ``x_0 ~ N(0, 1)``, ``x_k = phi x_k-1 + sqrt(1 - phi^2) w_k`` with ``phi = exp(-dt/tau)``,
    scaled by ``sigma``. Evaluated block-wise in closed form, ``x_i = phi^i (phi x_prev +
    sum_j phi^-j e_j)``, with blocks short enough (10 tau) that ``phi^-j`` stays below e^10.
    """
    sigma = np.broadcast_to(np.asarray(sigma, float), (dim,))
    phi, var_w = gauss_markov_discrete(1.0, tau_s, dt_s)   # the estimators' discretization
    q = np.sqrt(var_w)
    e = q * rng.standard_normal((n, dim))
    e[0] = e[0] / q            # b_0 ~ N(0, sigma^2)
    x = np.empty_like(e)
    prev = np.zeros(dim)
    block = int(max(1, min(n, 10.0 * tau_s / dt_s)))
    for k0 in range(0, n, block):
        blk = e[k0:k0 + block]
        p = phi ** np.arange(blk.shape[0])
        x[k0:k0 + blk.shape[0]] = p[:, None] * (phi * prev + np.cumsum(blk / p[:, None], axis=0))
        prev = x[k0 + blk.shape[0] - 1]
    return sigma * x


@dataclass
class ImuErrors:
    """The realized error processes of one IMU run (the truth of the calibration)."""

    acc_bias_mps2: np.ndarray      # (n, 3) Gauss-Markov
    gyro_bias_radps: np.ndarray    # (n, 3)
    acc_scale: np.ndarray          # (3,) random constants
    gyro_scale: np.ndarray         # (3,)


def imu_errors(rng: np.random.Generator, spec: ImuSpec, n: int) -> tuple[ImuErrors, np.ndarray, np.ndarray]:
    """Bias processes, scale factors and white noise samples (acc, gyro) for ``n`` samples."""
    dt = 1.0 / spec.rate_hz
    ba = gauss_markov(rng, n, 3, dt, spec.acc_bias_sigma_mps2, spec.acc_bias_tau_s)
    bg = gauss_markov(rng, n, 3, dt, spec.gyro_bias_sigma_radps, spec.gyro_bias_tau_s)
    sa = spec.acc_scale_sigma * rng.standard_normal(3)
    sg = spec.gyro_scale_sigma * rng.standard_normal(3)
    wa = spec.acc_vrw_mps_per_sqrt_s / np.sqrt(dt) * rng.standard_normal((n, 3))
    wg = spec.gyro_arw_rad_per_sqrt_s / np.sqrt(dt) * rng.standard_normal((n, 3))
    return ImuErrors(ba, bg, sa, sg), wa, wg


def corrupt(f_b, w_ib_b, err: ImuErrors, white_acc, white_gyro):
    """Measured = (1 + scale) * true + bias + white noise."""
    return ((1.0 + err.acc_scale) * f_b + err.acc_bias_mps2 + white_acc,
            (1.0 + err.gyro_scale) * w_ib_b + err.gyro_bias_radps + white_gyro)
