"""Loosely coupled GNSS updates of the filter: a receiver's position (and velocity) fix.

Observation model (`vehnav.gnss.loose.LooseFix`: antenna position and velocity in e, with
covariances; the lever arm ``l`` = IMU -> antenna in b)::

    r_ant = r_e + R_e_b l + v_e dt                  (dt: fix time - filter time)
    v_ant = v_e + R_e_b (w_ib_b x l) - w_ie x (R_e_b l)

With the filter's computed-minus-true error state (`vehnav.ekf.state`), ``h(retract(x,
dx)) = h(x) + H dx``::

    H_pos = [-I, -I dt, [(R l) x], 0, 0]
    H_vel = [0, -I, [R (w x l) x] - [w_ie x][(R l) x], 0, R [l x]]    (r, v, eps, b_a, b_g)

Velocity without a vertical component (`LooseFix.velocity_rows`): the east and north rows
``P`` of the above, ``z = P v_fix - P v_ant``, ``H = P H_vel``.

Gate: the normalized innovation squared against ``chi2(loose_gate_prob, m)``, ``m`` its rows. A fix beyond
it while the filter is tracking (the previous fix accepted, at most
``[estimator.gnss] loose_tracking_gap_intervals / node_rate_hz``
ago) is a blunder: rejected and counted. Beyond it after a gap (an outage, a rejected fix
or ``loose_gate_reset`` in a row) the *filter* is taken to be inconsistent (constraints
violated in an outage leave its covariance too small), as the DD path does
(`vehnav.ekf.dd_updates.DDProcessor`): the base states' covariance is scaled by ``NIS / 3``
and the update made (counted as an inflation). Position and velocity are two updates.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.stats import chi2

from vehnav import frames
from vehnav.ekf import state as S
from vehnav.ekf.filter import ErrorStateEKF
from vehnav.gnss.loose import LooseFix, fix_status

log = logging.getLogger(__name__)
_W_IE = frames.earth_rate_e()
_OMEGA_SKEW = frames.skew(_W_IE)


def position_model(est: S.Estimate, lever_b, n_state: int, dt_s: float = 0.0):
    """Predicted antenna position in e [m] and its design ``H`` (3, n_state) (module docstring)."""
    nav = est.nav
    Rl = nav.R_e_b @ np.asarray(lever_b, float)
    H = np.zeros((3, n_state))
    H[:, S.R_] = -np.eye(3)
    H[:, S.V_] = -np.eye(3) * dt_s
    H[:, S.EPS] = frames.skew(Rl)
    return nav.r_e + Rl + nav.v_e * dt_s, H


def velocity_model(est: S.Estimate, lever_b, gyro_raw_radps, n_state: int, dt_s: float = 0.0, f_b_mps2=None):
    """Predicted antenna velocity in e [m/s] (the body rate: the raw gyro corrected by the
    estimated bias) and its design ``H`` (3, n_state) (module docstring); with ``f_b_mps2``
    (bias-corrected specific force) extrapolated by ``dt_s`` with ``R_e_b f_b + g`` (the
    design leaves this term out: second order)."""
    nav = est.nav
    l = np.asarray(lever_b, float)
    w_ib_b = np.asarray(gyro_raw_radps, float) - est.gyro_bias_radps
    Rl = nav.R_e_b @ l
    vl_i = nav.R_e_b @ np.cross(w_ib_b, l)
    H = np.zeros((3, n_state))
    H[:, S.V_] = -np.eye(3)
    H[:, S.EPS] = frames.skew(vl_i) - _OMEGA_SKEW @ frames.skew(Rl)
    H[:, S.BG] = nav.R_e_b @ frames.skew(l)
    v = nav.v_e + vl_i - np.cross(_W_IE, Rl)
    if f_b_mps2 is not None and dt_s:
        v = v + (nav.R_e_b @ np.asarray(f_b_mps2, float) + frames.normal_gravity_e(nav.r_e)) * dt_s
    return v, H


class LooseProcessor:
    """The filter's loose GNSS update, with `vehnav.ekf.dd_updates.DDProcessor`'s
    ``process(ep, dt_s)`` interface (status dict) and counters."""

    def __init__(self, kf: ErrorStateEKF, lever_b, gate_prob: float, gate_reset: int, tracking_gap_s: float = 2.5):
        self.kf = kf
        self.lever_b = np.asarray(lever_b, float)
        self.gate = {m: float(chi2.ppf(gate_prob, m)) for m in (2, 3)}   # by rows: 3, or a velocity's east/north
        self.gate_reset = int(gate_reset)
        self.tracking_gap_s = float(tracking_gap_s)
        self.rejected = 0            # position fixes rejected by the gate (blunders)
        self.rejected_velocity = 0
        self.inflations = 0          # gate failures taken as the filter's (covariance inflated)
        self._in_row = {"pos": 0, "vel": 0}
        self._last_ok = {"pos": -np.inf, "vel": -np.inf}
        self.nis = {"pos": [], "vel": []}   # NIS / dof of every fix, gated or not (`vehnav.ins.innovation_noise`)
        self.nis_sink = None         # a list: (t_gps_s, NIS / dof) of every position fix appended (`vehnav.ins.gap_noise`)

    def _update(self, z, H, R, kind: str, t_s: float) -> bool:
        """One gated update (module docstring); returns whether the measurement was used."""
        kf = self.kf
        PHt = kf.P @ H.T
        nis = float(z @ np.linalg.solve(H @ PHt + R, z))
        self.nis[kind].append(nis / z.size)
        if kind == "pos" and self.nis_sink is not None:
            self.nis_sink.append((t_s, nis / z.size))
        if nis > self.gate[z.size]:
            tracking = self._in_row[kind] < self.gate_reset and t_s - self._last_ok[kind] <= self.tracking_gap_s
            if tracking:
                self._in_row[kind] += 1
                return False
            self.inflations += 1
            log.info("loose GNSS at %.1f: NIS %.1f after a gap: filter covariance inflated", t_s, nis)
            a = np.sqrt(nis / z.size)
            nb = kf.nb
            kf.P[:nb, :] *= a
            kf.P[:, :nb] *= a
        kf.update(z, H, R)
        self._in_row[kind] = 0
        self._last_ok[kind] = t_s
        return True

    def process(self, ep: LooseFix, dt_s: float = 0.0) -> dict:
        """The epoch's position (then velocity) update ``dt_s`` after the filter's time."""
        kf = self.kf
        kf.propagate_covariance()
        pred, H = position_model(kf.est, self.lever_b, kf.n, dt_s)
        ok = self._update(ep.r_ant_e - pred, H, ep.cov_e_m2, "pos", ep.t_gps_s)
        if not ok:
            self.rejected += 1
        if ep.v_ant_e is not None:
            pred_v, Hv = velocity_model(kf.est, self.lever_b, kf.last_gyro_raw_radps, kf.n, dt_s, kf.last_f_b_mps2)
            P, z_v, R_v = ep.velocity_rows()          # 3 rows, or east and north only
            if not self._update(z_v - P @ pred_v, P @ Hv, R_v, "vel", ep.t_gps_s):
                self.rejected_velocity += 1
        return {"n_dd": max(ep.n_sat - 1, 0), "fixed": fix_status(ep) == 2 and ok, "ratio": 0.0, "used": ok}
