"""The filter's constraint strategies ``"nhc"``, ``"nhc+wheels"`` and ``"nhc+speed"`` (`vehnav.strategies`).

Once per ``[estimator] glyrs_interval_s``: a standstill test over the last
``zupt_window_s`` (`vehnav.models.constraints.is_static`: IMU scatter, and the wheels when
the drive has them); at a standstill a zero-velocity update of the IMU (``H_v = -I``) and a
zero-angular-rate update of the gyro bias (``z = w_mean - b_g - R_b_e w_ie``, ``H_bg = I``,
``H_eps = -R_b_e [w_ie x]``); otherwise the NHC rows (and the wheel speed row) of
`vehnav.models.constraints.nhc_residual` in the paper form (``S V - V^v``, as the WSS
update eq (24)), mapped onto the error state as `vehnav.ekf.updates` does (``H = J``,
``w_eb_b = w_ib_b - R_b_e w_ie``). Each update is gated (``ConstraintOptions.gate_prob``)
and the rejections counted.

The error state is the 25-state layout of strategies 2-4 (`vehnav.ekf.state`): the b -> v
mounting and the WSS scale are its ``BV`` and ``S`` states. A drive without [wheels] or
[glyrs] runs with `filled_config`'s stand-ins for them; the states they hold that no
update touches (the scale without wheels, the GL/YRS biases and mounting) keep their
priors, and `drop_unobserved` removes their columns from the solution.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.stats import chi2

from vehnav import frames
from vehnav.config import DriveConfig, GlyrsSpec, WheelSpec, vehicle_body
from vehnav.ekf import state as S
from vehnav.ekf.filter import ErrorStateEKF
from vehnav.models import constraints as C
from vehnav.models import wss as W
from vehnav.options import ConstraintOptions

_OMEGA_SKEW = frames.skew(frames.earth_rate_e())
_STAND_IN_GLYRS = GlyrsSpec(rate_hz=1.0, gl1_sigma_mps2=1.0, gl2_sigma_mps2=1.0, yrs_sigma_radps=1.0,
                            gl_bias_sigma_mps2=1e-3, gl_bias_tau_s=1e4, yrs_bias_sigma_radps=1e-5,
                            yrs_bias_tau_s=1e4, lever_b_m=(0.0, 0.0, 0.0), mount_rad=(0.0, 0.0, 0.0),
                            mount_sigma_rad=(1e-3, 1e-3, 1e-3))


def filled_config(cfg: DriveConfig) -> DriveConfig:
    """``cfg`` with stand-in [wheels] (the vehicle body of `vehnav.config.vehicle_body`) and
    [glyrs] tables where the drive has none, for the 25-state layout."""
    mount, sig, lever = vehicle_body(cfg)
    wheels = cfg.wheels or WheelSpec(rate_hz=1.0, sigma_mps=1.0, rear_axle_lever_b_m=tuple(lever),
                                     mount_rad=tuple(mount), mount_sigma_rad=tuple(sig))
    return dataclasses.replace(cfg, wheels=wheels, glyrs=cfg.glyrs or _STAND_IN_GLYRS)


def drop_unobserved(sol, has_wheels: bool):
    """The solution without the calibration columns no constraint update observes."""
    drop = {"yrs_bias_radps", "gl1_bias_mps2", "gl2_bias_mps2", "bgy_alpha_rad", "bgy_beta_rad", "bgy_gamma_rad"}
    if not has_wheels:
        drop.add("wss_scale")
    cal = {k: v for k, v in sol.calibration.items() if k not in drop}
    cal_s = {k: v for k, v in sol.calibration_sigma.items() if k not in drop}
    status = {k: v for k, v in sol.status.items() if k != "beta_r_rad"}
    return dataclasses.replace(sol, calibration=cal, calibration_sigma=cal_s, status=status)


class ConstraintUpdater:
    """NHC / speed / ZUPT / ZARU updates of the 25-state filter (module docstring)."""

    def __init__(self, kf: ErrorStateEKF, config: DriveConfig, imu, wheels=None, options: ConstraintOptions | None = None,
                 speed_channels: int = 2):
        self.kf, self.imu, self.wheels = kf, imu, wheels
        self.opt = options or ConstraintOptions()
        _, _, lever = vehicle_body(config)
        self.lever_b = np.asarray(lever, float)
        # the speed row's variance: sigma^2 over the independent samples it averages (`vehnav.strategies.speed_channels`)
        self.var_speed = (config.wheels.sigma_mps ** 2 / speed_channels) if wheels else 0.0
        self.arw = config.imu.gyro_arw_rad_per_sqrt_s
        self.gate = {m: float(chi2.ppf(self.opt.gate_prob, m)) for m in (1, 2, 3)}
        if wheels is not None:
            self._t_wheel_mid = wheels.t_gps_s - 0.5 * np.median(np.diff(wheels.t_gps_s))
        self.counts = {"nhc": 0, "zupt": 0, "zaru": 0, "rejected": 0}

    def update(self, t_now: float) -> None:
        """The updates at ``t_now`` (the filter's time)."""
        static, sel, gyro, T_s = C.static_window(t_now, self.imu, self.wheels, self.opt)
        # a standstill the prediction contradicts (smooth straight driving looks still to an
        # IMU without vibration) fails the ZUPT gate: then it is driving, and the NHC apply
        if static and self._zupt():
            self._zaru(gyro.mean(axis=0), T_s)
        else:
            self.counts["static_not_confirmed"] = self.counts.get("static_not_confirmed", 0) + int(static)
            self._nhc(t_now)

    def _apply(self, z, H, R, name: str) -> bool:
        nis = self.kf.update(z, H, R, gate_chi2=self.gate[len(z)])
        self.counts["rejected" if nis is None else name] += 1
        return nis is not None

    def _zupt(self) -> bool:
        kf = self.kf
        H = np.zeros((3, kf.n))
        H[:, S.V_] = -np.eye(3)
        nis = kf.update(-kf.est.nav.v_e, H, np.eye(3) * self.opt.zupt_sigma_mps ** 2, gate_chi2=self.gate[3])
        if nis is not None:
            self.counts["zupt"] += 1
        return nis is not None

    def zaru_design(self, est: S.Estimate, gyro_mean):
        """ZARU residual ``w_mean - b_g - R_b_e w_ie`` and its design at ``est``."""
        z, J = C.zaru_residual(gyro_mean, est.gyro_bias_radps, est.nav.R_e_b)
        H = np.zeros((3, self.kf.n))
        H[:, S.BG] = -J["gyro_bias"]          # the error state's bias error: true = estimate + dx
        H[:, S.EPS] = J["eps_e"]
        return z, H

    def _zaru(self, gyro_mean, T_s: float) -> None:
        z, H = self.zaru_design(self.kf.est, gyro_mean)
        sig = max(self.opt.zaru_sigma_floor_radps, self.arw / math.sqrt(max(T_s, 1e-3)))
        self._apply(z, H, np.eye(3) * sig ** 2, "zaru")

    def nhc_design(self, est: S.Estimate, gyro_raw_radps, v_fwd_mps=None):
        """NHC (and speed) residual ``z`` and its design ``H`` (rows x, [y,] z) at ``est``."""
        nav = est.nav
        w_eb = W.omega_eb_b(np.asarray(gyro_raw_radps) - est.gyro_bias_radps, nav.R_e_b)
        z, J, _ = C.nhc_residual(est.bv_rad, nav.R_e_b, nav.v_e, w_eb, self.lever_b, est.wss_scale, v_fwd_mps,
                                 form="paper")
        H = np.zeros((z.size, self.kf.n))
        H[:, S.V_] = J["v_e"]
        H[:, S.EPS] = J["eps_e"] - J["omega_eb_b"] @ nav.R_e_b.T @ _OMEGA_SKEW
        H[:, S.BG] = J["omega_eb_b"]
        H[:, S.BV] = J["angles_bv"]
        if v_fwd_mps is not None:
            H[:, S.S_] = J["S"]
        return z, H

    def _nhc(self, t_now: float) -> None:
        kf = self.kf
        v_fwd = None
        if self.wheels is not None:
            sp = np.array([np.interp(t_now, self._t_wheel_mid, self.wheels.speed_mps[:, j]) for j in range(4)])
            v_fwd = C.wheel_speed(sp, self.opt.wheels)
        z, H = self.nhc_design(kf.est, kf.last_gyro_raw_radps, v_fwd)
        var = np.full(z.size, self.opt.nhc_sigma_mps ** 2)
        if v_fwd is not None:
            var[1] = kf.est.wss_scale ** 2 * self.var_speed
        self._apply(z, H, np.diag(var), "nhc")
