"""Builder: drive data + DD epochs + strategy -> factor graph and initial values.

Shared by batch (`vehnav.graph.batch`) and incremental mode: `GraphBuilder` adds one node
at a time (`add_node`), so an incremental solver can take the new factors of each epoch
(``GraphBuilder.new_factors()`` since the last call) and the batch solver the whole graph
(`GraphBuilder.add_nodes`: the same nodes, their IMU intervals preintegrated at once).
GNSS-only graphs (`vehnav.graph.batch_gnss`) use `add_position_node` and `add_gnss`: the
same DD factors and ambiguities on position nodes, no IMU.

Per node ``k`` at ``t_k`` (an IMU stamp; nodes at the estimator's node rate, aligned to
GNSS epochs):

* ``X(k)``, ``V(k)``, ``B(k)`` with the IMU factor from ``k-1`` (`vehnav.factors.imu`,
  compensated about the initial estimate) and the IMU-bias Gauss-Markov factor;
* the epoch's DD carrier phases and pseudoranges of all frequencies in one factor
  (`vehnav.factors.gnss_dd.dd_epoch_factor`, full DD covariance per block;
  ``bundle_epoch=False``: one factor per frequency and kind), with SD ambiguities per
  satellite arc and frequency; the bundled factors' `vehnav.factors.gnss_dd.DDEpochModel`
  kept in ``dd_models`` by graph index (the batch LM's vectorized DD block);
* the epoch's DD Dopplers of all frequencies in one factor on ``X(k), V(k)``
  (`vehnav.factors.doppler`; ``use_doppler=False``: none), as the filter's update;
* ``BuildOptions.estimate_iono``: the drive-wide residual ionosphere ``IONO`` (a prior from
  the [gnss] table) in every DD epoch factor, its coefficients from the node's initial
  antenna position (`GraphBuilder._iono_term`);
* strategies 2-4: ``G(k)`` with its Gauss-Markov factor, the drive-wide ``S``, ``M_BV``,
  ``M_BGY`` with their TOML priors, and the vehicle factors of
  `vehnav.graph.vehicle.VehicleFactors` (set ``vehicle_factors`` before adding nodes, or
  add them all later about a solution with ``VehicleFactors.add_all``).

Initial values come from data, never from truth: the caller passes the initial estimate
of each node (the KF's output, or IMU propagation between GNSS solutions). Ambiguities
start from ``(DD phase - DD code) / lambda`` relative to an arc whose value is known; the
SD ambiguities' common null space is pinned by one prior per connected set of arcs (a
new reference with no known arc in its epoch), and nothing else.

Priors: the drive-wide constants and first biases from the TOML (`vehnav.factors.priors`);
the first node's pose and velocity with the (weak) sigmas of `BuildOptions`, centred on
the initial estimate (data).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import gtsam
import numpy as np

from vehnav import frames
from vehnav.config import DriveConfig
from vehnav.factors import bias as fbias
from vehnav.factors import doppler as fdop
from vehnav.factors import gnss_dd as fdd
from vehnav.factors import imu as fimu
from vehnav.factors import priors as fpriors
from vehnav.factors import keys as K

log = logging.getLogger(__name__)


@dataclass
class BuildOptions:
    strategy: int = 1
    freqs: tuple = ("L1", "L2")
    use_code: bool = True
    # the epoch's DD Dopplers (all frequencies, one factor: `vehnav.factors.doppler`) on
    # X(k), V(k), as the filter's Doppler update (`vehnav.ekf.dd_updates`; the paper's
    # observables are DD Doppler, pseudorange and carrier phase)
    use_doppler: bool = True
    bundle_epoch: bool = True            # one factor per epoch for all DD phases and codes
    first_pose_sigma: tuple = (0.5, 0.5, 0.5, 10.0, 10.0, 10.0)   # rad (body), m
    first_velocity_sigma_mps: float = 1.0
    ambiguity_pin_sigma_cyc: float = 1e-2
    epoch_match_tol_s: float = 1e-4
    # estimate the residual ionosphere as the drive-wide ``IONO`` (`vehnav.models.ionosphere`;
    # bundled DD factors only), with a zero-mean prior whose sigmas are the [gnss] table's
    # iono_zenith_l1_m and iono_gradient_ppm (the magnitudes the DD covariance otherwise
    # carries as a bias); a table with both zero has no ionosphere to estimate
    estimate_iono: bool = False
    # loose GNSS fixes (`add_loose_fix`): the filter's gate probability, whose chi-square
    # threshold for the factor's rows is the Huber kernel's on the whitened error norm (None: Gaussian)
    loose_gate_prob: float | None = None
    # loose GNSS fixes with the IMU-GNSS time offset ``TAU`` estimated (`vehnav.factors.time_offset`):
    # its zero-mean prior sigma [s] (None: no offset variable, GTSAM's GPSFactorArm)
    loose_time_offset_sigma_s: float | None = None


@dataclass
class AmbiguityBook:
    """Which SD ambiguity keys exist, their first estimate, and the pinned ones."""

    value: dict = field(default_factory=dict)        # key -> float cycles
    pinned: list = field(default_factory=list)       # keys with a pinning prior
    arc_of_key: dict = field(default_factory=dict)   # key -> (arc id, freq)
    pin_of: dict = field(default_factory=dict)       # key -> the pinned key of its arc set

    def initialise(self, ep, freq: str) -> tuple[list[int], list[tuple[int, float]]]:
        """Keys of this epoch's satellites (order of ``ep.arc``), and new (key, value) pairs;
        adds a pin when none of the epoch's arcs is known yet."""
        keys = [K.N(int(a), freq) for a in ep.arc]
        for k, a in zip(keys, ep.arc):
            self.arc_of_key[k] = (int(a), freq)
        lam = ep.wavelength_m[freq]
        # N_ref - N_j = (DD phase_j - DD code_j) / lambda   (rows of D: +ref, -target)
        a_dd = (np.asarray(ep.dd_phase_m[freq]) - np.asarray(ep.dd_code_m[freq])) / lam
        D = np.asarray(ep.D)
        ref_col = int(np.flatnonzero(np.all(D > 0, axis=0))[0]) if np.any(np.all(D > 0, axis=0)) else 0
        tgt_col = [int(np.flatnonzero(D[i] < 0)[0]) for i in range(D.shape[0])]
        new: list[tuple[int, float]] = []
        ref_key = keys[ref_col]
        if ref_key not in self.value:
            known = [(i, keys[c]) for i, c in enumerate(tgt_col) if keys[c] in self.value]
            if known:
                i, kj = known[0]
                self.value[ref_key] = self.value[kj] + a_dd[i]
                self.pin_of[ref_key] = self.pin_of[kj]
            else:
                self.value[ref_key] = 0.0
                self.pinned.append(ref_key)
                self.pin_of[ref_key] = ref_key
            new.append((ref_key, self.value[ref_key]))
        for i, c in enumerate(tgt_col):
            kj = keys[c]
            if kj not in self.value:
                self.value[kj] = self.value[ref_key] - a_dd[i]
                self.pin_of[kj] = self.pin_of[ref_key]
                new.append((kj, self.value[kj]))
        return keys, new


