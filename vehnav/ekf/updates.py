"""Vehicle-sensor updates: GL/YRS velocity update eq (21) every Delta t (1 s), then the
WSS update eq (24) with the case of the strategy (sequential, as the paper), variances
from eqs (25)-(29). The physics is `vehnav.models` (eqs (4)-(29)); this module only maps
it onto the filter's error state.

Error-state mapping: the models' Jacobians ``J`` are derivatives w.r.t. a perturbation of
each argument (attitude ``R_e_b -> Exp(eps) R_e_b``, everything else additive); with the
filter's computed-minus-true error state (`vehnav.ekf.state`) a residual ``r(x)`` that
vanishes (up to noise) at the truth gives ``r(x_hat) = J dx + noise``, i.e. ``H = J``
column by column; for the gyro bias (``dd = d - d_hat``) through the body rate
``w = w_meas - d`` the same holds, ``H_dd = J_omega``.

Strategies -> WSS case: 1 no vehicle sensors; 2 case I (eq (12), two non-holonomic
constraints); 3 case II (eq (13), lateral from GL/YRS); 4 case III (eq (14), decomposed by
the rear side-slip angle of eq (11)).

The choices the paper leaves open are `vehnav.options.VehicleOptions` fields (the filter's
``glyrs_method``, ``glyrs_vertical``, ``glyrs_lever``, ``nhc_sigma_mps``, ``case2_lateral``,
``min_speed_mps``, ``v0_mode``, ``case2_hold_bv_heading``, ``case3_hold_bv_heading``,
``wss_glyrs_bias_columns``, ``zupt_at_standstill``); docs/options.md gives the reason and
the measurement behind each default.
"""

from __future__ import annotations

import numpy as np

from vehnav import frames
from vehnav.config import DriveConfig
from vehnav.ekf import state as S
from vehnav.ekf.filter import ErrorStateEKF
from vehnav.models import glyrs as G
from vehnav.models import misalignment as MIS
from vehnav.models.gravity import gravity_gradient_e
from vehnav.models import variances as VAR
from vehnav.models import wss as W
from vehnav.options import VehicleOptions

_OMEGA_SKEW = frames.skew(frames.earth_rate_e())


