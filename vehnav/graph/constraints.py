"""The constraint strategies in the factor graph (`vehnav.strategies`; the filter's twin is
`vehnav.ekf.constraint_updates`).

`ConstraintFactors` is attached to a `vehnav.graph.builder.GraphBuilder` (its
``constraint_factors``) whose own strategy is 1 (GPS/INS); `GraphBuilder.add_node` calls
`ConstraintFactors.add` for every node. At the first node the drive-wide ``M_BV`` (and with
wheels ``S``) get their priors from `vehnav.config.vehicle_body` ([wheels] or [vehicle]).
Per node, with the IMU window ending at the node:

* a standstill (`vehnav.models.constraints.is_static`, and the wheels when used) that the
  node's initial velocity confirms (below ``zupt_confirm_mps``; the incremental solver adds
  the factors after the node's IMU prediction, ``auto=False``: the filter's gate against its
  prediction has no twin in a graph): `vehnav.factors.constraints.zupt_factor` (Huber
  beyond ``gate_prob``) and `zaru_factor`;
* otherwise `nhc_factor`: lateral and vertical rows, and with wheels the speed row, unless
  its chi-square at the node's initial (predicted) values exceeds the filter's gate
  (``gate_prob``; with the constraint sigmas alone, as the prediction's covariance is not
  at hand: the mounting's sigma (`gate_mount_sigma`: the prior's, a filter's or the solver's
  current one) and the WSS scale's prior sigma times the speed added): a violated
  constraint (side slip in a hard launch) is left out and counted.
"""

from __future__ import annotations

import math

import gtsam
import numpy as np

from vehnav.config import vehicle_body
from vehnav.factors import constraints as fc
from vehnav.factors import keys as K
from vehnav.factors import priors as fpriors
from vehnav.models import constraints as C
from vehnav.options import ConstraintOptions
from vehnav.strategies import speed_channels, wheel_stream


class ConstraintFactors:
    """Adds the constraint factors of one strategy to a builder, node by node."""

    def __init__(self, builder, drive, strategy: str, options: ConstraintOptions | None = None, auto: bool = True):
        from vehnav.factors.gnss_fix import huber_k

        self.b, self.drive = builder, drive
        self.auto = auto        # added by GraphBuilder.add_node (else the caller calls `add`)
        self.opt = options or ConstraintOptions()
        self.wheels = wheel_stream(drive, strategy)
        mount, msig, lever = vehicle_body(drive.config)
        self.mount, self.mount_sigma, self.lever_b = np.asarray(mount), np.asarray(msig), np.asarray(lever)
        self.k_zupt = huber_k(self.opt.gate_prob)
        cfg = drive.config
        self.sig_speed = (cfg.wheels.sigma_mps / math.sqrt(speed_channels(strategy, self.opt.wheels))
                          if self.wheels else 0.0)
        if self.wheels is not None:
            self._t_wheel_mid = self.wheels.t_gps_s - 0.5 * np.median(np.diff(self.wheels.t_gps_s))
        # initial values of M_BV and S (the priors, or a filter's estimates: `set_initial`)
        self.initial_mount = self.mount.copy()
        self.gate_mount_sigma = self.mount_sigma.copy()   # the mounting's uncertainty in the gate
        self.initial_scale = float(cfg.wheels.scale_prior) if self.wheels is not None else 1.0
        self.counts = {"nhc": 0, "zupt": 0, "static_not_confirmed": 0, "rejected": 0}
        from scipy.stats import chi2

        self.gate = {m: float(chi2.ppf(self.opt.gate_prob, m)) for m in (2, 3)}

    def _first(self, initial: gtsam.Values) -> None:
        b = self.b
        b._add(fpriors.mount_prior(K.M_BV, self.mount, self.mount_sigma))
        b._insert(K.M_BV, self.initial_mount.astype(float))
        if self.wheels is not None:
            b._add(fpriors.wss_scale_prior(K.S, self.drive.config.wheels))
            b._insert(K.S, float(self.initial_scale))

    def add(self, k: int, initial: gtsam.Values) -> None:
        """The factors of node ``k`` (module docstring)."""
        if k == 0:
            self._first(initial)
        o, b, imu = self.opt, self.b, self.drive.imu
        t_k = b.t_nodes[k]
        t = imu.t_gps_s
        static, sel, gyro, T_s = C.static_window(t_k, imu, self.wheels, o)
        if static and np.linalg.norm(initial.atVector(K.V(k))) < o.zupt_confirm_mps:
            sig_w = max(o.zaru_sigma_floor_radps, self.drive.config.imu.gyro_arw_rad_per_sqrt_s / math.sqrt(T_s))
            b._add(fc.zupt_factor(K.V(k), o.zupt_sigma_mps, self.k_zupt))
            b._add(fc.zaru_factor(K.B(k), gyro.mean(axis=0), initial.atPose3(K.X(k)).rotation().matrix(), sig_w))
            self.counts["zupt"] += 1
            return
        self.counts["static_not_confirmed"] += int(static)
        i = int(np.clip(np.searchsorted(t, t_k - 1e-7), 0, t.size - 1))
        v_fwd, sig = None, [o.nhc_sigma_mps, o.nhc_sigma_mps]
        if self.wheels is not None:
            sp = np.array([np.interp(t_k, self._t_wheel_mid, self.wheels.speed_mps[:, j]) for j in range(4)])
            v_fwd = C.wheel_speed(sp, o.wheels)
            sig = [o.nhc_sigma_mps, self.sig_speed, o.nhc_sigma_mps]
        f = fc.nhc_factor(K.X(k), K.V(k), K.B(k), K.M_BV, K.S if self.wheels is not None else None,
                          imu.gyro_radps[i], self.lever_b, v_fwd, sig)
        # the filter's gate, against the node's initial (predicted) values and the constraint
        # sigma alone: a violated constraint (side slip in a hard launch or turn) is left out
        w = f.whitenedError(initial)
        # the mounting's and (speed row) the scale's prior uncertainty times the speed
        speed = float(np.linalg.norm(initial.atVector(K.V(k))))
        w[0] *= o.nhc_sigma_mps / math.hypot(o.nhc_sigma_mps, self.gate_mount_sigma[2] * speed)
        w[-1] *= o.nhc_sigma_mps / math.hypot(o.nhc_sigma_mps, self.gate_mount_sigma[0] * speed)
        if v_fwd is not None:
            s_y = self.sig_speed
            w[1] *= s_y / math.hypot(s_y, self.drive.config.wheels.scale_sigma * v_fwd)
        if float(w @ w) > self.gate[w.size]:
            self.counts["rejected"] += 1
            return
        b._add(f)
        self.counts["nhc"] += 1

    def set_initial(self, sol) -> None:
        """Start ``M_BV`` (and ``S``) from a filter solution's last estimates (the priors stay)."""
        cal, cal_s = sol.calibration, sol.calibration_sigma
        if "bv_alpha_rad" in cal:
            self.initial_mount = np.array([cal[f"bv_{c}_rad"][-1] for c in ("alpha", "beta", "gamma")])
            self.gate_mount_sigma = np.array([cal_s[f"bv_{c}_rad"][-1] for c in ("alpha", "beta", "gamma")])
        if self.wheels is not None and "wss_scale" in cal:
            self.initial_scale = float(cal["wss_scale"][-1])

    def wide_keys(self) -> list:
        """The drive-wide keys (persistent in a fixed-lag window)."""
        return [K.M_BV] + ([K.S] if self.wheels is not None else [])
