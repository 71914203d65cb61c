"""Priors from the drive configuration (``drive.toml``): calibration and initial biases.

* WSS scale ``S`` (a ``double``): ``scale_prior`` with ``scale_sigma`` ([wheels]);
* ``M_BV`` (eq (1) angles, [wheels] ``mount_deg`` / ``mount_sigma_deg``) and ``M_BGY``
  (eq (2) angles, [glyrs]) as 3-vectors;
* the first node's IMU biases: zero with the Gauss-Markov steady-state sigmas ([imu]);
* the first node's GL/YRS biases: zero with their steady-state sigmas ([glyrs]).

All native GTSAM prior factors. Initial-state priors (pose, velocity) come from data
(the builder's first GNSS solution), not from here.
"""

from __future__ import annotations

import gtsam
import numpy as np

from vehnav.config import DriveConfig, GlyrsSpec, ImuSpec, WheelSpec
from vehnav.factors.bias import steady_state_sigma_glyrs, steady_state_sigma_imu


def wss_scale_prior(key: int, wheels: WheelSpec) -> gtsam.PriorFactorDouble:
    return gtsam.PriorFactorDouble(key, float(wheels.scale_prior), gtsam.noiseModel.Isotropic.Sigma(1, wheels.scale_sigma))


def mount_prior(key: int, mount_rad, mount_sigma_rad) -> gtsam.PriorFactorVector:
    return gtsam.PriorFactorVector(key, np.asarray(mount_rad, dtype=float),
                                   gtsam.noiseModel.Diagonal.Sigmas(np.asarray(mount_sigma_rad, dtype=float)))


def imu_bias_prior(key: int, imu: ImuSpec) -> gtsam.PriorFactorConstantBias:
    return gtsam.PriorFactorConstantBias(key, gtsam.imuBias.ConstantBias(),
                                         gtsam.noiseModel.Diagonal.Sigmas(steady_state_sigma_imu(imu)))


def glyrs_bias_prior(key: int, glyrs: GlyrsSpec) -> gtsam.PriorFactorVector:
    return gtsam.PriorFactorVector(key, np.zeros(3), gtsam.noiseModel.Diagonal.Sigmas(steady_state_sigma_glyrs(glyrs)))


def calibration_priors(cfg: DriveConfig, keys, first_node: int = 0, wheels: bool = True, glyrs: bool = True,
                       slip: bool = False):
    """(factors, initial values) for the drive-wide constants and the first node's biases.

    ``keys`` is `vehnav.factors.keys`; ``wheels`` / ``glyrs`` select the sensors the strategy
    uses (their constants are left out otherwise); ``slip``: strategy 5's slip compliances
    (``[wheels]`` priors, `vehnav.models.slip_compliance`).
    """
    factors, init = [], gtsam.Values()
    if cfg.imu is not None:
        factors.append(imu_bias_prior(keys.B(first_node), cfg.imu))
    if wheels and cfg.wheels is not None:
        factors.append(wss_scale_prior(keys.S, cfg.wheels))
        factors.append(mount_prior(keys.M_BV, cfg.wheels.mount_rad, cfg.wheels.mount_sigma_rad))
        init.insert(keys.S, float(cfg.wheels.scale_prior))
        init.insert(keys.M_BV, np.asarray(cfg.wheels.mount_rad, dtype=float))
        if slip:
            k0 = np.asarray(cfg.wheels.slip_compliance_prior(), dtype=float)
            factors.append(gtsam.PriorFactorVector(keys.SLIP, k0, gtsam.noiseModel.Diagonal.Sigmas(
                np.asarray(cfg.wheels.slip_compliance_sigma(), dtype=float))))
            init.insert(keys.SLIP, k0)
    if glyrs and cfg.glyrs is not None:
        factors.append(mount_prior(keys.M_BGY, cfg.glyrs.mount_rad, cfg.glyrs.mount_sigma_rad))
        factors.append(glyrs_bias_prior(keys.G(first_node), cfg.glyrs))
        init.insert(keys.M_BGY, np.asarray(cfg.glyrs.mount_rad, dtype=float))
    return factors, init
