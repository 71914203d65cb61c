"""The filter loop over a drive: mechanization at 20 Hz (5 IMU samples per step at 100 Hz),
DD GNSS updates at each GNSS epoch outside the outage windows, GL/YRS then WSS updates
every ``glyrs_interval_s`` (1 s) for strategies 2-4, one `Solution` row per step.

The drive is read without truth (`read_drive(root, with_truth=False)`); the observations
inside ``drive.config.outages`` stay in the files and are dropped here.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from vehnav import frames
from vehnav.drive import Drive
from vehnav.ekf import state as S
from vehnav.ekf.dd_updates import DDProcessor
from vehnav.ekf.filter import ErrorStateEKF
from vehnav.ekf.constraint_updates import ConstraintUpdater, drop_unobserved, filled_config
from vehnav.ekf.init import initialize
from vehnav.ekf.loose_updates import LooseProcessor
from vehnav.ekf.adaptive import AdaptiveVehicleUpdater
from vehnav.ekf.updates import VehicleUpdater
from vehnav.gnss.frontend import GnssData, in_outage, load_gnss  # noqa: F401  (GnssData: callers' type)
from vehnav.gnss.loose import LooseData, coupling, load_loose
from vehnav.models import wss as W
from vehnav.options import Options
from vehnav.solution import SLIP_COLUMNS, Solution
from vehnav.strategies import is_constraint, label, speed_channels, uses_wheels, wheel_stream

log = logging.getLogger(__name__)


class _Recorder:
    def __init__(self, n, nb):
        self.t = np.empty(n)
        self.r = np.empty((n, 3))
        self.v = np.empty((n, 3))
        self.q = np.empty((n, 4))
        self.Rs = np.empty((n, 3, 3))
        self.Prr = np.empty((n, 3, 3))
        self.Pvv = np.empty((n, 3, 3))
        self.Pee = np.empty((n, 3, 3))
        self.cal = np.empty((n, nb - 9))
        self.cal_var = np.empty((n, nb - 9))
        self.fix = np.zeros(n)
        self.ratio = np.zeros(n)
        self.n_sat = np.zeros(n)
        self.gnss = np.zeros(n)
        self.beta = np.full(n, np.nan)
        self.k = 0

    def add(self, kf: ErrorStateEKF, fix, ratio, n_sat, gnss, beta):
        """One row; the covariance is the last propagated one (at most
        ``FilterOptions.cov_steps`` - 1 steps, 0.15 s, old)."""
        k = self.k
        e, nav, P = kf.est, kf.est.nav, kf.P
        self.t[k] = nav.t_s
        self.r[k] = nav.r_e
        self.v[k] = nav.v_e
        self.Rs[k] = nav.R_e_b
        self.Prr[k] = P[S.R_, S.R_]
        self.Pvv[k] = P[S.V_, S.V_]
        self.Pee[k] = P[S.EPS, S.EPS]
        vals = [e.acc_bias_mps2, e.gyro_bias_radps]
        if kf.nb >= S.N_VEHICLE:
            vals += [[e.wss_scale], e.bv_rad, [e.yrs_bias_radps], e.gl_bias_mps2, e.bgy_rad]
        if kf.nb == S.N_ADAPTIVE:
            vals += [e.slip_k]
        self.cal[k] = np.concatenate(vals)
        self.cal_var[k] = np.diag(P)[9:kf.nb]
        self.fix[k], self.ratio[k], self.n_sat[k], self.gnss[k], self.beta[k] = fix, ratio, n_sat, gnss, beta
        self.k += 1

    def solution(self, nb: int, label: str) -> Solution:
        n = self.k
        r = self.r[:n]
        llh = frames.ecef_to_llh(r)
        Ren = frames.R_e_n(llh[:, 0], llh[:, 1])
        def enu_sigma(P):
            C = np.einsum("nji,njk,nkl->nil", Ren, P[:n], Ren)
            return np.sqrt(np.clip(np.einsum("nii->ni", C), 0, None))
        sig_pos, sig_vel = enu_sigma(self.Prr), enu_sigma(self.Pvv)
        # attitude: pitch about b X, roll about b Y (rotate eps into b), azimuth about up
        Rs = self.Rs[:n]
        Cb = np.einsum("nji,njk,nkl->nil", Rs, self.Pee[:n], Rs)
        Cn = np.einsum("nji,njk,nkl->nil", Ren, self.Pee[:n], Ren)
        sig_rpa = np.sqrt(np.clip(np.column_stack([Cb[:, 1, 1], Cb[:, 0, 0], Cn[:, 2, 2]]), 0, None))
        names = ["acc_bias_x_mps2", "acc_bias_y_mps2", "acc_bias_z_mps2",
                 "gyro_bias_x_radps", "gyro_bias_y_radps", "gyro_bias_z_radps"]
        if nb >= S.N_VEHICLE:
            names += ["wss_scale", "bv_alpha_rad", "bv_beta_rad", "bv_gamma_rad", "yrs_bias_radps",
                      "gl1_bias_mps2", "gl2_bias_mps2", "bgy_alpha_rad", "bgy_beta_rad", "bgy_gamma_rad"]
        if nb == S.N_ADAPTIVE:
            names += SLIP_COLUMNS
        cal = {nm: self.cal[:n, i].copy() for i, nm in enumerate(names)}
        cal_sig = {nm: np.sqrt(np.clip(self.cal_var[:n, i], 0, None)) for i, nm in enumerate(names)}
        if "yrs_bias_radps" in cal:
            # the state is the paper's d_Yaw, the bias of its clockwise yaw rate; the column is
            # the bias of the drive's right-handed yaw_rate_radps (`vehnav.solution`), as the graph's
            cal["yrs_bias_radps"] = -cal["yrs_bias_radps"]
        status = {"fix": self.fix[:n].copy(), "ratio": self.ratio[:n].copy(), "n_sat": self.n_sat[:n].copy(),
                  "gnss_used": self.gnss[:n].copy()}
        if nb >= S.N_VEHICLE:
            status["beta_r_rad"] = np.nan_to_num(self.beta[:n], nan=0.0)
        return Solution(self.t[:n].copy(), r.copy(), self.v[:n].copy(), frames.quat_from_dcm(Rs),
                        sig_pos, sig_vel, sig_rpa, cal, cal_sig, status, label=label)


# DD updates that failed their gate, as a share of the epochs used, above which the drive's
# data contradict each other: 0 on clean simulated drives (paper seeds 1, 2 in S1/S2/S4,
# racetrack seed 12, stop-and-go seed 13, paper seed 11 200 s), 9 % with an antenna lever
# arm 2 m off
GATE_FAILURE_SHARE_WARN = 0.02


def _warn_if_inconsistent(n_failed: int, n_epochs: int) -> None:
    """A warning when more than `GATE_FAILURE_SHARE_WARN` of the DD updates failed their
    gate: a wrong lever arm, base position or time stamp that the input checks cannot see."""
    if n_epochs > 0 and n_failed >= 3 and n_failed > GATE_FAILURE_SHARE_WARN * n_epochs:
        log.warning("ekf: %d of %d GNSS epochs (%.0f %%) failed the DD innovation test (clean drives: none): "
                    "the data contradict each other -- check the lever arms, the base position, the time stamps "
                    "and the sigmas in drive.toml; the solution may be metres off",
                    n_failed, n_epochs, 100.0 * n_failed / n_epochs)


def _gnss_data(drive: Drive, opts: Options, gnss):
    """``(gnss data, loose)``: data given by the caller decide by their kind (a caller may hold
    DD epochs of a drive object without RINEX paths); else the drive's [estimator.gnss] coupling."""
    loose = isinstance(gnss, LooseData) if gnss is not None else coupling(drive, opts) == "loose"
    if gnss is None:
        gnss = load_loose(drive, opts) if loose else load_gnss(drive, opts)
    return gnss, loose