class VehicleUpdater:
    """GL/YRS (eq (21)) then WSS (eq (24)) updates for strategies 2-4."""

    def __init__(self, kf: ErrorStateEKF, config: DriveConfig, strategy: int, options: VehicleOptions | None = None):
        """``options``: `vehnav.options.VehicleOptions` (default: its defaults)."""
        self.opt = options or VehicleOptions()
        if strategy not in (2, 3, 4):
            raise ValueError("vehicle-sensor updates exist for strategies 2, 3 and 4")
        self.kf = kf
        self.case = {2: 1, 3: 2, 4: 3}[strategy]
        g, w = config.glyrs, config.wheels
        self.var_f = VAR.specific_force_cov_gy(g.gl1_sigma_mps2, g.gl2_sigma_mps2)   # eq (25)
        self.var_gamma = g.yrs_sigma_radps ** 2
        self.var_wss = w.sigma_mps ** 2 / 2.0                                          # eq (9)
        self.var_nhc = self.opt.nhc_sigma_mps ** 2
        self.lever_rear_b = np.asarray(w.rear_axle_lever_b_m, float)
        self.L_r_m = float(g.lever_b_m[1] - w.rear_axle_lever_b_m[1])  # rear axle behind the GL/YRS
        self.lever_gy_b = np.asarray(g.lever_b_m, float) if self.opt.glyrs_lever else None
        self.V0_b = None
        self.cov_V0 = None
        self.H0_b = None
        self.last = {}

    # --- start of an interval: V0 of eq (16) ---------------------------------------------
    def _w_eb(self, est, gyro_raw_radps):
        return W.omega_eb_b(np.asarray(gyro_raw_radps) - est.gyro_bias_radps, est.nav.R_e_b)

    def start_interval(self) -> None:
        """Start of an eq (16) interval: ``V0`` from the integrated system.

        ``V0`` is kept in b (``V0_b = R_b_e v_e [+ w_eb_b x lever_b]``) and rotated into GY
        with the *current* estimate of the b-GY misalignment each time it is used
        (`V0_gy`): the misalignment is a random constant, the same state at the start and
        at the end of the interval, so its error enters ``V0`` and eq (17) alike and the
        eq (21) design matrix must carry both (`glyrs_residual`). The time-varying part of
        ``V0`` (velocity, attitude) is treated as the paper does: independent of the
        current error state, its covariance (eq (26)'s ``sigma_V0``) from the filter.
        """
        kf = self.kf
        kf.propagate_covariance()
        e = kf.est
        nav = e.nav
        w, lev = (self._w_eb(e, kf.last_gyro_raw_radps), self.lever_gy_b) if self.lever_gy_b is not None else (None, None)
        self.V0_b = G.predicted_velocity_gy(np.zeros(3), nav.R_e_b, nav.v_e, w, lev)
        self.H0_b = self._V0_b_design(e, kf.last_gyro_raw_radps)
        if self.opt.v0_mode == "tied":
            self.cov_V0 = np.zeros((3, 3))
            if self._on_feedback not in kf.feedback_listeners:
                kf.feedback_listeners.append(self._on_feedback)
        else:
            R_GY_b = MIS.dcm(e.bgy_rad)
            H = R_GY_b @ self.H0_b
            self.cov_V0 = H @ kf.P[:H.shape[1], :H.shape[1]] @ H.T

    def _V0_b_design(self, est, gyro_raw_radps) -> np.ndarray:
        """``d V0_b / d dx`` (3 x 15, the INS error state): ``V0_b = R_b_e v_e + w_eb_b x
        lever_b`` of the estimate, with ``H = J`` (computed-minus-true error state)."""
        nav = est.nav
        w, lev = (self._w_eb(est, gyro_raw_radps), self.lever_gy_b) if self.lever_gy_b is not None else (None, None)
        Jv = G.predicted_velocity_gy_jacobians(np.zeros(3), nav.R_e_b, nav.v_e, w, lev)
        H = np.zeros((3, S.N_INS))
        H[:, S.V_] = Jv["v_e"]
        H[:, S.EPS] = Jv["eps_e"]
        if "omega_eb_b" in Jv:
            H[:, S.BG] = Jv["omega_eb_b"]
            H[:, S.EPS] -= Jv["omega_eb_b"] @ nav.R_e_b.T @ _OMEGA_SKEW
        return H

    def _on_feedback(self, dx) -> None:
        """A correction applied inside the interval also corrects ``V0`` (``v0_mode="tied"``)."""
        if self.V0_b is not None and self.opt.v0_mode == "tied":
            self.V0_b = self.V0_b - self.H0_b @ np.asarray(dx)[:S.N_INS]

    def V0_gy(self, bgy_rad) -> np.ndarray:
        """Eq (16)'s ``V0^GY = R_GY_b V0_b`` with the misalignment ``bgy_rad``."""
        return MIS.dcm(bgy_rad) @ self.V0_b

    @property
    def V0_GY(self):
        return None if self.V0_b is None else self.V0_gy(self.kf.est.bgy_rad)

    # --- eq (21) -------------------------------------------------------------------------------
    def glyrs_residual(self, est: S.Estimate, f_gy, gamma, dt_s, gyro_raw_radps):
        """Eq (21) residual ``V^GY(16) - R_GY_b R_b_e v_e`` (at the GL/YRS point when
        ``glyrs_lever``) at ``est`` and the models' Jacobians."""
        nav = est.nav
        kw = {}
        if self.lever_gy_b is not None:
            kw = {"omega_eb_b_radps": self._w_eb(est, gyro_raw_radps), "lever_b_m": self.lever_gy_b}
        z, J = G.glyrs_residual(self.V0_gy(est.bgy_rad), f_gy, gamma, est.gl_bias_mps2, est.yrs_bias_radps,
                                est.bgy_rad, nav.R_e_b, nav.v_e, nav.r_e, dt_s, self.opt.glyrs_method, self.opt.glyrs_vertical, **kw)
        # V0 = R_GY_b V0_b depends on the same misalignment as eq (17): without this term
        # the filter "observes" the b-GY heading from |V| (eq (20)'s -V^GY eps^{b-GY}),
        # which cancels between V0 and eq (17), and drives it with unrelated residuals
        J["angles_bGY"] = J["angles_bGY"] + J["V0_GY"] @ MIS.rotate_jacobian(est.bgy_rad, self.V0_b)
        return z, J

    def glyrs_design(self, f_gy, gamma, dt_s):
        """``(z, H, R)`` of the eq (21) update (``z = r(x_hat) = H dx + w``)."""
        kf = self.kf
        e = kf.est
        z, J = self.glyrs_residual(e, f_gy, gamma, dt_s, kf.last_gyro_raw_radps)
        H = np.zeros((3, kf.n))
        H[:, S.R_] = J["r_e"]
        H[:, S.V_] = J["v_e"]
        H[:, S.EPS] = J["eps_e"]
        H[:, S.BGY] = J["angles_bGY"]
        H[:, S.BGL] = J["b_gl"]
        H[:, S.DYAW] = J["d_yaw"]
        if "omega_eb_b" in J:
            H[:, S.BG] = J["omega_eb_b"]
            H[:, S.EPS] -= J["omega_eb_b"] @ e.nav.R_e_b.T @ _OMEGA_SKEW
        if self.opt.v0_mode == "tied":
            H[:, :S.N_INS] += J["V0_GY"] @ MIS.dcm(e.bgy_rad) @ self.H0_b
        kf.propagate_covariance()
        var_b = np.zeros((3, 3))
        var_b[:2, :2] = kf.P[S.BGL, S.BGL]
        R = VAR.glyrs_velocity_cov(self.V0_GY, self.cov_V0, self.var_f, var_b, self.var_gamma,
                                   kf.P[S.DYAW, S.DYAW], float(np.mean(gamma)), e.yrs_bias_radps, dt_s)
        if self.opt.glyrs_vertical == "hold":
            R[2, 2] = max(R[2, 2], self.var_nhc)
        return z, H, R

    def glyrs_update(self, gl1_mps2, gl2_mps2, yaw_rate_radps, dt_s: float):
        """GL/YRS samples of the interval (n,) -> eq (21) update. Returns the NIS."""
        kf = self.kf
        if self.V0_b is None:
            return None
        f_gy = G.specific_force_gy(gl1_mps2, gl2_mps2)                                # eq (4)
        gamma = G.paper_gamma(yaw_rate_radps)     # the paper's clockwise yaw rate
        z, H, R = self.glyrs_design(f_gy, gamma, dt_s)
        nis = kf.update(z, H, R)
        # eq (16) again with the biases just estimated: the velocity the WSS cases use
        e = kf.est
        var_b = np.zeros((3, 3))
        var_b[:2, :2] = kf.P[S.BGL, S.BGL]
        cov_V = VAR.glyrs_velocity_cov(self.V0_GY, self.cov_V0, self.var_f, var_b, self.var_gamma,
                                       kf.P[S.DYAW, S.DYAW], float(np.mean(gamma)), e.yrs_bias_radps, dt_s)
        g_now = float(np.mean(gamma[-2:]))      # the yaw rate at the interval's end, uncorrected
        cov_V_sensor = VAR.glyrs_velocity_cov(self.V0_GY, self.cov_V0, self.var_f, 0.0, self.var_gamma, 0.0,
                                              float(np.mean(gamma)), e.yrs_bias_radps, dt_s)
        self.last = {"f_gy": f_gy, "gamma_samples": gamma, "dt_s": dt_s, "cov_V_GY": cov_V, "gamma_meas": g_now,
                     "cov_V_GY_sensor": cov_V_sensor, "nis_glyrs": nis}
        self.last["V_GY"] = self.gy_velocity(e)
        return nis

    def gy_velocity(self, est: S.Estimate) -> np.ndarray:
        """Eq (16) over the last GL/YRS interval with ``est``'s biases and b-GY misalignment
        (``V0 = R_GY_b V0_b`` and ``g^GY`` of eq (6) with the same misalignment)."""
        L = self.last
        g_gy = G.gravity_gy(est.bgy_rad, est.nav.R_e_b, frames.normal_gravity_e(est.nav.r_e))
        return G.propagate_velocity_gy(self.V0_gy(est.bgy_rad), L["f_gy"], L["gamma_samples"], est.gl_bias_mps2,
                                       est.yrs_bias_radps, g_gy, L["dt_s"], self.opt.glyrs_method, self.opt.glyrs_vertical)

    def gy_velocity_in_v(self, est: S.Estimate):
        """Eq (10) ``V_GY^v`` of the last interval and its derivatives w.r.t. the b-v and
        b-GY misalignment angles (3x3 each): ``V_GY^v = R_v_b R_GY_b^T V^GY(eq 16)`` with
        ``V0 = R_GY_b V0_b``, so the b-GY angles enter through eq (10), ``V0`` and ``g^GY``;
        and w.r.t. the INS error state (3x15): attitude and position through ``g^GY`` (eq
        (18)), and with ``v0_mode="tied"`` velocity, attitude, gyro bias through ``V0``."""
        L = self.last
        R_e_b = est.nav.R_e_b
        g_e = frames.normal_gravity_e(est.nav.r_e)
        g_gy = G.gravity_gy(est.bgy_rad, R_e_b, g_e)
        V_GY, Jp = G.propagate_velocity_gy(self.V0_gy(est.bgy_rad), L["f_gy"], L["gamma_samples"],
                                           est.gl_bias_mps2, est.yrs_bias_radps, g_gy, L["dt_s"], self.opt.glyrs_method,
                                           self.opt.glyrs_vertical, jacobians=True)
        J10 = W.gy_velocity_in_v_jacobians(V_GY, est.bv_rad, est.bgy_rad)
        dV_dbgy = (Jp["V0_GY"] @ MIS.rotate_jacobian(est.bgy_rad, self.V0_b)
                   + Jp["g_gy"] @ G.gravity_gy_jacobians(est.bgy_rad, R_e_b, g_e)["angles_bGY"])
        # eq (6)'s gravity is projected with the estimated attitude and position (eq (18))
        Jg = G.gravity_gy_jacobians(est.bgy_rad, R_e_b, g_e)
        dV_dins = np.zeros((3, S.N_INS))
        dV_dins[:, S.EPS] = J10["V_GY"] @ Jp["g_gy"] @ Jg["eps_e"]
        dV_dins[:, S.R_] = J10["V_GY"] @ Jp["g_gy"] @ Jg["g_e"] @ gravity_gradient_e(est.nav.r_e)
        if self.opt.v0_mode == "tied":
            dV_dins += J10["V_GY"] @ Jp["V0_GY"] @ MIS.dcm(est.bgy_rad) @ self.H0_b
        dV_dbias = J10["V_GY"] @ np.column_stack([Jp["b_gl"], Jp["d_yaw"]])
        return (W.gy_velocity_in_v(V_GY, est.bv_rad, est.bgy_rad), J10["angles_bv"],
                J10["angles_bGY"] + J10["V_GY"] @ dV_dbgy, dV_dins, dV_dbias)

    # --- eq (24) -----------------------------------------------------------------------------
    def wss_vector(self, v_wss_mps, est: S.Estimate | None = None):
        """V_WSS (eqs (12)-(14)), its covariance for this strategy's case, beta_r, and the
        derivative of V_WSS w.r.t. the misalignment angles and, with ``v0_mode="tied"``, the
        INS error state (3 x 21: b-v, b-GY, then the 15 INS states).

        Cases II and III compute V_WSS from the filter's own estimate (eq (10) rotates the
        GL/YRS velocity with the estimated ``R_v_b R_GY_b^T``): V_WSS is a function of the
        misalignment states, and that dependence belongs in the design matrix of eq (24)
        (`wss_update`). Eq (24) as printed treats V_WSS as a measurement; then the lateral
        row ``(R_v_b R_GY_b^T V^GY)_x - (R_v_b R_b_e v)_x``, which is independent of the
        b-v heading to first order, "observes" it with gain ``|V|`` and drives it with the
        GL/YRS integration noise.
        """
        e = self.kf.est if est is None else est
        dV = np.zeros((3, 6 + S.N_INS + 3))
        if self.case == 1 or not self.last:
            return W.wss_vector_case1(v_wss_mps), VAR.wss_measurement_cov(1, self.var_wss, self.var_nhc), np.nan, dV
        V_v, dVv_bv, dVv_bgy, dVv_ins, dVv_bias = self.gy_velocity_in_v(e)               # eq (10)
        if not self.opt.wss_glyrs_bias_columns:
            dVv_bias = np.zeros((3, 3))
        dVv = np.hstack([dVv_bv, dVv_bgy, dVv_ins, dVv_bias])
        cov_V_GY = self.last.get("cov_V_GY_sensor", self.last["cov_V_GY"]) if self.opt.wss_glyrs_bias_columns else self.last["cov_V_GY"]
        C_v = VAR.gy_velocity_cov_in_v(cov_V_GY, e.bv_rad, e.bgy_rad)                    # eq (27)
        gam = self.last["gamma_meas"] - e.yrs_bias_radps     # eq (11)'s yaw rate at the update
        # gamma = gamma_meas - d_yaw: d gamma / d dd_yaw = -1 (computed-minus-true)
        dgam = np.zeros(dVv.shape[1])
        if self.opt.wss_glyrs_bias_columns:
            dgam[-1] = -1.0
        if self.case == 2:
            lat = V_v[0] - (self.L_r_m * gam if self.opt.case2_lateral == "rear" else 0.0)
            var_lat = C_v[0, 0] + (self.L_r_m ** 2 * self.var_gamma if self.opt.case2_lateral == "rear" else 0.0)
            dV[0] = dVv[0] - (self.L_r_m * dgam if self.opt.case2_lateral == "rear" else 0.0)
            return (W.wss_vector_case2(v_wss_mps, lat),
                    VAR.wss_measurement_cov(2, self.var_wss, self.var_nhc, var_lateral=var_lat), np.nan, dV)
        if abs(V_v[1]) < self.opt.min_speed_mps:
            beta, var_beta = 0.0, 1.0
        else:
            beta = float(W.rear_side_slip(V_v, gam, self.L_r_m))                       # eq (11)
            var_beta = float(VAR.side_slip_variance(V_v, gam, self.L_r_m, C_v[0, 0], C_v[1, 1],
                                                    self.var_gamma))                     # eq (28)
            dbx, dby, dbg = W.rear_side_slip_partials(V_v, gam, self.L_r_m)
            dV = np.outer(W.wss_vector_case3_jacobians(v_wss_mps, beta)["beta_r"],
                          dbx * dVv[0] + dby * dVv[1] + dbg * dgam)
        return (W.wss_vector_case3(v_wss_mps, beta),
                VAR.wss_measurement_cov(3, self.var_wss, self.var_nhc, v_wss_mps=v_wss_mps, beta_r_rad=beta,
                                        var_beta=var_beta), beta, dV)                    # eq (29)

    def wss_residual(self, est: S.Estimate, V_WSS, gyro_raw_radps):
        """Eq (24) residual (paper form ``S V_WSS - R_v_b R_b_e v``, rear-axle point) at
        ``est``; the body rate is the raw gyro rate corrected by ``est``'s bias. Case II's
        lateral component is the GL/YRS velocity: not scaled by ``S``
        (`vehnav.models.wss.wss_residual`, ``lateral_from_wheels``)."""
        nav = est.nav
        w_eb = W.omega_eb_b(np.asarray(gyro_raw_radps) - est.gyro_bias_radps, nav.R_e_b)
        return W.wss_residual(est.wss_scale, V_WSS, est.bv_rad, nav.R_e_b, nav.v_e, w_eb, self.lever_rear_b, "paper",
                              lateral_from_wheels=(self.case != 2))

    def wss_update(self, v_rl_mps: float, v_rr_mps: float, var_factor: float = 1.0):
        """Eq (24) update at the current state, V_WSS by the strategy's case. ``var_factor``
        (the interpolated wheel speeds' noise over a sample's) is not used: the paper's
        strategies keep eq (9)'s variance of two samples (strategy 5 uses it)."""
        kf = self.kf
        e = kf.est
        v_wss = float(W.rear_wheel_average(v_rl_mps, v_rr_mps))                          # eq (9)
        V_WSS, C_WSS, beta, dV_WSS = self.wss_vector(v_wss)
        if self.case == 3:
            # at standstill eq (29)'s lateral variance vanishes (v = 0, beta = 0): a zero-
            # variance row whose calibration columns are ~|v_hat| ~ mm/s made the filter
            # move the b-v roll/pitch 5 sigma during the static start. Floored at the
            # wheel-speed variance, as the graph (`vehnav.graph.vehicle`)
            C_WSS = C_WSS.copy()
            C_WSS[0, 0] = max(C_WSS[0, 0], self.var_wss)
        if v_wss == 0.0 and self.opt.zupt_at_standstill:
            return self._zupt(C_WSS)
        z, J = self.wss_residual(e, V_WSS, kf.last_gyro_raw_radps)
        H = self._rear_axle_design(J, e)
        H[:, S.S_] = J["S"]
        H[:, S.BV] = J["angles_bv"] + J["V_WSS"] @ dV_WSS[:, :3]
        H[:, S.BGY] = J["V_WSS"] @ dV_WSS[:, 3:6]
        H[:, :S.N_INS] += J["V_WSS"] @ dV_WSS[:, 6:6 + S.N_INS]       # V_WSS through V0 (cases II, III)
        H[:, S.BGL] = J["V_WSS"] @ dV_WSS[:, 6 + S.N_INS:8 + S.N_INS]  # and through eq (16)'s biases
        H[:, S.DYAW] = J["V_WSS"] @ dV_WSS[:, 8 + S.N_INS]
        if (self.case == 2 and self.opt.case2_hold_bv_heading) or (self.case == 3 and self.opt.case3_hold_bv_heading):
            H[:, S.BV.start + 2] = 0.0
        R = e.wss_scale ** 2 * C_WSS
        if self.case == 2:
            R[0, 0] = C_WSS[0, 0]                                      # the GL/YRS lateral is not scaled
        nis = kf.update(z, H, R)
        self.last["beta_r"] = beta
        self.last["nis_wss"] = nis
        return nis

    def _rear_axle_design(self, J, est) -> np.ndarray:
        """Eq (24)'s design matrix (3, n) through the predicted rear-axle velocity of eq (22)
        alone: velocity, attitude and gyro bias (``w_eb_b = w_ib_b - R_b_e w_ie``)."""
        H = np.zeros((3, self.kf.n))
        H[:, S.V_] = J["v_e"]
        H[:, S.EPS] = J["eps_e"] - J["omega_eb_b"] @ est.nav.R_e_b.T @ _OMEGA_SKEW
        H[:, S.BG] = J["omega_eb_b"]
        return H

    def _zupt(self, C_WSS):
        """Both rear wheels read 0: eq (24) as a zero-velocity update of the rear-axle
        centre, ``0 - R_v_b (R_b_e v_e + w_eb_b x lever)``, on the INS states only (the
        graph's `vehnav.factors.wss.zupt_factor`). At zero speed the wheel speed carries
        no information on ``S`` (it multiplies 0) nor, to first order, on the misalignments
        (they rotate a zero vector); their columns, ~|v_hat|, would only let noise move them."""
        kf = self.kf
        e = kf.est
        z, J = self.wss_residual(e, np.zeros(3), kf.last_gyro_raw_radps)
        nis = kf.update(z, self._rear_axle_design(J, e), np.asarray(C_WSS, float))
        self.last["beta_r"] = 0.0 if self.case == 3 else np.nan
        self.last["nis_wss"] = nis
        return nis
