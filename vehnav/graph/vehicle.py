"""Vehicle-sensor factors of strategies 2-4 for the builder: WSS at each node, GL/YRS
between nodes (the paper's eqs; the physics is `vehnav.models`).

WSS (eq (24)) at every node k from the rear-wheel average (eq (9)) at t_k, the wheel
samples interpolated between their mid-interval times (as the filter, `vehnav.ekf.run`).
Standstill included: where both rear wheels read 0 the factor is, in every case, a
zero-velocity update on ``X(k), V(k)`` only (`vehnav.factors.wss.zupt_factor`: at rest it
has no information on ``S`` or ``M_BV``, and with their keys in it tied the incremental
``S`` to the static start), with the case's covariance:

* case I (strategy 2), eq (12): ``[0, v_WSS, 0]``, two non-holonomic constraints with
  ``BuildOptions``-level sigma ``nhc_sigma_mps`` (the paper gives none);
* case II (strategy 3), eq (13): lateral ``(V_GY^v)_x`` of the GL/YRS-propagated velocity
  (eqs (16), (10)), variance eq (27), moved to the rear axle (``- L_r gamma``, eq (11)'s
  numerator) because the predicted velocity is the rear axle's; the b-v heading held at its
  prior mean (not observable in case II; the filter's ``CASE2_HOLD_BV_HEADING``);
* case III (strategy 4), eq (14): decomposed by the rear side-slip angle eq (11), variances
  eqs (28)(29); ``beta_r = 0`` with variance 1 rad^2 below 0.5 m/s (the filter's fallback);
  the b-v heading held at its prior mean too (seen only through eq (11)'s ``L_r gamma``
  and the GL/YRS errors; the filter's ``CASE3_HOLD_BV_HEADING``).

The yaw rate of eqs (11)/(13) is the one at the node (mean of the interval's last two
samples, the filter's). These choices make the incremental solver match the filter (what
each one bought: docs/options.md, section "[estimator.vehicle]").

For cases II/III the GL/YRS velocity ``V_WSS`` is built from is a function of the
variables (`vehnav.factors.wss.wss_factor_gy`): eq (16) from ``V0`` = eq (17) of the
``X(k-1), V(k-1), M_BGY`` variables with the ``G(k-1)`` biases, the same
`vehnav.factors.glyrs.GlyrsInterval` as the GL/YRS factor of that interval; the yaw rate
of eq (11) is corrected by the ``d_Yaw`` variable. (Built from node k-1's *estimate*, the
lateral velocity would re-measure the solver's own velocity, as in the EKF before its
``V0`` was tied to the error state.) `refresh_wss` re-expands the propagations (first
order in ``d_Yaw``) and the noise models about a new estimate.

Every factor is made from a `vehnav.factors.vehicle_block.FactorSpec` (its constructor and
arguments, kept in ``specs`` by graph index): the incremental solvers use the
CustomFactors, the batch LM the vectorized `block` built from the same specs.

GL/YRS between k-1 and k (all of strategies 2-4): eq (4) specific forces and the paper's
clockwise yaw rate (`vehnav.models.glyrs.paper_gamma`) of the samples in (t_{k-1}, t_k];
noise = the white sensor noise of the interval means integrated over dt
(`vehnav.models.variances.glyrs_velocity_cov_graph` with per-sample variances / n), and a
vertical-hold sigma on the z row.
"""

from __future__ import annotations

import numpy as np

from vehnav import frames
from vehnav.factors import glyrs as fgl
from vehnav.factors import glyrs_batch
from vehnav.factors import slip_wss as fslip
from vehnav.factors.vehicle_block import FactorSpec, VehicleBlock
from vehnav.factors import keys as K
from vehnav.models import glyrs as mgl
from vehnav.models import variances as mvar
from vehnav.models import slip_compliance as slip_model
from vehnav.models import wss as mwss
from vehnav.models import violation
from vehnav.models.violation import Rejections
from vehnav.options import VehicleOptions