def _gnss_processor(kf: ErrorStateEKF, cfg, gnss, opts: Options, loose: bool):
    """The loose fixes' or the DD epochs' update (`process(ep, dt_s)`, counters)."""
    if loose:
        return LooseProcessor(kf, cfg.gnss.antenna_lever_b_m, opts.gnss.loose_gate_prob, opts.gnss.loose_gate_reset,
                              tracking_gap_s=opts.gnss.loose_tracking_gap_intervals / opts.node_rate_hz)
    return DDProcessor(kf, cfg.gnss.antenna_lever_b_m, gnss.base_r_e, use_doppler=opts.filter.use_doppler,
                       gate_prob=opts.filter.dd_gate_prob, ambiguity=opts.ambiguity)


def run_ekf(drive: Drive, strategy: int, gnss: GnssData | None = None, progress=None, t_end_s=None,
            options: Options | None = None, oracle_slip=None, nis_sink: list | None = None):
    """Run the paper's filter over a drive; returns ``(Solution, info)``.

    ``progress(fraction)`` is called about once per simulated minute; ``t_end_s`` stops early;
    ``options``: `vehnav.options.Options` (default: the drive's ``[estimator]``); ``gnss``:
    the drive's `vehnav.gnss.frontend.load_gnss` result if already loaded; ``oracle_slip``:
    strategy 5's benchmark-only true slip (`vehnav.ekf.adaptive.AdaptiveVehicleUpdater`);
    ``nis_sink``: loose GNSS only, a list that receives ``(t_gps_s, NIS / dof)`` of every
    position fix, gated or not (`vehnav.ins.gap_noise`).
    """
    cfg = drive.config
    opts = options or cfg.estimator
    spp_n, cov_steps = opts.filter.samples_per_step, opts.filter.cov_steps
    if drive.imu is None:
        raise ValueError("the EKF needs an IMU stream")
    constraint = is_constraint(strategy)
    if not constraint and strategy != 1 and (drive.wheels is None or drive.glyrs is None):
        raise ValueError(f"strategy {strategy} needs wheels and glyrs streams")
    internal = 2 if constraint else strategy       # constraint strategies: the 25-state layout
    cfg_run = filled_config(cfg) if constraint else cfg
    gnss, loose = _gnss_data(drive, opts, gnss)
    imu = drive.imu
    i0, est, P0, info = initialize(cfg_run, internal, imu, gnss.spp_t_s, gnss.spp_r_e, opts.alignment,
                                   getattr(gnss, "spp_v_e", None))
    kf = ErrorStateEKF(cfg_run, internal, est, P0, gradient_reuse_m=opts.filter.gradient_reuse_m)
    ddp = _gnss_processor(kf, cfg, gnss, opts, loose)
    if loose:
        info["loose_report"] = gnss.report
        ddp.nis_sink = nis_sink
    veh = None
    if strategy == 5:
        veh = AdaptiveVehicleUpdater(kf, cfg, opts.vehicle, cfg.outages, oracle_slip)
    elif strategy != 1 and not constraint:
        veh = VehicleUpdater(kf, cfg, strategy, opts.vehicle)
    con = ConstraintUpdater(kf, cfg_run, imu, wheel_stream(drive, strategy), opts.constraints,
                            speed_channels(strategy, opts.constraints.wheels)) if constraint else None
    t = imu.t_gps_s
    t_c0 = t[i0]
    h_all = np.empty_like(t)
    h_all[1:] = np.diff(t)
    h_all[0] = h_all[1]
    dth_all = imu.gyro_radps * h_all[:, None]     # IMU samples are interval means: increments
    dv_all = imu.acc_mps2 * h_all[:, None]
    n_steps = (t.size - 1 - i0) // spp_n
    if t_end_s is not None:
        n_steps = min(n_steps, int(np.searchsorted(t, t_end_s) - 1 - i0) // spp_n)
    rec = _Recorder(n_steps + 1, kf.nb)
    epochs = [ep for ep in gnss.epochs if ep.t_gps_s > t[i0]]
    n_out = sum(in_outage(ep.t_gps_s, cfg.outages) for ep in epochs)
    k_ep = 0
    dT_v = opts.glyrs_interval_s
    if veh is not None:
        veh.start_interval()
        wh = drive.wheels
        t_wheel_mid = wh.t_gps_s - 0.5 * np.median(np.diff(wh.t_gps_s))
        t_v0 = t[i0]
    fix, ratio, n_sat, gnss_used, beta = 0, 0.0, 0, 0, np.nan
    rec.add(kf, fix, ratio, n_sat, gnss_used, beta)
    wall0 = time.perf_counter()
    next_prog = 0
    for k in range(n_steps):
        s = slice(i0 + 1 + k * spp_n, i0 + 1 + (k + 1) * spp_n)
        kf.predict(dth_all[s], dv_all[s], h_all[s], propagate=(k + 1) % cov_steps == 0)
        kf.nav.t_s = t[s.stop - 1]
        t_now = kf.nav.t_s
        half = 0.5 * spp_n * h_all[s.stop - 1]
        gnss_used = 0
        while k_ep < len(epochs) and epochs[k_ep].t_gps_s <= t_now + half:
            ep = epochs[k_ep]
            k_ep += 1
            if in_outage(ep.t_gps_s, cfg.outages):
                fix, n_sat = 0, 0
                continue
            st = ddp.process(ep, dt_s=ep.t_gps_s - t_now)
            gnss_used = 1
            n_sat = st.get("n_dd", 0) + 1
            fix = 2 if st.get("fixed") else 1
            ratio = st.get("ratio", 0.0)
        if con is not None and t_now >= t_c0 + dT_v - 1e-6:
            con.update(t_now)
            t_c0 = t_now
        if veh is not None and t_now >= t_v0 + dT_v - 1e-6:
            beta = _vehicle_update(veh, drive, t_v0, t_now, t_wheel_mid, beta)
            t_v0 = t_now
        rec.add(kf, fix, ratio, n_sat, gnss_used, beta)
        if progress is not None and k >= next_prog:
            progress(k / max(n_steps, 1))
            next_prog += 1200
    wall = time.perf_counter() - wall0
    span = float(rec.t[rec.k - 1] - rec.t[0])
    if con is not None:
        info["constraint_updates"] = dict(con.counts)
    if loose:
        info.update(gnss_coupling="loose", rejected_velocity=ddp.rejected_velocity,
                    nis_per_dof={k: {"n": len(v), "mean": float(np.mean(v)) if v else float("nan"),
                                     "median": float(np.median(v)) if v else float("nan")}
                                 for k, v in ddp.nis.items()})
    info.update({"strategy": strategy, "wall_s": wall, "span_s": span,
                 "x_realtime": span / wall if wall > 0 else np.inf,
                 "gnss_epochs": len(epochs), "gnss_epochs_in_outages": n_out, "rejected": ddp.rejected,
                 "covariance_inflations": ddp.inflations})
    if isinstance(veh, AdaptiveVehicleUpdater):
        info["vehicle_rejections"] = veh.rejections.summary()
    if not loose:
        _warn_if_inconsistent(ddp.rejected, len(epochs) - n_out)
    if progress is not None:
        progress(1.0)
    sol = rec.solution(kf.nb, f"ekf-{label(strategy)}")
    return (drop_unobserved(sol, uses_wheels(strategy)) if constraint else sol), info


def _vehicle_update(veh: VehicleUpdater, drive: Drive, t_v0: float, t_now: float, t_wheel_mid, beta):
    """The GL/YRS update (eq (21)) over ``(t_v0, t_now]`` then the WSS update (eq (24)) at
    ``t_now``, and the next eq (16) interval started; returns the rear side slip of eq (11)
    (``beta`` unchanged when the interval has fewer than two GL/YRS samples)."""
    gl, wh = drive.glyrs, drive.wheels
    sel = slice(np.searchsorted(gl.t_gps_s, t_v0, side="right"), np.searchsorted(gl.t_gps_s, t_now, side="right"))
    if sel.stop - sel.start >= 2:
        veh.glyrs_update(gl.gl1_mps2[sel], gl.gl2_mps2[sel], gl.yaw_rate_radps[sel], t_now - t_v0)
        # wheel samples are averages over (t - dt, t] (the models' / simulator's
        # convention): they are values at mid-interval
        v_rl = np.interp(t_now, t_wheel_mid, wh.speed_mps[:, 2])
        v_rr = np.interp(t_now, t_wheel_mid, wh.speed_mps[:, 3])
        veh.wss_update(v_rl, v_rr, W.interpolation_variance_factor(t_now, t_wheel_mid))
        beta = veh.last.get("beta_r", np.nan)
    veh.start_interval()
    return beta
