"""First-order Gauss-Markov between-factors for sensor biases (IMU and GL/YRS).

The paper models the IMU biases and the GL/YRS biases (``b_GL1, b_GL2, d_Yaw``) as
first-order Gauss-Markov processes ``db/dt = -b / tau + w``. Between two nodes ``dt``
apart the exact discretization (the one the EKF uses for its transition and process
noise; the same noise configuration feeds both) is, per axis::

    b_{k+1} = phi b_k + w_k,   phi = exp(-dt / tau),   Var(w_k) = sigma^2 (1 - phi^2)

with ``sigma`` the steady-state standard deviation (``*_bias_sigma_*`` in the drive
TOML) -- written ``Q = sigma^2 (1 - e^{-2 dt / tau})``. A chain of these factors with a
prior of ``sigma`` on the first bias has marginal ``sigma`` at every node (tested).

Implementation: the residual ``b_{k+1} - phi b_k`` is linear on a vector space, so the
factor is GTSAM's native `LinearContainerFactor` around a zero linearization point
wrapping a `JacobianFactor` ``[-phi I, I]`` with diagonal noise ``sqrt(Q)``: exact,
no Python callback, works for `imuBias.ConstantBias` (tangent = [acc, gyro]) and for
3-vectors alike.
"""

from __future__ import annotations

from functools import lru_cache

import gtsam
import numpy as np

from vehnav.config import GlyrsSpec, ImuSpec
from vehnav.models.processes import gauss_markov_discrete


def gm_discrete(sigma, tau_s, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(phi, sigma_w)`` per axis, from the shared `vehnav.models.processes.gauss_markov_discrete`."""
    sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
    tau = np.broadcast_to(np.atleast_1d(np.asarray(tau_s, dtype=float)), sigma.shape)
    phi, var_w = gauss_markov_discrete(sigma, tau, dt_s)
    return phi, np.sqrt(var_w)


def gm_between_factor(key_i: int, key_j: int, phi, sigma_w, zero_value) -> gtsam.LinearContainerFactor:
    """Native factor for ``x_j - phi x_i ~ N(0, diag(sigma_w^2))`` on a vector-space
    variable; ``zero_value`` is the variable's zero (``ConstantBias()`` or ``np.zeros(n)``)."""
    phi = np.asarray(phi, dtype=float)
    sigma_w = np.asarray(sigma_w, dtype=float)
    n = sigma_w.size
    if np.any(~(sigma_w > 0)):
        raise ValueError(f"process noise sigmas must be > 0, got {sigma_w}")
    jf = gtsam.JacobianFactor(key_i, -np.diag(np.broadcast_to(phi, (n,))), key_j, np.eye(n), np.zeros(n),
                              gtsam.noiseModel.Diagonal.Sigmas(sigma_w))
    lin = gtsam.Values()
    lin.insert(key_i, zero_value)
    lin.insert(key_j, zero_value)
    return gtsam.LinearContainerFactor(jf, lin)


def imu_bias_process(imu: ImuSpec, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(phi, sigma_w)`` (6,) in GTSAM's bias order: accelerometer xyz, gyro xyz."""
    sig = np.r_[[imu.acc_bias_sigma_mps2] * 3, [imu.gyro_bias_sigma_radps] * 3]
    tau = np.r_[[imu.acc_bias_tau_s] * 3, [imu.gyro_bias_tau_s] * 3]
    return gm_discrete(sig, tau, dt_s)


def glyrs_bias_process(glyrs: GlyrsSpec, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(phi, sigma_w)`` (3,) for ``(b_GL1 [m/s^2], b_GL2 [m/s^2], d_Yaw [rad/s])``."""
    sig = np.array([glyrs.gl_bias_sigma_mps2, glyrs.gl_bias_sigma_mps2, glyrs.yrs_bias_sigma_radps])
    tau = np.array([glyrs.gl_bias_tau_s, glyrs.gl_bias_tau_s, glyrs.yrs_bias_tau_s])
    return gm_discrete(sig, tau, dt_s)


@lru_cache(maxsize=256)
def _process(kind: str, spec, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """`imu_bias_process` / `glyrs_bias_process` cached per (spec, dt) (~0.1 ms each; a
    drive's intervals share a few dt values). Read-only arrays."""
    phi, sw = (imu_bias_process if kind == "imu" else glyrs_bias_process)(spec, dt_s)
    phi.setflags(write=False)
    sw.setflags(write=False)
    return phi, sw


def imu_bias_factor(B_i: int, B_j: int, imu: ImuSpec, dt_s: float) -> gtsam.LinearContainerFactor:
    """Gauss-Markov between-factor on `imuBias.ConstantBias` keys ``B_i -> B_j``."""
    phi, sw = _process("imu", imu, float(dt_s))
    return gm_between_factor(B_i, B_j, phi, sw, gtsam.imuBias.ConstantBias())


def glyrs_bias_factor(G_i: int, G_j: int, glyrs: GlyrsSpec, dt_s: float) -> gtsam.LinearContainerFactor:
    """Gauss-Markov between-factor on the GL/YRS bias 3-vectors ``G_i -> G_j``."""
    phi, sw = _process("glyrs", glyrs, float(dt_s))
    return gm_between_factor(G_i, G_j, phi, sw, np.zeros(3))



def steady_state_sigma_imu(imu: ImuSpec) -> np.ndarray:
    """Steady-state sigmas (6,) in GTSAM's bias order (a prior for the first node)."""
    return np.r_[[imu.acc_bias_sigma_mps2] * 3, [imu.gyro_bias_sigma_radps] * 3]


def steady_state_sigma_glyrs(glyrs: GlyrsSpec) -> np.ndarray:
    return np.array([glyrs.gl_bias_sigma_mps2, glyrs.gl_bias_sigma_mps2, glyrs.yrs_bias_sigma_radps])


__all__ = [
    "gm_discrete", "gm_between_factor", "imu_bias_process", "glyrs_bias_process", "imu_bias_factor",
    "glyrs_bias_factor", "steady_state_sigma_imu", "steady_state_sigma_glyrs",
]