class VehicleFactors:
    def __init__(self, builder, drive, options: VehicleOptions | None = None):
        self.b = builder
        self.cfg = drive.config
        self.wheels = drive.wheels
        self.gl = drive.glyrs
        self.opt = options or VehicleOptions()
        self.case = {2: 1, 3: 2, 4: 3, 5: 1}[builder.opt.strategy]
        # strategy 5: case I with the slip compliances, rows gated (`_slip_wss_factor`);
        # ``slip_gate(k, z, J) -> mask`` is the estimator's violation test (None: keep all)
        self.adaptive = builder.opt.strategy == 5
        self.slip_gate = None
        self.slip_robust_k = None      # the batch's first pass: Cauchy kernel at this many sigmas
        self.rejections = Rejections(drive.config.outages) if self.adaptive else None
        # benchmarks only: ``oracle_slip(t) -> (beta_r, kappa)``, the true slip in place of the
        # compliances (the ceiling, `benchmarks/slip_ceiling.py`; set on the builder by `solve_batch`)
        self.oracle_slip = getattr(builder, "oracle_slip", None)
        self.lever_ra = np.asarray(self.cfg.wheels.rear_axle_lever_b_m, float)
        self.lever_gy = np.asarray(self.cfg.glyrs.lever_b_m, float)
        # L_r: the rear axle lies L_r behind the GL/YRS unit (forward axis of b ~ v)
        self.L_r = float(self.lever_gy[1] - self.lever_ra[1])
        self.wss_index: dict[int, int] = {}
        self.glyrs_index: dict[int, int] = {}
        self.glyrs_info: dict[int, tuple] = {}
        # graph index -> (FactorSpec, the CustomFactor built from it): `block`'s input
        self.specs: dict[int, tuple] = {}
        # `_expand_all`'s eq (16) inputs and expansions by node, taken by `_propagation`
        self._inputs_cache: dict[int, tuple] = {}
        self._expansion_cache: dict[int, tuple] = {}
        self._wheel_dt = float(np.median(np.diff(self.wheels.t_gps_s))) if self.wheels.t_gps_s.size > 1 else 0.0
        self._wheel_mid = self.wheels.t_gps_s - 0.5 * self._wheel_dt     # the samples' mid-interval times
        imu = builder.imu
        self._imu_t = imu.t
        self._gyro = imu.gyro
        self._acc = getattr(imu, "acc", None)       # strategy 5 only

    def gyro_at(self, t):
        i = int(np.clip(np.searchsorted(self._imu_t, t - 1e-7), 0, self._imu_t.size - 1))
        return self._gyro[i] - self.b.initial.atConstantBias(K.B(0)).gyroscope()

    def acc_at(self, t, acc_bias_mps2=None):
        """The IMU's specific force [m/s^2] of the sample ending at ``t`` (as `gyro_at`),
        corrected by ``acc_bias_mps2`` (default: the first node's accelerometer bias estimate)."""
        i = int(np.clip(np.searchsorted(self._imu_t, t - 1e-7), 0, self._imu_t.size - 1))
        if acc_bias_mps2 is None:
            acc_bias_mps2 = self.b.initial.atConstantBias(K.B(0)).accelerometer()
        return self._acc[i] - acc_bias_mps2

    def _slip_inputs(self, t, ang, v, acc_bias_mps2=None):
        """``(f^b, var_rows)`` of strategy 5's rows at ``t``: the bias-corrected specific
        force in b (the factor rotates it by its ``M_BV``) and the rows' variances, with the
        force in v at the b-v angles ``ang`` (`vehnav.models.slip_compliance`)."""
        f_b = self.acc_at(t, acc_bias_mps2)
        f_v = slip_model.specific_force_v(f_b, ang)
        o = self.opt
        var_rows = slip_model.row_variances(o.adaptive_nhc_sigma_mps, o.adaptive_vertical_sigma_mps,
                                            self._var_wss(t), f_v, v,
                                            (o.slip_model_lateral_sigma_rad_per_mps2,
                                             o.slip_model_forward_sigma_per_mps2))
        return f_b, var_rows

    def _slip_wss_factor(self, k, values, v):
        """Strategy 5 at node k: the rows of the slip-compliant case I that hold
        (`vehnav.factors.slip_wss`, `vehnav.models.violation`); None when none holds."""
        t = self.b.t_nodes[k]
        ang = np.asarray(values.atVector(K.M_BV), float)
        acc_bias = values.atConstantBias(K.B(k)).accelerometer() if values.exists(K.B(k)) else None
        f_b, var_rows = self._slip_inputs(t, ang, v, acc_bias)
        o = self.opt
        gyro = self.gyro_at(t)
        road = slip_model.road_load_mps2(o.slip_road_load_mps2, o.slip_road_drag_per_m, v)
        given = None
        if self.oracle_slip is not None:
            beta, kappa = self.oracle_slip(t)
            given = (float(np.tan(beta)), float(kappa))
        ok = np.ones(3, bool)
        if self.slip_gate is not None:
            R = values.atPose3(K.X(k)).rotation().matrix()
            z, J = fslip.slip_wss_linearized(R, values.atVector(K.V(k)), values.atDouble(K.S), ang,
                                             values.atVector(K.SLIP), v, f_b, self.lever_ra, gyro,
                                             road, given)
            ok = np.asarray(self.slip_gate(k, z, J, var_rows), bool)
        self.rejections.add(t, ~ok)
        if not ok.any():
            return None
        return FactorSpec("slip_wss", dict(pose_key=K.X(k), vel_key=K.V(k), scale_key=K.S, mount_key=K.M_BV,
                                           slip_key=K.SLIP, v_wss_mps=v, f_b_mps2=f_b, var_rows=var_rows,
                                           rows=tuple(int(i) for i in np.flatnonzero(ok)), lever_b=self.lever_ra,
                                           gyro_radps=gyro, robust_k=self.slip_robust_k,
                                           road_load_mps2=road, given_slip=given))

    def regate_slip(self, values, gate_sigma: float) -> None:
        """The batch's second pass of strategy 5: each node's rows tested about ``values``
        (the first, robust solution) against their noise alone (the smoothed state's own
        uncertainty, cm/s, left out), violated rows dropped, Gaussian noise; the factors
        replaced in the graph and the rejections counted anew. A node with no row left
        keeps its forward row with a 1e6 variance (a factor needs a row; no information).
        The rows' input ``f^b`` is recomputed with the node's accelerometer bias in
        ``values`` and their variances with its b-v angles."""
        self.rejections = Rejections(self.cfg.outages)
        for k, idx in self.wss_index.items():
            spec, _ = self.specs[idx]
            if spec.kind != "slip_wss":
                if spec.kind == "zupt":
                    self.rejections.add(self.b.t_nodes[k], (False, False, False))
                continue
            if spec.kwargs["v_wss_mps"] == 0.0:
                self.rejections.refuse_standstill(self.b.t_nodes[k])    # refused by `_standstill_confirmed`
            f_b, var_rows = self._slip_inputs(self.b.t_nodes[k], np.asarray(values.atVector(K.M_BV), float),
                                              spec.kwargs["v_wss_mps"],
                                              values.atConstantBias(K.B(k)).accelerometer())
            a = dict(spec.kwargs, f_b_mps2=f_b, var_rows=var_rows, rows=(0, 1, 2), robust_k=None)
            z = np.asarray(fslip.slip_wss_factor(**a).unwhitenedError(values))
            no_prediction = np.zeros((3, 1)), np.zeros((1, 1))          # J C J^T = 0: the noise alone
            ok = violation.rows_that_hold(z, *no_prediction, a["var_rows"], gate_sigma)
            self.rejections.add(self.b.t_nodes[k], ~ok)
            if not ok.any():
                a["rows"], a["var_rows"] = (1,), np.array([1e6, 1e6, 1e6])
            else:
                a["rows"] = tuple(int(i) for i in np.flatnonzero(ok))
            new = FactorSpec("slip_wss", a)
            f = new.build()
            self.b.graph.replace(idx, f)
            self.specs[idx] = (new, f)

    def _gl_samples(self, t0, t1):
        t = self.gl.t_gps_s
        s = (t > t0 + 1e-7) & (t <= t1 + 1e-7)
        f = mgl.specific_force_gy(self.gl.gl1_mps2[s], self.gl.gl2_mps2[s])
        gam = mgl.paper_gamma(self.gl.yaw_rate_radps[s])
        return f, gam

    def _v_wss(self, t):
        """Eq (9) rear-wheel average at ``t`` [m/s]. A wheel sample is the average over
        ``(t_i - dt, t_i]`` (the models' / simulator's convention), i.e. the speed at
        ``t_i - dt/2``: the rear-wheel speeds are interpolated between those mid-interval
        times, as the filter does (`vehnav.ekf.run`; it needs the sample after ``t``,
        50 ms of latency at 20 Hz). Taking the sample stamped ``t`` instead put the speed
        of 25 ms earlier into each factor (~2.5 cm/s per m/s^2 of acceleration) and made
        the incremental differ from the filter in the outages (seed 1, 530 s, S2: 15 cm
        RMS difference; `studies/incremental_vs_ekf_probe.py`). None outside the stream."""
        wt = self.wheels.t_gps_s
        if wt.size < 2:
            return None
        mid = self._wheel_mid
        if t < mid[0] - 1e-9 or t > mid[-1] + 1e-9:
            return None
        sp = self.wheels.speed_mps
        return float(mwss.rear_wheel_average(np.interp(t, mid, sp[:, 2]), np.interp(t, mid, sp[:, 3])))

    def _var_wss(self, t) -> float:
        """The noise variance of `_v_wss` at ``t`` [m^2/s^2]: eq (9) of two wheel samples
        times the interpolation's factor (`vehnav.models.wss.interpolation_variance_factor`),
        strategy 5's (as its filter, `vehnav.ekf.adaptive`)."""
        mid = self._wheel_mid
        return self.cfg.wheels.sigma_mps**2 / 2.0 * mwss.interpolation_variance_factor(t, mid)

    def add(self, k: int, values) -> None:
        """Vehicle factors of node k (GL/YRS from k-1, WSS at k) about ``values``."""
        b = self.b
        if k > 0:
            self._add_glyrs(k, values)
        spec = self._wss_factor(k, values)
        if spec is not None:
            f = spec.build()
            self.wss_index[k] = b._add(f)
            self.specs[self.wss_index[k]] = (spec, f)

    def _propagation_inputs_many(self, ks, values) -> dict:
        """Eq (16)'s inputs of the intervals (k-1, k] ending at the nodes ``ks`` (k >= 1)
        about ``values``, the models' vectorized functions over all of them (eqs (4), (6),
        (17)): k -> ``(f, gam, dt, V0, b_GL, d_Yaw, g_gy, ge0, ge1)``, intervals without
        GL/YRS samples left out. One interval (the incremental solver's node) is the
        ``ks = [k]`` case."""
        if not ks:
            return {}
        b = self.b
        ks = np.asarray(ks, dtype=int)
        tn = np.asarray(b.t_nodes, float)
        t0, t1 = tn[ks - 1], tn[ks]
        tg = self.gl.t_gps_s
        # the samples in (t0, t1] of `_gl_samples`, as index ranges
        lo = np.searchsorted(tg, t0 + 1e-7, side="right")
        hi = np.searchsorted(tg, t1 + 1e-7, side="right")
        s0 = int(lo.min())
        s1 = max(int(hi.max()), s0)
        f_all = mgl.specific_force_gy(self.gl.gl1_mps2[s0:s1], self.gl.gl2_mps2[s0:s1])   # eq (4)
        gam_all = mgl.paper_gamma(self.gl.yaw_rate_radps[s0:s1])
        nodes = sorted(set(ks.tolist()) | set((ks - 1).tolist()))
        row = {k: i for i, k in enumerate(nodes)}
        poses = [values.atPose3(K.X(k)) for k in nodes]
        R = np.array([T.rotation().matrix() for T in poses]).reshape(-1, 3, 3)
        ge = frames.normal_gravity_e(np.array([np.asarray(T.translation()) for T in poses]).reshape(-1, 3))
        i0, i1 = np.array([row[k] for k in ks - 1]), np.array([row[k] for k in ks])
        R0, R1 = R[i0], R[i1]
        v0 = np.array([values.atVector(K.V(k)) for k in ks - 1]).reshape(-1, 3)
        gb = np.array([values.atVector(K.G(k)) for k in ks - 1]).reshape(-1, 3)
        ang = values.atVector(K.M_BGY)
        gi = np.clip(np.searchsorted(self._imu_t, t0 - 1e-7), 0, self._imu_t.size - 1)      # `gyro_at`
        gyro0 = self._gyro[gi] - self.b.initial.atConstantBias(K.B(0)).gyroscope()
        w0 = mwss.omega_eb_b(gyro0, R0)
        V0 = mgl.predicted_velocity_gy(ang, R0, v0, w0, self.lever_gy)
        g_gy = 0.5 * (mgl.gravity_gy(ang, R0, ge[i0]) + mgl.gravity_gy(ang, R1, ge[i1]))
        out = {}
        for m, k in enumerate(ks.tolist()):
            if hi[m] <= lo[m]:
                continue
            out[k] = (f_all[lo[m] - s0:hi[m] - s0], gam_all[lo[m] - s0:hi[m] - s0], t1[m] - t0[m], V0[m], gb[m, :2], gb[m, 2], g_gy[m],
                      ge[i0[m]], ge[i1[m]])
        return out

    def _expand_all(self, ks, values) -> None:
        """Eq (16) expanded for the intervals ending at the nodes ``ks`` at once
        (`vehnav.factors.glyrs_batch.propagate_grouped`, equal to `GlyrsPropagation`'s
        per-interval expansion to round-off); `_propagation` takes them from the cache
        (cleared by `_clear_expansions`)."""
        inp = self._propagation_inputs_many(list(ks), values)
        kk = list(inp)
        self._inputs_cache = inp
        if not kk:
            self._expansion_cache = {}
            return
        out = glyrs_batch.propagate_grouped(np.array([inp[k][3] for k in kk]), [inp[k][0] for k in kk],
                                            [inp[k][1] for k in kk], np.array([inp[k][4] for k in kk]),
                                            np.array([inp[k][5] for k in kk]), np.array([inp[k][6] for k in kk]),
                                            np.array([inp[k][2] for k in kk]), vertical="hold")
        self._expansion_cache = dict(zip(kk, out))

    def _clear_expansions(self) -> None:
        self._inputs_cache, self._expansion_cache = {}, {}

    def _propagation(self, k, values):
        """`GlyrsPropagation` of interval (k-1, k] expanded about ``values``, its gravity
        vectors and covariance; None without GL/YRS samples."""
        cached = self._inputs_cache.pop(k, None)
        inputs = cached if cached is not None else self._propagation_inputs_many([k], values).get(k)
        if inputs is None:
            return None
        f, gam, dt, V0, b_gl, d_yaw, g_gy, ge0, ge1 = inputs
        t0, t1 = self.b.t_nodes[k - 1], self.b.t_nodes[k]
        exp = self._expansion_cache.pop(k, None) if cached is not None else None
        if exp is None:
            prop = fgl.GlyrsPropagation(f, gam, dt, V0, b_gl, d_yaw, g_gy)
        else:
            prop = fgl.GlyrsPropagation.from_expansion(f, gam, dt, V0, b_gl, d_yaw, g_gy, exp[0], exp[1])
        gb = np.array([b_gl[0], b_gl[1], d_yaw])
        gs = self.cfg.glyrs
        n = f.shape[0] if self.opt.glyrs_noise == "white" else 1
        var_f = mvar.specific_force_cov_gy(gs.gl1_sigma_mps2, gs.gl2_sigma_mps2) / n
        cov = mvar.glyrs_velocity_cov_graph(V0, var_f, gs.yrs_sigma_radps**2 / n, t1 - t0,
                                            self.opt.vertical_sigma_mps**2)
        # eq (11)'s yaw rate at node k (the rear axle's lateral velocity there): the mean
        # of the interval's last two samples, the filter's (`vehnav.ekf.updates`); the
        # interval mean lags by dt/2, L_r x 0.05 rad/s = 8 cm/s on the lateral row
        # in a 1-s change of the turn rate (opt.wss_yaw_rate = "interval")
        gam_node = float(np.mean(gam)) if self.opt.wss_yaw_rate == "interval" else float(np.mean(gam[-2:]))
        return prop, ge0, ge1, cov, gam_node, float(gb[2])

    def _glyrs_factor(self, k, values):
        out = self._propagation(k, values)
        if out is None:
            return None, None
        prop, ge0, ge1, cov, gamma_mean, d_hat = out
        t0, t1 = self.b.t_nodes[k - 1], self.b.t_nodes[k]
        interval = fgl.GlyrsInterval(prop, ge0, ge1, self.lever_gy, self.gyro_at(t0), self.gyro_at(t1))
        spec = FactorSpec("glyrs", dict(X_i=K.X(k - 1), V_i=K.V(k - 1), X_j=K.X(k), V_j=K.V(k), G_i=K.G(k - 1),
                                        mount_key=K.M_BGY, interval=interval, cov_mps2=cov))
        return spec, (interval, cov, gamma_mean, d_hat)

    def _add_glyrs(self, k, values):
        spec, info = self._glyrs_factor(k, values)
        if spec is not None:
            f = spec.build()
            self.glyrs_index[k] = self.b._add(f)
            self.glyrs_info[k] = info
            self.specs[self.glyrs_index[k]] = (spec, f)

    def add_all(self, values) -> None:
        """Vehicle factors of every node about ``values`` (after a GNSS/INS solve)."""
        self._expand_all(range(1, len(self.b.t_nodes)), values)
        try:
            for k in range(len(self.b.t_nodes)):
                self.add(k, values)
        finally:
            self._clear_expansions()

    def _wss_factor(self, k, values):
        t = self.b.t_nodes[k]
        v = self._v_wss(t)
        if v is None:
            return None
        # mean of two rear wheels: strategy 5 with the interpolation's variance (as its filter),
        # the paper's strategies with eq (9)'s of two samples
        var_wss = self._var_wss(t) if self.adaptive else self.cfg.wheels.sigma_mps**2 / 2.0
        var_z = self.opt.vertical_sigma_mps**2
        if self.case == 1:
            V_WSS = mwss.wss_vector_case1(v)
            cov = mvar.wss_measurement_cov(1, var_wss, self.opt.nhc_sigma_mps**2)
        else:
            if k not in self.glyrs_info:
                return None
            interval, cov_gy, gamma_mean, d_hat = self.glyrs_info[k]
            # the noise model about the estimate (eqs (26)-(29)); the residual is a function of the variables
            V_gy = interval.prop.V_hat
            gamma_hat = gamma_mean - d_hat
            ang_bv, ang_gy = np.array(values.atVector(K.M_BV), float), values.atVector(K.M_BGY)
            hold = self._held_bv_heading()
            if hold is not None:
                ang_bv[2] = hold
            V_v = mwss.gy_velocity_in_v(V_gy, ang_bv, ang_gy)
            cov_v = mvar.gy_velocity_cov_in_v(cov_gy, ang_bv, ang_gy)
            if self.case == 2:
                n = max(self._gl_samples(self.b.t_nodes[k - 1], self.b.t_nodes[k])[0].shape[0], 1)
                n = n if self.opt.glyrs_noise == "white" else 1
                var_lat = cov_v[0, 0] + self.L_r**2 * self.cfg.glyrs.yrs_sigma_radps**2 / n
                cov = mvar.wss_measurement_cov(2, var_wss, var_z, var_lateral=var_lat)
            else:
                if abs(V_v[1]) < self.opt.min_speed_mps:
                    beta, var_beta = 0.0, 1.0      # eq (11) undefined: the filter's fallback
                else:
                    beta = float(mwss.rear_side_slip(V_v, gamma_hat, self.L_r))
                    var_beta = float(mvar.side_slip_variance_full(V_v, gamma_hat, self.L_r, cov_v,
                                                                  self.cfg.glyrs.yrs_sigma_radps**2))
                cov = mvar.wss_measurement_cov(3, var_wss, var_z, v_wss_mps=v, beta_r_rad=beta, var_beta=var_beta)
                # at standstill (v = 0) eq (29)'s lateral variance vanishes: floored at the
                # wheel-speed variance (the filter's is 0 there, a hard constraint)
                cov[0, 0] = max(cov[0, 0], var_wss)
            if v == 0.0:
                return self._zupt(k, values, cov)
            return FactorSpec("wss_gy", dict(
                pose_key=K.X(k), vel_key=K.V(k), scale_key=K.S, mount_key=K.M_BV, case=self.case, v_wss_mps=v,
                prev_pose_key=K.X(k - 1), prev_vel_key=K.V(k - 1), glyrs_bias_key=K.G(k - 1), mount_gy_key=K.M_BGY,
                interval=interval, gamma_mean_radps=gamma_mean, L_r_m=self.L_r, cov_V_WSS=cov, lever_b=self.lever_ra,
                gyro_radps=self.gyro_at(t), hold_bv_heading_rad=hold, slow_mps=self.opt.min_speed_mps))
        if v == 0.0:
            if self.adaptive:
                if not self._standstill_confirmed(k, values, cov):
                    self.rejections.refuse_standstill(t)          # a wheel lock: the moving car's rows
                    return self._slip_wss_factor(k, values, v)
                self.rejections.add(t, (False, False, False))
            return self._zupt(k, values, cov)
        if self.adaptive:
            return self._slip_wss_factor(k, values, v)
        return FactorSpec("wss", dict(pose_key=K.X(k), vel_key=K.V(k), scale_key=K.S, mount_key=K.M_BV, V_WSS=V_WSS,
                                      cov_V_WSS=cov, lever_b=self.lever_ra, gyro_radps=self.gyro_at(t),
                                      constraint_rows=(0, 2)))

    def _standstill_confirmed(self, k, values, cov) -> bool:
        """Strategy 5, both rear wheels at 0 at node k: a standstill only when the
        zero-velocity rows (`_zupt`'s residual about ``values``) pass the violation test
        (`vehnav.models.violation.standstill_holds`) -- against the prediction's covariance
        with the estimator's ``slip_gate`` (the incremental solver's, as the filter's
        ``H P H^T + R``), else (the batch, about its GNSS/INS solution) against the noise
        alone, as `regate_slip`. A wheel lock on a moving car fails it."""
        spec = self._zupt(k, values, np.ones(3))          # unit noise: the linearization is (J, -z)
        Ab = np.asarray(spec.build().linearize(values).augmentedJacobian())
        z, J = -Ab[:, -1], np.hstack([Ab[:, :-1], np.zeros((3, 7))])    # [X, V | S, M_BV, SLIP]
        var = np.diag(np.asarray(cov, float))
        if self.slip_gate is not None:
            return bool(np.all(self.slip_gate(k, z, J, var)))
        no_prediction = np.zeros((3, 1)), np.zeros((1, 1))          # J C J^T = 0: the noise alone
        return violation.standstill_holds(z, *no_prediction, var, self.opt.gate_sigma)

    def _zupt(self, k, values, cov):
        """Both rear wheels read 0: eq (24) as a zero-velocity update on ``X(k), V(k)``
        (`vehnav.factors.wss.zupt_factor`: no information on ``S`` or ``M_BV`` at rest)."""
        ang_bv = np.array(values.atVector(K.M_BV), float)
        return FactorSpec("zupt", dict(pose_key=K.X(k), vel_key=K.V(k), angles_bv_rad=ang_bv, cov_V_WSS=cov,
                                       lever_b=self.lever_ra, gyro_radps=self.gyro_at(self.b.t_nodes[k])))

    def _held_bv_heading(self):
        """Cases II and III: the b-v heading held at its prior mean ([wheels] ``mount_rad``),
        as the filter (`vehnav.ekf.updates.CASE2_HOLD_BV_HEADING`, ``CASE3_HOLD_BV_HEADING``),
        unless the options estimate it; None otherwise."""
        if (self.case == 2 and self.opt.case2_hold_bv_heading) or (self.case == 3 and self.opt.case3_hold_bv_heading):
            return float(self.cfg.wheels.mount_rad[2])
        return None

    def refresh_wss(self, values) -> None:
        """Re-expand the GL/YRS propagations and recompute the case II/III WSS
        measurements about ``values``; replace the factors in the graph."""
        self._expand_all(list(self.glyrs_index), values)
        try:
            for k, idx in self.glyrs_index.items():
                spec, info = self._glyrs_factor(k, values)
                f = spec.build()
                self.b.graph.replace(idx, f)
                self.glyrs_info[k] = info
                self.specs[idx] = (spec, f)
        finally:
            self._clear_expansions()
        if self.case == 1:
            return
        for k, idx in self.wss_index.items():
            spec = self._wss_factor(k, values)
            if spec is not None:
                f = spec.build()
                self.b.graph.replace(idx, f)
                self.specs[idx] = (spec, f)

    def block(self) -> VehicleBlock:
        """The vehicle factors now in the graph as one `vehnav.factors.vehicle_block.VehicleBlock`
        (vectorized linearization for the batch LM, `vehnav.graph.batch.optimize`'s
        ``blocks``), from the same `FactorSpec`s; build it again after `refresh_wss`."""
        return VehicleBlock([(idx, spec, f) for idx, (spec, f) in sorted(self.specs.items())])


__all__ = ["VehicleFactors", "VehicleOptions"]
