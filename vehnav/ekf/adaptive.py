"""Strategy 5, "adaptive" (beyond the paper): case I's constraints with the slip
compliances, each row applied only while it holds.

Per vehicle epoch (every ``glyrs_interval_s``, after the GL/YRS update of eq (21) as in
strategies 2-4) the three rows of `vehnav.models.slip_compliance.compliant_residual` --
lateral NHC with the rear-axle side-slip compliance, forward WSS speed with the
driven-wheel slip compliance, vertical NHC -- are tested one by one against their
predicted covariance (`vehnav.models.violation`): a row whose innovation exceeds
``VehicleOptions.gate_sigma`` times the square root of ``(H P H^T + R)_ii`` is violated (a slide, wheel spin or lock, a
bump) and is left out of the update; the others are applied together. The filter, the
incremental solver and the batch smoother make this decision with the same threshold
(`vehnav.graph.vehicle`). Both rear wheels at 0: the zero-velocity update of strategies
2-4 when its rows pass the same test (a standstill), else the rows above with the wheels'
0 (a wheel lock: the forward row fails). Rejections are counted per row, over the drive and
inside each outage, the refused standstills apart.
"""

from __future__ import annotations

import numpy as np

from vehnav.config import DriveConfig
from vehnav.ekf import state as S
from vehnav.ekf.filter import ErrorStateEKF
from vehnav.ekf.updates import VehicleUpdater
from vehnav.models import slip_compliance as SC
from vehnav.models.violation import Rejections, rows_that_hold, standstill_holds
from vehnav.models import wss as W
from vehnav.options import VehicleOptions

class AdaptiveVehicleUpdater(VehicleUpdater):
    """GL/YRS (eq (21)) then the gated, slip-compliant case I update of strategy 5."""

    def __init__(self, kf: ErrorStateEKF, config: DriveConfig, options: VehicleOptions | None = None, outages=(),
                 oracle_slip=None):
        """``oracle_slip(t_gps_s) -> (beta_r_rad, kappa)``: benchmarks only (the ceiling of
        `benchmarks/slip_ceiling.py`): the simulator's true rear side slip and rear-wheel
        slip ratio in place of the compliance model (its columns then carry nothing)."""
        super().__init__(kf, config, 2, options)
        self.rejections = Rejections(outages)
        self.oracle_slip = oracle_slip
        self._model_sigma = (self.opt.slip_model_lateral_sigma_rad_per_mps2, self.opt.slip_model_forward_sigma_per_mps2)
        self.var_wss_sample = self.var_wss           # eq (9) of two samples; `wss_update` scales it

    def residual(self, est: S.Estimate, v_wss_mps: float, gyro_raw_radps, f_b_mps2):
        """The three rows' residual at ``est`` (`vehnav.models.slip_compliance`) and the
        model's Jacobians; the body rate is the raw gyro rate corrected by ``est``'s bias,
        ``f_b_mps2`` the step's bias-corrected specific force (rotated by ``est``'s b-v angles)."""
        nav = est.nav
        w_eb = W.omega_eb_b(np.asarray(gyro_raw_radps) - est.gyro_bias_radps, nav.R_e_b)
        if self.oracle_slip is None:
            return SC.compliant_residual(est.wss_scale, v_wss_mps, est.slip_k, f_b_mps2, est.bv_rad, nav.R_e_b, nav.v_e,
                                         w_eb, self.lever_rear_b,
                                         SC.road_load_mps2(self.opt.slip_road_load_mps2, self.opt.slip_road_drag_per_m,
                                                           v_wss_mps))
        beta, kappa = self.oracle_slip(nav.t_s)
        return SC.given_slip_residual(est.wss_scale, v_wss_mps, float(np.tan(beta)), kappa, est.bv_rad, nav.R_e_b,
                                      nav.v_e, w_eb, self.lever_rear_b)

    def design(self, v_wss_mps: float):
        """``(z, H, R)`` of the three rows at the current state (``z = H dx + w``)."""
        kf = self.kf
        e = kf.est
        z, J = self.residual(e, v_wss_mps, kf.last_gyro_raw_radps, kf.last_f_b_mps2)
        H = self._rear_axle_design(J, e)
        H[:, S.S_] = J["S"]
        H[:, S.BV] = J["angles_bv"]
        H[:, S.SLIP] = J["k"]
        f_v = SC.specific_force_v(kf.last_f_b_mps2, e.bv_rad)
        var = SC.row_variances(self.opt.adaptive_nhc_sigma_mps, self.opt.adaptive_vertical_sigma_mps, 0.0, f_v,
                               v_wss_mps, self._model_sigma)
        var[1] += self.var_wss * e.wss_scale ** 2                 # the paper form's S v_WSS noise
        R = np.diag(var)
        return z, H, R

    def standstill_confirmed(self, R_zupt) -> bool:
        """Both rear wheels at 0: is it a standstill? The zero-velocity update's rows (the
        rear-axle centre's velocity, `_zupt`) tested against ``H P H^T + R`` like the
        constraint rows (`vehnav.models.violation.standstill_holds`); a car the IMU says is
        moving (a wheel lock) fails it."""
        kf = self.kf
        e = kf.est
        z, J = self.wss_residual(e, np.zeros(3), kf.last_gyro_raw_radps)
        kf.propagate_covariance()
        return standstill_holds(z, self._rear_axle_design(J, e), kf.P, np.diag(R_zupt), self.opt.gate_sigma)

    def wss_update(self, v_rl_mps: float, v_rr_mps: float, var_factor: float = 1.0):
        """Strategy 5's constraint update at the current state (module docstring); the wheel
        speeds interpolated between samples, their noise ``var_factor`` times a sample's
        (`vehnav.models.wss.interpolation_variance_factor`)."""
        self.var_wss = self.var_wss_sample * float(var_factor)
        kf = self.kf
        e = kf.est
        v_wss = float(W.rear_wheel_average(v_rl_mps, v_rr_mps))                          # eq (9)
        if v_wss == 0.0 and self.opt.zupt_at_standstill:
            R0 = np.diag([self.var_nhc, self.var_wss, self.var_nhc])
            if self.standstill_confirmed(R0):
                self.rejections.add(e.nav.t_s, (False, False, False))
                return self._zupt(R0)
            self.rejections.refuse_standstill(e.nav.t_s)     # a wheel lock: the moving car's rows below
        z, H, R = self.design(v_wss)
        kf.propagate_covariance()
        ok = rows_that_hold(z, H, kf.P, np.diag(R), self.opt.gate_sigma)
        self.rejections.add(e.nav.t_s, ~ok)
        self.last["beta_r"] = np.nan
        if not ok.any():
            self.last["nis_wss"] = None
            return None
        nis = kf.update(z[ok], H[ok], R[np.ix_(ok, ok)])
        self.last["nis_wss"] = nis
        return nis