class GraphBuilder:
    """Grows the graph node by node. ``imu``: a `vehnav.drive.ImuStream` (or arrays via
    `vehnav.factors.imu.ImuData`); ``base_e``: base antenna ECEF position [m]."""

    def __init__(self, cfg: DriveConfig, imu_data: fimu.ImuData, base_e, options: BuildOptions | None = None):
        self.cfg = cfg
        self.opt = options or BuildOptions()
        self.imu = imu_data
        self.base_e = np.asarray(base_e, dtype=float).reshape(3)
        has_gnss_cfg = cfg is not None and cfg.gnss is not None
        self.lever_ant_b = np.asarray(cfg.gnss.antenna_lever_b_m if has_gnss_cfg else (0.0, 0.0, 0.0), dtype=float)
        self.graph = gtsam.NonlinearFactorGraph()
        self.initial = gtsam.Values()
        self.t_nodes: list[float] = []
        self.imu_intervals: list[fimu.ImuInterval] = []
        self.imu_factor_index: list[int] = []
        self.amb = AmbiguityBook()
        self.epoch_of_node: dict[int, object] = {}
        # graph index -> (DDEpochModel, its CustomFactor): the batch LM's vectorized DD block
        self.dd_models: dict[int, tuple] = {}
        self.doppler_index: dict[int, int] = {}   # node -> graph index of its DD Doppler factor
        self._n_taken = 0
        self._new_values = gtsam.Values()
        self.vehicle_factors = None          # a vehnav.graph.vehicle.VehicleFactors (strategies 2-4)
        self.constraint_factors = None       # a vehnav.graph.constraints.ConstraintFactors ("nhc", ...)
        self._pending_intervals: dict[int, fimu.ImuInterval] = {}   # add_nodes' precomputed IMU intervals
        if self.opt.strategy not in (1, 2, 3, 4, 5):
            raise ValueError(f"strategy must be 1..5, got {self.opt.strategy}")
        self.iono_sigma = None                # prior sigmas of IONO, when estimated
        if self.opt.estimate_iono:
            if not self.opt.bundle_epoch:
                raise ValueError("estimate_iono needs bundle_epoch=True (the bundled DD epoch factors)")
            g = cfg.gnss if has_gnss_cfg else None
            if g is None:
                raise ValueError("estimate_iono needs the drive's [gnss] table (its iono_* magnitudes)")
            if g.iono_zenith_l1_m > 0 or g.iono_gradient_ppm > 0:
                # a zero magnitude holds its parameter at zero (1e-4 m / ppm: no zero sigma in GTSAM's
                # Diagonal noise model)
                self.iono_sigma = np.maximum([g.iono_zenith_l1_m, g.iono_gradient_ppm, g.iono_gradient_ppm], 1e-4)
                self._base_llh = frames.ecef_to_llh(self.base_e)

    @property
    def vehicle(self) -> bool:
        return self.opt.strategy >= 2

    def _add(self, f) -> int:
        self.graph.add(f)
        return self.graph.size() - 1

    def _insert(self, key, value) -> None:
        self.initial.insert(key, value)
        self._new_values.insert(key, value)

    def add_node(self, t_gps_s: float, T_e_b: gtsam.Pose3, v_e, dd_epoch=None,
                 bias: gtsam.imuBias.ConstantBias | None = None) -> int:
        """Node at ``t_gps_s`` with its initial estimate; ``dd_epoch`` (a
        `vehnav.gnss.dd.DDEpoch` at this time) or None (no GNSS: outage, masked)."""
        k = len(self.t_nodes)
        if k and not t_gps_s > self.t_nodes[-1]:
            raise ValueError("nodes must be added in time order")
        self.t_nodes.append(float(t_gps_s))
        bias = bias or gtsam.imuBias.ConstantBias()
        self._insert(K.X(k), T_e_b)
        self._insert(K.V(k), np.asarray(v_e, dtype=float))
        self._insert(K.B(k), bias)
        if self.vehicle:
            self._insert(K.G(k), np.zeros(3))
        if k == 0:
            self._first_node_priors(T_e_b, v_e)
        else:
            dt = self.t_nodes[k] - self.t_nodes[k - 1]
            iv = self._pending_intervals.pop(k - 1, None)
            if iv is None:
                iv = self.imu.preintegrate(k - 1, self.t_nodes[k - 1], self.t_nodes[k],
                                           self.initial.atPose3(K.X(k - 1)), self.initial.atVector(K.V(k - 1)),
                                           self.initial.atConstantBias(K.B(k - 1)))
            self.imu_intervals.append(iv)
            self.imu_factor_index.append(self._add(fimu.imu_factor(K.X(k - 1), K.V(k - 1), K.X(k), K.V(k),
                                                                   K.B(k - 1), iv)))
            self._add(fbias.imu_bias_factor(K.B(k - 1), K.B(k), self.cfg.imu, dt))
            if self.vehicle and self.cfg.glyrs is not None:
                self._add(fbias.glyrs_bias_factor(K.G(k - 1), K.G(k), self.cfg.glyrs, dt))
        if dd_epoch is not None and getattr(dd_epoch, "loose", False):
            self.add_loose_fix(k, dd_epoch, bias)         # a `vehnav.gnss.loose.LooseFix`
        elif dd_epoch is not None:
            if abs(dd_epoch.t_gps_s - t_gps_s) > self.opt.epoch_match_tol_s:
                raise ValueError(f"DD epoch at {dd_epoch.t_gps_s} given for node at {t_gps_s}")
            self.add_gnss(k, dd_epoch)
            if self.opt.use_doppler and dd_epoch.dd_doppler_hz:
                self._add_doppler(k, dd_epoch, bias)
        if self.vehicle_factors is not None:
            self.vehicle_factors.add(k, self.initial)
        if self.constraint_factors is not None and self.constraint_factors.auto:
            self.constraint_factors.add(k, self.initial)
        return k

    def _add_doppler(self, k: int, ep, bias) -> None:
        """The DD Doppler factor of epoch ``ep`` on ``X(k), V(k)``; the body rate of the
        antenna lever arm's velocity is the IMU sample ending at the node (the filter's
        last gyro sample at the epoch) minus ``bias``'s gyro part."""
        i = int(np.clip(np.searchsorted(self.imu.t, self.t_nodes[k] - 1e-7), 0, self.imu.t.size - 1))
        w_ib_b = np.asarray(self.imu.gyro[i], float) - np.asarray(bias.gyroscope(), float)
        f = fdop.doppler_factor_from_epoch(ep, self.opt.freqs, K.X(k), K.V(k), self.base_e, self.lever_ant_b, w_ib_b)
        if f is not None:
            self.doppler_index[k] = self._add(f)

    def add_loose_fix(self, k: int, fix, bias) -> None:
        """A loose GNSS fix (`vehnav.gnss.loose.LooseFix`) at node ``k``: GTSAM's
        ``GPSFactorArm`` and, when the fix has a velocity, the lever-arm velocity factor
        (`vehnav.factors.gnss_fix`), both with the Huber kernel at ``BuildOptions.loose_gate_prob`` for their rows."""
        from vehnav.factors import gnss_fix as fgf

        if abs(fix.t_gps_s - self.t_nodes[k]) > self.opt.epoch_match_tol_s:
            raise ValueError(f"loose fix at {fix.t_gps_s} given for node at {self.t_nodes[k]}")
        self.epoch_of_node[k] = fix
        p = self.opt.loose_gate_prob
        hk = None if p is None else fgf.huber_k(p, 3)
        tau = self.opt.loose_time_offset_sigma_s is not None
        if tau and not self.initial.exists(K.TAU):
            self._insert(K.TAU, np.zeros(1))
            self._add(gtsam.PriorFactorVector(K.TAU, np.zeros(1), gtsam.noiseModel.Isotropic.Sigma(
                1, self.opt.loose_time_offset_sigma_s)))
        if tau:
            from vehnav.factors import time_offset as fto

            self._add(fto.position_fix_offset_factor(K.X(k), K.V(k), K.TAU, fix.r_ant_e, fix.cov_e_m2,
                                                     self.lever_ant_b, hk))
        else:
            self._add(fgf.position_fix_factor(K.X(k), fix.r_ant_e, fix.cov_e_m2, self.lever_ant_b, hk))
        if fix.v_ant_e is not None:
            hk_v = None if p is None else fgf.huber_k(p, 3 if fix.vel_rows_e is None else fix.vel_rows_e.shape[0])
            i = int(np.clip(np.searchsorted(self.imu.t, self.t_nodes[k] - 1e-7), 0, self.imu.t.size - 1))
            b = bias or gtsam.imuBias.ConstantBias()
            w_ib_b = np.asarray(self.imu.gyro[i], float) - np.asarray(b.gyroscope())
            if tau:
                f_ib_b = np.asarray(self.imu.acc[i], float) - np.asarray(b.accelerometer())
                self._add(fto.velocity_fix_offset_factor(K.X(k), K.V(k), K.TAU, fix.v_ant_e, fix.cov_v_e_m2,
                                                         self.lever_ant_b, w_ib_b, f_ib_b,
                                                         frames.normal_gravity_e(fix.r_ant_e), hk_v, fix.vel_rows_e))
            else:
                self._add(fgf.velocity_fix_factor(K.X(k), K.V(k), fix.v_ant_e, fix.cov_v_e_m2, self.lever_ant_b,
                                                  w_ib_b, hk_v, fix.vel_rows_e))

    def add_nodes(self, t_gps_s, T_e_b, v_e, dd_epochs) -> None:
        """`add_node` for a whole sequence (batch): the same graph, with the IMU
        intervals between the given estimates preintegrated at once
        (`vehnav.factors.imu.ImuData.preintegrate_many`). Biases start at zero."""
        t = [float(x) for x in t_gps_s]
        n0 = len(self.t_nodes)
        if len(t) > 1:
            ks = list(range(n0, n0 + len(t) - 1))
            zero = gtsam.imuBias.ConstantBias()
            ivs = self.imu.preintegrate_many(ks, t[:-1], t[1:], list(T_e_b[:-1]), list(v_e[:-1]),
                                             [zero] * len(ks))
            self._pending_intervals.update({iv.k: iv for iv in ivs})
        for k in range(len(t)):
            self.add_node(t[k], T_e_b[k], v_e[k], dd_epochs[k])
        self._pending_intervals.clear()

    def _first_node_priors(self, T_e_b, v_e) -> None:
        o = self.opt
        self._add(gtsam.PriorFactorPose3(K.X(0), T_e_b, gtsam.noiseModel.Diagonal.Sigmas(np.asarray(o.first_pose_sigma))))
        self._add(gtsam.PriorFactorVector(K.V(0), np.asarray(v_e, dtype=float),
                                          gtsam.noiseModel.Isotropic.Sigma(3, o.first_velocity_sigma_mps)))
        facs, init = fpriors.calibration_priors(self.cfg, K, 0, wheels=self.vehicle, glyrs=self.vehicle,
                                                slip=self.opt.strategy == 5)
        for f in facs:
            self._add(f)
        for key in init.keys():
            if not self.initial.exists(key):
                self._insert(key, init.atDouble(key) if key == K.S else init.atVector(key))

    def add_position_node(self, t_gps_s: float, r_e, dd_epoch=None) -> int:
        """GNSS-only node (no IMU: ``imu_data`` may be None, ``cfg`` too): the antenna
        position ``X(k)`` as a `Pose3` whose rotation is held at identity by a prior (with
        no lever arm the DD factors do not see it) and whose translation the prior leaves
        free (sigma 1e8 m: information 1e-16 / m^2). One node per epoch is the kinematic
        (per-epoch) position; a static drive adds one node and every epoch to it
        (`add_gnss`)."""
        k = len(self.t_nodes)
        if k and not t_gps_s > self.t_nodes[-1]:
            raise ValueError("nodes must be added in time order")
        self.t_nodes.append(float(t_gps_s))
        T = gtsam.Pose3(gtsam.Rot3(), np.asarray(r_e, dtype=float))
        self._insert(K.X(k), T)
        self._add(gtsam.PriorFactorPose3(K.X(k), T, gtsam.noiseModel.Diagonal.Sigmas(
            np.array([1e-6, 1e-6, 1e-6, 1e8, 1e8, 1e8]))))
        if dd_epoch is not None:
            self.add_gnss(k, dd_epoch)
        return k

    def add_gnss(self, k: int, ep) -> None:
        """The DD factor(s) of epoch ``ep`` on node ``k``'s pose (with new SD ambiguities
        and pins as needed). `add_node` calls it; a static GNSS-only graph calls it for
        every epoch on one node."""
        self.epoch_of_node[k] = ep
        keys_of = {}
        for freq in self.opt.freqs:
            if freq not in ep.dd_phase_m:
                continue
            keys, new = self.amb.initialise(ep, freq)
            keys_of[freq] = keys
            for key, val in new:
                self._insert(key, float(val))
                if key in self.amb.pinned:
                    self._add(gtsam.PriorFactorDouble(key, float(val),
                                                      gtsam.noiseModel.Isotropic.Sigma(1, self.opt.ambiguity_pin_sigma_cyc)))
        if not keys_of:
            return
        if self.opt.bundle_epoch:
            model = fdd.epoch_model_from_epoch(ep, K.X(k), keys_of, self.base_e, self.lever_ant_b, tuple(keys_of),
                                               self.opt.use_code, self._iono_term(k, ep))
            f = model.factor()
            self.dd_models[self._add(f)] = (model, f)
            return
        for freq, keys in keys_of.items():
            self._add(fdd.dd_phase_factor(K.X(k), keys, ep.r_sat_rover_e_tx, ep.r_sat_base_e_tx, self.base_e,
                                          ep.dd_phase_m[freq], ep.cov_phase_m2[freq], ep.wavelength_m[freq],
                                          self.lever_ant_b, ep.D))
            if self.opt.use_code:
                self._add(fdd.dd_code_factor(K.X(k), ep.r_sat_rover_e_tx, ep.r_sat_base_e_tx, self.base_e,
                                             ep.dd_code_m[freq], ep.cov_code_m2[freq], self.lever_ant_b, ep.D))

    def _iono_term(self, k: int, ep):
        """``(IONO, A)`` for `fdd.DDEpochModel` (None when not estimated); on first use,
        ``IONO`` with its prior. ``A`` (`vehnav.models.ionosphere.sd_coefficients`) is taken
        at the node's initial antenna position and the epoch's elevations, and kept: a 10-m
        error in that position changes the gradient term by 1e-6 x 10 m x g (10 um at 1 ppm)."""
        if self.iono_sigma is None:
            return None
        from vehnav import frames
        from vehnav.models.ionosphere import sd_coefficients

        if not self.initial.exists(K.IONO):
            self._insert(K.IONO, np.zeros(3))
            self._add(gtsam.PriorFactorVector(K.IONO, np.zeros(3), gtsam.noiseModel.Diagonal.Sigmas(self.iono_sigma)))
        T = self.initial.atPose3(K.X(k))
        r_ant_e = T.translation() + T.rotation().matrix() @ self.lever_ant_b
        enu = frames.ecef_to_enu(r_ant_e, self._base_llh)
        return K.IONO, sd_coefficients(ep.elev_rover_rad, ep.elev_base_rad, np.ravel(enu))

    def new_factors(self) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
        """Factors and values added since the last call (for incremental solvers)."""
        g = gtsam.NonlinearFactorGraph()
        for i in range(self._n_taken, self.graph.size()):
            g.add(self.graph.at(i))
        self._n_taken = self.graph.size()
        vals, self._new_values = self._new_values, gtsam.Values()
        return g, vals

    def recompensate_imu(self, values: gtsam.Values) -> None:
        """Rebuild the IMU compensation (and the estimate-dependent WSS measurements of
        strategies 3/4) about ``values`` (after a solve), in place."""
        if self.vehicle_factors is not None:
            self.vehicle_factors.refresh_wss(values)
        ks = list(range(len(self.imu_factor_index)))
        if not ks:
            return
        ivs = self.imu.preintegrate_many(ks, self.t_nodes[:-1], self.t_nodes[1:],
                                         [values.atPose3(K.X(k)) for k in ks], [values.atVector(K.V(k)) for k in ks],
                                         [values.atConstantBias(K.B(k)) for k in ks])
        for k, (idx, iv) in enumerate(zip(self.imu_factor_index, ivs)):
            self.imu_intervals[k] = iv
            self.graph.replace(idx, fimu.imu_factor(K.X(k), K.V(k), K.X(k + 1), K.V(k + 1), K.B(k), iv))
