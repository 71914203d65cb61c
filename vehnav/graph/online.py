"""Incremental (real-time) mode: the drive fed epoch by epoch, as if live.

``vehnav solve DRIVE --mode incremental --strategy N`` (`vehnav.api.solve`). The
factors and the builder are the batch mode's (`vehnav.graph.builder.GraphBuilder`); the
solver is `vehnav.graph.incremental.IncrementalSolver` (GTSAM's fixed-lag smoother over
iSAM2, QR). The same data as the filter's: the DD epochs of `vehnav.gnss.frontend.load_gnss`
(RINEX, cycle-slip arcs, full DD covariance), without the epochs inside the drive's
``[[outage]]`` windows, and the filter's causal initialisation (`vehnav.ekf.init`: static
alignment, or in-motion), so the first node is where and when the filter starts, with its
prior sigmas.

Per node ``k`` (1 Hz on the GNSS epochs, also inside outages, where it has IMU factors
only):

1. the IMU interval ``k-1 -> k`` is compensated about the current (filtered) estimate of
   node ``k-1`` (written into the builder's ``initial`` before `GraphBuilder.add_node`),
   and node ``k``'s initial value is that interval's prediction (strapdown from the
   estimate with the estimated bias);
2. the builder's new factors and values go to the smoother (a GNSS epoch: the DD phase and
   code factor and the DD Doppler factor, the filter's three updates); ambiguity keys of arcs still
   observed, and the drive-wide keys, are persistent (kept inside the window); an arc's
   key is released when the satellite starts a new arc (slip) or when it has not been
   observed for ``stale_s`` (as the filter drops stale ambiguity states);
3. ambiguity fixing as the filter does (`vehnav.ekf.dd_updates.DDProcessor.fix`): the
   epoch's float DD ambiguities ``a = D N`` (both frequencies) and their covariance from
   the smoother's joint marginal of the SD keys; skipped when every DD sigma is below
   ``AmbiguityOptions.fixed_sigma_cyc``; LAMBDA with the ratio test and partial fixing
   (`vehnav.gnss.lambda_ils.resolve`); the accepted combinations ``Zp^T D N = zp`` are
   held by one tight factor (sigma ``AmbiguityOptions.hold_sigma_cyc``, the filter's), added at once;
4. the newest node's estimate and marginal covariances are the output row (the
   *filtered* answer). Optionally (``smoothed=True``) each node's estimate as it leaves
   the window (fixed-lag smoothed by ``lag_s``) is returned too.

What the DD Doppler factor and the other choices bought in matching the filter is in
docs/options.md ([estimator.incremental], [estimator.batch] ``use_doppler``) and
docs/results.md.

Strategies 2-4: the builder's vehicle factors (`vehnav.graph.vehicle.VehicleFactors`: WSS
at the node, GL/YRS from the previous node), expanded about the IMU prediction of the
node and the current estimates of ``G(k-1)``, ``S``, ``M_bv``, ``M_bGY`` (drive-wide keys,
persistent in the window). The filtered rows carry the calibration as estimated at their
time, with sigmas: IMU biases, GL/YRS biases, and the drive-wide WSS scale and
misalignments (the batch's column names).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import gtsam
import numpy as np

from vehnav.factors import keys as K
from vehnav.gnss.loose import fix_status
from vehnav.models import violation
from vehnav.solution import SLIP_COLUMNS
from vehnav.graph.linearization_cache import (SELF_CACHING, anchored_linearization, cache_python_factors,
                                              copy_variable)
from vehnav.options import AmbiguityOptions, IncrementalOptions, Options

log = logging.getLogger(__name__)

ARC_ALIAS = 1 << 40        # arc id offset of a re-opened arc whose old key left the window


@dataclass
class OnlineResult:
    filtered: object                        # Solution: each row as available at its time
    smoothed: object | None                 # Solution: each node as it left the window
    info: dict = field(default_factory=dict)


def _imu_data_gtsam_only():
    from vehnav.factors.imu import ImuData

    class ImuDataGtsamOnly(ImuData):
        """`ImuData` whose intervals are GTSAM's plain preintegration (Coriolis from the
        start velocity, gravity at the predicted mid position), without the exact strapdown
        compensation: the same factor, cheaper to build."""

        def preintegrate(self, k, t_i, t_j, T_e_b_i, v_e_i, bias_hat, compensate: bool = False):
            return super().preintegrate(k, t_i, t_j, T_e_b_i, v_e_i, bias_hat, compensate=False)

    return ImuDataGtsamOnly


def _ImuDataGtsamOnly(*args, **kwargs):
    return _imu_data_gtsam_only()(*args, **kwargs)


class _Rows:
    """Filtered rows: per node the estimate and marginal covariances after its step."""

    def __init__(self, vehicle: bool = False, wide_cols=None):
        self.vehicle = vehicle               # strategies 2-5: G(k) and the drive-wide S, M_bv, M_bGY
        # the drive-wide keys and their columns ((key, names) pairs; constraint strategies: M_bv [, S];
        # strategy 5: and SLIP)
        self.wide_cols = tuple(_WIDE_COLUMNS if vehicle else ()) if wide_cols is None else tuple(wide_cols)
        self.last_joint = None               # (keys, joint marginal covariance) of the last row
        self.t, self.T, self.v, self.b = [], [], [], []
        self.P_pose, self.P_v, self.P_b = [], [], []
        self.g, self.P_g = [], []
        self.wide, self.wide_sigma = [], []  # per row: the drive-wide values / sigmas as estimated then
        self.fix, self.gnss, self.n_sat, self.ratio = [], [], [], []

    def solution(self, label):
        from vehnav.graph.output import solution_from_values

        vals = gtsam.Values()
        cov = {}
        for k in range(len(self.t)):
            vals.insert(K.X(k), self.T[k])
            vals.insert(K.V(k), self.v[k])
            vals.insert(K.B(k), self.b[k])
            cov[K.X(k)], cov[K.V(k)], cov[K.B(k)] = self.P_pose[k], self.P_v[k], self.P_b[k]
            if self.vehicle:
                vals.insert(K.G(k), self.g[k])
                cov[K.G(k)] = self.P_g[k]
        status = {"fix": np.asarray(self.fix, float), "gnss_used": np.asarray(self.gnss, float),
                  "n_sat": np.asarray(self.n_sat, float), "ratio": np.asarray(self.ratio, float)}
        sol = solution_from_values(self.t, vals, _StoredMarginals(cov), label=label, status=status)
        if not self.wide_cols:
            return sol
        # the drive-wide calibration as estimated at each row (batch: one value for the drive)
        cal, cal_s = dict(sol.calibration), dict(sol.calibration_sigma)
        for name in self.wide[0]:
            cal[name] = np.array([w[name] for w in self.wide])
            cal_s[name] = np.array([w[name] for w in self.wide_sigma])
        return dataclasses.replace(sol, calibration=cal, calibration_sigma=cal_s)


_WIDE_COLUMNS = ((K.S, ["wss_scale"]), (K.M_BV, [f"bv_{c}_rad" for c in ("alpha", "beta", "gamma")]),
                 (K.M_BGY, [f"bgy_{c}_rad" for c in ("alpha", "beta", "gamma")]))
_SLIP_COLUMNS = ((K.SLIP, list(SLIP_COLUMNS)),)


class _StoredMarginals:
    """The `vehnav.graph.batch.MarginalCovariances` interface over stored covariances."""

    def __init__(self, cov: dict):
        self._cov = cov

    def cov(self, key):
        return self._cov[key]

    def sigma(self, key):
        return np.sqrt(np.clip(np.diag(self._cov[key]), 0.0, None))


def _node_times(imu_t, t_start, epochs, t_end, step_s):
    """Node times: ``t_start`` (the filter's start), then a ``step_s`` grid on the GNSS
    epochs after it up to ``t_end``, snapped to IMU stamps (within 1 us)."""
    ep_t = np.array([ep.t_gps_s for ep in epochs])
    ep_t = ep_t[ep_t > t_start + 0.5 * step_s]
    if ep_t.size == 0:
        raise ValueError("no GNSS epoch after the initialisation")
    grid = ep_t[0] + step_s * np.arange(int(np.floor((t_end - ep_t[0]) / step_s + 1e-9)) + 1)
    idx = np.clip(np.searchsorted(imu_t, grid), 1, imu_t.size - 1)
    near = np.where(np.abs(imu_t[idx - 1] - grid) < np.abs(imu_t[idx] - grid), idx - 1, idx)
    ok = np.abs(imu_t[near] - grid) <= 1e-6
    if not np.all(ok):
        raise ValueError("GNSS epochs are not IMU sample stamps (node alignment)")
    return np.r_[t_start, imu_t[near]]


class _AmbiguityLife:
    """Which SD ambiguity keys are alive (persistent), released, and held."""

    def __init__(self, stale_s: float):
        self.stale_s = stale_s
        self.last_seen: dict[int, float] = {}    # alias arc -> last time observed
        self.arc_of_sat: dict[str, int] = {}
        self.alias: dict[int, int] = {}          # data arc id -> arc id used in the keys
        self.dead: set[int] = set()              # alias arcs whose keys were released
        self.held: set[int] = set()              # keys with DDs all below fixed_sigma_cyc

    def map_epoch(self, ep):
        """The epoch with arc ids mapped to live aliases (a released arc seen again gets a
        fresh id, since its key may have left the window)."""
        arcs = []
        for a in ep.arc:
            a = int(a)
            al = self.alias.get(a, a)
            while al in self.dead:
                al += ARC_ALIAS
            self.alias[a] = al
            arcs.append(al)
        return dataclasses.replace(ep, arc=np.asarray(arcs, dtype=np.int64))

    def observe(self, ep, t_s, freqs):
        """Record the epoch; returns (keys to keep, arc aliases to release)."""
        release = set()
        for sat, a in zip(ep.all_sats, ep.arc):
            a = int(a)
            old = self.arc_of_sat.get(str(sat))
            if old is not None and old != a:
                release.add(old)             # a slip opened a new arc: the old one has ended
            self.arc_of_sat[str(sat)] = a
            self.last_seen[a] = t_s
        for a, t in self.last_seen.items():
            if t_s - t > self.stale_s:
                release.add(a)
        keep = [K.N(int(a), f) for a in ep.arc for f in freqs]
        return keep, release

    def release(self, arcs, freqs):
        keys = []
        for a in arcs:
            self.last_seen.pop(a, None)
            self.dead.add(a)
            for f in freqs:
                keys.append(K.N(a, f))
                self.held.discard(K.N(a, f))
        return keys


def _fix_epoch(solver, ep, freqs, life: _AmbiguityLife, amb: AmbiguityOptions):
    """LAMBDA on the epoch's DD ambiguities from the smoother's joint marginal; returns
    ``(hold factor or None, status dict)``."""
    from vehnav.gnss.lambda_ils import resolve
    from vehnav.graph.ambiguity import integer_constraint_factor

    fs = [f for f in freqs if f in ep.dd_phase_m]
    keys = [K.N(int(a), f) for f in fs for a in ep.arc]
    m, n = ep.D.shape
    A = np.zeros((m * len(fs), n * len(fs)))
    for i in range(len(fs)):
        A[i * m:(i + 1) * m, i * n:(i + 1) * n] = ep.D
    if all(k in life.held for k in keys):
        return None, {"fixed": True, "ratio": np.nan}
    N_hat = np.array([solver.estimate_double(k) for k in keys])
    Q_N = solver.joint_marginal_covariance(keys)
    a_hat, Q = A @ N_hat, A @ Q_N @ A.T
    sig = np.sqrt(np.clip(np.diag(Q), 0.0, None))
    if np.all(sig < amb.fixed_sigma_cyc):
        life.held.update(keys)
        return None, {"fixed": True, "ratio": np.nan}
    res = resolve(a_hat, Q, ratio_threshold=amb.ratio_threshold, min_fixed=amb.min_fixed)
    if not res.fixed:
        return None, {"fixed": False, "ratio": float(res.ratio)}
    Zp = np.asarray(res.Zp, float)
    # Zp^T A N = zp on the SD keys: integer_constraint_factor takes the (keys x p) matrix
    f = integer_constraint_factor(keys, A.T @ Zp, np.asarray(res.zp, float), amb.hold_sigma_cyc)
    return f, {"fixed": res.n_fixed == a_hat.size, "ratio": float(res.ratio), "n_fixed": int(res.n_fixed)}


def run_incremental(drive, strategy: int = 1, progress=None, options: Options | IncrementalOptions | None = None,
                    gnss=None, node_timer: list | None = None) -> OnlineResult:
    """Feed ``drive`` (read without truth) node by node; see the module docstring.

    ``progress(fraction)`` is called about every 60 nodes; ``gnss``: the drive's
    `vehnav.gnss.frontend.load_gnss` result if already loaded; ``options``:
    `vehnav.options.Options` (default: the drive's ``[estimator]``), or only its
    `IncrementalOptions` over the drive's; ``node_timer``: a list that receives the
    wall-clock seconds of all the work of each node, or a pair of lists (wall-clock,
    process CPU seconds)."""
    opts = options if isinstance(options, Options) else dataclasses.replace(
        drive.config.estimator, incremental=options or drive.config.estimator.incremental)
    from vehnav.strategies import NAMES, is_constraint, label

    if strategy not in NAMES:
        raise ValueError(f"strategy must be 1..5, 'nhc', 'nhc+wheels' or 'nhc+speed', got {strategy!r}")
    if not is_constraint(strategy) and strategy > 1 and (drive.wheels is None or drive.glyrs is None):
        raise ValueError(f"strategy {strategy} needs wheels and glyrs streams")
    wall0 = time.perf_counter()
    run = _Feeder(drive, strategy, opts, gnss)
    t_loop, cpu_loop = time.perf_counter(), time.process_time()
    n_nodes = run.t_nodes.size
    for k, t in enumerate(run.t_nodes):
        t_node_start, cpu_node_start = time.perf_counter(), time.process_time()
        run.node(k, float(t))
        if node_timer is not None:
            if isinstance(node_timer, tuple):
                node_timer[0].append(time.perf_counter() - t_node_start)
                node_timer[1].append(time.process_time() - cpu_node_start)
            else:
                node_timer.append(time.perf_counter() - t_node_start)
        if progress is not None and k % 60 == 0:
            progress(k / max(n_nodes - 1, 1))
    run.finish_smoothed()
    if progress is not None:
        progress(1.0)
    wall = time.perf_counter() - wall0
    info = run.info(wall, time.perf_counter() - t_loop, time.process_time() - cpu_loop)
    filt = run.rows.solution(f"incremental-{label(strategy)}")
    sm = None if run.smooth_rows is None else run.smooth_rows.solution(f"incremental-smoothed-{label(strategy)}")
    return OnlineResult(filt, sm, info)


def _first_node_prior(R0, P0):
    """The filter's initial covariance as the first node's prior: per-axis pose sigmas
    (body-frame attitude, position), the velocity sigma, and the full 6x6 pose covariance.

    The filter's attitude covariance is not diagonal in the body frame when the vehicle
    stands tilted (bank, grade): a diagonal prior would wrongly let gravity observe the
    body-z "heading" (measured: heading sigma 12 -> 7 deg in 2 s, the filter's stays 12),
    so the first pose prior carries the full covariance."""
    from vehnav.ekf import state as ekf_state

    P_eps_b = R0.T @ P0[ekf_state.EPS, ekf_state.EPS] @ R0
    P_r_b = R0.T @ P0[ekf_state.R_, ekf_state.R_] @ R0
    sig_pose = tuple(np.sqrt(np.diag(P_eps_b))) + tuple(np.sqrt(np.diag(P_r_b)))
    pose_cov0 = np.zeros((6, 6))
    pose_cov0[:3, :3], pose_cov0[3:, 3:] = P_eps_b, P_r_b
    pose_cov0[:3, 3:] = R0.T @ P0[ekf_state.EPS, ekf_state.R_] @ R0
    pose_cov0[3:, :3] = pose_cov0[:3, 3:].T
    sig_v = float(np.sqrt(np.max(np.diag(P0[ekf_state.V_, ekf_state.V_]))))
    return sig_pose, sig_v, pose_cov0


class _Feeder:
    """One incremental run: the filter's start, the builder, the fixed-lag solver, the
    ambiguities' life and the output rows; `node` does one node's work (module docstring)."""

    def __init__(self, drive, strategy: int, opts: Options, gnss=None):
        from vehnav.ekf.init import initialize
        from vehnav.factors import imu as fimu
        from vehnav.gnss.frontend import in_outage, load_gnss
        from vehnav.graph.builder import BuildOptions, GraphBuilder
        from vehnav.graph.incremental import IncrementalParams, IncrementalSolver

        self.strategy, self.opt, self.amb = strategy, opts.incremental, opts.ambiguity
        opt, cfg = self.opt, drive.config
        from vehnav.gnss.loose import LooseData, coupling, load_loose

        self.loose = isinstance(gnss, LooseData) if gnss is not None else coupling(drive, opts) == "loose"
        if gnss is None:
            gnss = load_loose(drive, opts) if self.loose else load_gnss(drive, opts)
        self.loose_report = gnss.report if self.loose else None
        epochs = [ep for ep in gnss.epochs if not in_outage(ep.t_gps_s, cfg.outages)]
        imu_cls = fimu.ImuData if opt.compensate_imu else _ImuDataGtsamOnly
        imu = imu_cls(drive.imu.t_gps_s, drive.imu.gyro_radps, drive.imu.acc_mps2, cfg.imu)
        from vehnav.strategies import is_constraint

        constraint = is_constraint(strategy)
        paper = 1 if constraint else strategy         # the builder's and the alignment's strategy
        i0, est, P0, self.init_info = initialize(cfg, paper, drive.imu, gnss.spp_t_s, gnss.spp_r_e, opts.alignment, getattr(gnss, "spp_v_e", None))
        nav = est.nav
        self.step_s = 1.0 / opts.node_rate_hz
        t_end = min(imu.t[-1], max(ep.t_gps_s for ep in gnss.epochs))
        if self.loose:
            from vehnav.graph.loose import loose_node_times

            self.t_nodes = loose_node_times(imu.t, [ep.t_gps_s for ep in epochs], self.step_s, float(imu.t[i0]), t_end)
        else:
            self.t_nodes = _node_times(imu.t, float(imu.t[i0]), epochs, t_end, self.step_s)
        self.by_t = {round(ep.t_gps_s, 3): ep for ep in epochs}
        R0 = nav.R_e_b
        sig_pose, sig_v, self.pose_cov0 = _first_node_prior(R0, P0)
        bopt = BuildOptions(strategy=paper, first_pose_sigma=sig_pose, first_velocity_sigma_mps=sig_v,
                            ambiguity_pin_sigma_cyc=self.amb.pin_sigma_cyc, use_doppler=opt.use_doppler,
                            loose_gate_prob=opts.gnss.loose_gate_prob if self.loose else None)
        self.builder = GraphBuilder(cfg, imu, gnss.base_r_e, bopt)
        self.vehicle = None
        if constraint:
            from vehnav.graph.constraints import ConstraintFactors

            # added after the node's IMU prediction (its standstill test needs the predicted speed)
            self.builder.constraint_factors = ConstraintFactors(self.builder, drive, strategy, opts.constraints,
                                                                auto=False)
        if paper > 1:
            from vehnav.graph.vehicle import VehicleFactors

            # added after the node's IMU prediction (not by add_node, which would expand
            # them about the unpredicted initial value)
            self.vehicle = VehicleFactors(self.builder, drive, opts.vehicle)
            if strategy == 5:
                self.vehicle.slip_gate = self._slip_gate
        self.wide_keys = [K.S, K.M_BV, K.M_BGY] if paper > 1 else []
        wide_cols = _WIDE_COLUMNS if paper > 1 else ()
        if strategy == 5:
            self.wide_keys.append(K.SLIP)
            wide_cols = _WIDE_COLUMNS + _SLIP_COLUMNS
        if constraint:
            self.wide_keys = self.builder.constraint_factors.wide_keys()
            wide_cols = tuple(c for c in _WIDE_COLUMNS if c[0] in self.wide_keys)
        self.solver = IncrementalSolver(IncrementalParams(lag_s=opt.lag_s,
                                                          relinearize_threshold=opt.relinearize_threshold,
                                                          relinearize_skip=opt.relinearize_skip))
        self.life = _AmbiguityLife(self.amb.stale_s)
        self.freqs = bopt.freqs
        self.rows = _Rows(self.vehicle is not None, wide_cols)
        self.smooth_rows = _Rows(self.vehicle is not None, wide_cols) if opt.smoothed else None
        self.n_smoothed = 0
        self.n_fix_attempts = self.n_holds = self.n_extra = 0
        self.T_prev = gtsam.Pose3(gtsam.Rot3(R0), nav.r_e)
        self.v_prev = np.asarray(nav.v_e, float)
        self.b_prev = gtsam.imuBias.ConstantBias()
        self.g_prev = np.zeros(3)
        self.fix_status, self.ratio = 0, 0.0
        self.lag_nodes = int(round(opt.lag_s / self.step_s))
        self.update_s, self.update_cpu_s = [], []   # per node: all its smoother updates

    def _slip_gate(self, k: int, z, J, var_rows):
        """Strategy 5's violation test at node k (`vehnav.models.violation`, the filter's):
        ``z`` about node k's IMU prediction, the prediction's covariance that of node k-1's
        ``X, V`` (and the drive-wide ``S, M_BV, SLIP``) after its step, jointly (the 1-s
        IMU propagation in between, ~1e-4 m/s of velocity, is left out). Node 0: all rows."""
        if k == 0 or self.rows.last_joint is None:
            return np.ones(3, bool)
        keys, P = self.rows.last_joint
        dims = {K.X(k - 1): 6, K.V(k - 1): 3, K.B(k - 1): 6, K.G(k - 1): 3, K.S: 1, K.M_BV: 3, K.M_BGY: 3, K.SLIP: 3}
        start, idx = 0, {}
        for key in keys:
            idx[key] = np.arange(start, start + dims[key])
            start += dims[key]
        sel = np.concatenate([idx[key] for key in (K.X(k - 1), K.V(k - 1), K.S, K.M_BV, K.SLIP)])
        C = P[np.ix_(sel, sel)]
        return violation.rows_that_hold(z, J, C, var_rows, self.vehicle.opt.gate_sigma)

    # --- one node -----------------------------------------------------------------------
    def node(self, k: int, t: float) -> None:
        """Node ``k`` at ``t``: predict, add its factors, fix, iterate, record its row."""
        n_steps_before = len(self.solver.timing.seconds)
        ep = self.by_t.get(round(t, 3)) if k else None
        dd = ep is not None and not self.loose
        if dd:
            ep = self.life.map_epoch(ep)
        T_k, v_k = self._predict(k, t, ep)
        factors, values = self._new_factors(k, T_k, v_k)
        keep, release = [], set()
        if dd:
            keep, release = self.life.observe(ep, t, self.freqs)
        self.solver.step(t, factors, values, persistent_keys=keep + self.wide_keys)
        if release:
            self.solver.release(self.life.release(release, self.freqs))
        self._fix(t, ep)
        if k and ep is not None:
            self._iterate(k, t)
        self._record_row(k, t, ep)
        self.update_s.append(sum(self.solver.timing.seconds[n_steps_before:]))
        self.update_cpu_s.append(sum(self.solver.timing.cpu_seconds[n_steps_before:]))

    def _predict(self, k: int, t: float, ep):
        """The builder's node ``k``: the IMU interval compensated about the current estimate
        of node ``k-1``, and node ``k``'s initial value its prediction. Returns ``(T_k, v_k)``
        (None for the first node)."""
        from vehnav.factors import imu as fimu

        b, veh, solver = self.builder, self.vehicle, self.solver
        if k:
            b.initial.update(K.X(k - 1), self.T_prev)
            b.initial.update(K.V(k - 1), self.v_prev)
            b.initial.update(K.B(k - 1), self.b_prev)
            cf = b.constraint_factors
            if cf is not None:
                # the current drive-wide estimates and the mounting's sigma (the NHC gate's reference)
                for key in self.wide_keys:
                    b.initial.update(key, solver.estimate_double(key) if key == K.S else solver.estimate_vector(key))
                if self.rows.wide_sigma:
                    cf.gate_mount_sigma = np.array([self.rows.wide_sigma[-1][f"bv_{c}_rad"]
                                                    for c in ("alpha", "beta", "gamma")])
            if veh is not None:
                b.initial.update(K.G(k - 1), self.g_prev)
                for key in self.wide_keys:
                    if key == K.S:
                        b.initial.update(key, solver.estimate_double(key))
                    else:
                        b.initial.update(key, solver.estimate_vector(key))
        b.add_node(t, self.T_prev, self.v_prev, ep, bias=self.b_prev)
        T_k = v_k = None
        if k:
            T_k, v_k = fimu.predict(b.imu_intervals[-1], self.T_prev, self.v_prev, self.b_prev)
            b.initial.update(K.X(k), T_k)
            b.initial.update(K.V(k), v_k)
            if veh is not None:
                b.initial.update(K.G(k), self.g_prev)
        if veh is not None:
            veh.add(k, b.initial)
        if b.constraint_factors is not None:
            b.constraint_factors.add(k, b.initial)
        return T_k, v_k

    def _new_factors(self, k: int, T_k, v_k):
        """The builder's new factors (linearization cached) and values for the solver."""
        b, veh = self.builder, self.vehicle
        factors, values = b.new_factors()
        anchored = set()
        if k and self.opt.anchor_wide_keys and self.wide_keys:
            factors, anchored = self._anchored(factors)
        if self.opt.cache_linearization:
            n0 = b.graph.size() - factors.size()      # the new factors' graph indices
            own = set() if veh is None else {
                i for i in range(factors.size())
                if veh.specs.get(n0 + i, (None,))[0] is not None and veh.specs[n0 + i][0].kind in SELF_CACHING}
            factors = cache_python_factors(factors, own | anchored)       # anchored ones cache themselves
        if k == 0:
            factors = _with_full_first_pose_prior(factors, self.T_prev, self.pose_cov0)
        else:
            values.update(K.X(k), T_k)
            values.update(K.V(k), v_k)
            if veh is not None:
                values.update(K.G(k), self.g_prev)
        return factors, values

    def _anchored(self, factors):
        """``(factors, indices)``: each Python factor on a drive-wide key linearized at the
        wide keys' current estimates (the builder's initial values, `_predict`) by
        `vehnav.graph.linearization_cache.anchored_linearization`, and their indices: iSAM2
        has fixed the wide keys' own linearization point at the first marginalization."""
        anchor = gtsam.Values()
        for key in self.wide_keys:
            copy_variable(anchor, key, self.builder.initial)
        out, indices = gtsam.NonlinearFactorGraph(), set()
        wide = set(self.wide_keys)
        for i in range(factors.size()):
            f = factors.at(i)
            if isinstance(f, gtsam.CustomFactor) and wide.intersection(f.keys()):
                f = anchored_linearization(f, anchor)
                indices.add(i)
            out.add(f)
        return out, indices

    def _fix(self, t: float, ep) -> None:
        """Ambiguity fixing at a GNSS epoch (the filter's), the accepted combinations held."""
        if ep is None or self.loose:
            self.fix_status = 0 if ep is None else fix_status(ep)
            return
        self.n_fix_attempts += 1
        hold, st = _fix_epoch(self.solver, ep, self.freqs, self.life, self.amb)
        if hold is not None:
            g = gtsam.NonlinearFactorGraph()
            g.add(hold)
            self.solver.step(t, g, gtsam.Values(), keys_at_t=[])
            self.n_holds += 1
            if st["fixed"]:
                self.life.held.update(K.N(int(a), f) for f in self.freqs if f in ep.dd_phase_m for a in ep.arc)
        self.fix_status = 2 if st["fixed"] else 1
        self.ratio = st["ratio"] if np.isfinite(st["ratio"]) else self.ratio

    def _iterate(self, k: int, t: float) -> None:
        """iSAM2 takes one Gauss-Newton step per update: when GNSS returns after an outage the
        correction is metres and the step is not converged (measured: 38 cm left after a
        16 m correction); iterate, with no new factors, until it is."""
        opt, solver = self.opt, self.solver
        r_pred = np.asarray(self.builder.initial.atPose3(K.X(k)).translation())
        r_now = np.asarray(solver.estimate_pose3(K.X(k)).translation())
        for _ in range(opt.max_extra_iterations if np.linalg.norm(r_now - r_pred) > opt.iterate_above_m else 0):
            solver.step(t, gtsam.NonlinearFactorGraph(), gtsam.Values(), keys_at_t=[])
            self.n_extra += 1
            r_new = np.asarray(solver.estimate_pose3(K.X(k)).translation())
            if np.linalg.norm(r_new - r_now) < opt.iteration_tol_m:
                break
            r_now = r_new

    def _record_row(self, k: int, t: float, ep) -> None:
        """Node ``k``'s estimate and marginals as the filtered row (and the smoothed row of
        the node leaving the window)."""
        solver, rows = self.solver, self.rows
        self.T_prev = solver.estimate_pose3(K.X(k))
        self.v_prev = solver.estimate_vector(K.V(k))
        self.b_prev = solver.estimate_bias(K.B(k))
        if self.vehicle is not None:
            self.g_prev = solver.estimate_vector(K.G(k))
        rows.t.append(t)
        rows.T.append(self.T_prev)
        rows.v.append(self.v_prev)
        rows.b.append(self.b_prev)
        if self.vehicle is not None:
            rows.g.append(self.g_prev)
        _append_cov(rows, solver, k)
        rows.fix.append(self.fix_status)
        rows.gnss.append(1.0 if ep is not None else 0.0)
        rows.n_sat.append(0 if ep is None else ep.n_sat if self.loose else len(ep.all_sats))
        rows.ratio.append(self.ratio)
        if self.smooth_rows is not None and k - self.lag_nodes + 1 >= 0:
            j = k - self.lag_nodes + 1            # the oldest node still in the window
            _record(self.smooth_rows, solver, j, self.t_nodes[j], rows)
            self.n_smoothed = j + 1

    # --- the end ------------------------------------------------------------------------
    def finish_smoothed(self) -> None:
        """The smoothed rows of the nodes still in the window at the end."""
        if self.smooth_rows is not None:
            for j in range(self.n_smoothed, self.t_nodes.size):
                _record(self.smooth_rows, self.solver, j, self.t_nodes[j], self.rows)

    def info(self, wall: float, loop_s: float, loop_cpu_s: float) -> dict:
        """Counts, options and timing of the run."""
        opt, solver = self.opt, self.solver
        span = float(self.t_nodes[-1] - self.t_nodes[0])
        info = dict(self.init_info)
        info.update({"strategy": self.strategy, "nodes": int(self.t_nodes.size), "gnss_nodes": int(sum(self.rows.gnss)),
                     "lag_s": opt.lag_s, "relinearize_threshold": opt.relinearize_threshold,
                     "relinearize_skip": opt.relinearize_skip,
                     "fix_attempts": self.n_fix_attempts, "holds": self.n_holds, "extra_iterations": self.n_extra,
                     "wall_s": wall, "loop_s": loop_s, "loop_cpu_s": loop_cpu_s, "span_s": span,
                     "x_realtime": span / wall if wall > 0 else np.inf,
                     "step_s": list(solver.timing.seconds), "step_cpu_s": list(solver.timing.cpu_seconds),
                     "update_s": self.update_s, "update_cpu_s": self.update_cpu_s})
        info.update(solver.timing.percentiles_ms())
        if self.loose:
            info.update(gnss_coupling="loose", loose_report=self.loose_report)
        if self.vehicle is not None and self.vehicle.adaptive:
            info["vehicle_rejections"] = self.vehicle.rejections.summary()
        return info


def _with_full_first_pose_prior(factors, T0, cov):
    """``factors`` with the builder's diagonal prior on ``X(0)`` replaced by one with the
    full covariance ``cov`` (tangent ``(theta_b, t_b)``)."""
    out = gtsam.NonlinearFactorGraph()
    replaced = 0
    for i in range(factors.size()):
        f = factors.at(i)
        if isinstance(f, gtsam.PriorFactorPose3) and f.keys() == [K.X(0)]:
            replaced += 1
            continue
        out.add(f)
    if replaced != 1:
        raise RuntimeError(f"expected one prior on X(0) from the builder, found {replaced}")
    out.add(gtsam.PriorFactorPose3(K.X(0), T0, gtsam.noiseModel.Gaussian.Covariance(0.5 * (cov + cov.T))))
    return out


def _append_cov(rows: _Rows, solver, k):
    """Marginal covariances of node ``k``'s X, V, B (one joint query of the Bayes tree), and
    with vehicle sensors G(k) and the drive-wide S, M_bv, M_bGY (values and sigmas)."""
    keys = [K.X(k), K.V(k), K.B(k)]
    if rows.vehicle:
        keys += [K.G(k)]
    keys += [key for key, _ in rows.wide_cols]
    P = solver.joint_marginal_covariance(keys)
    rows.last_joint = (keys, P)
    rows.P_pose.append(P[:6, :6])
    rows.P_v.append(P[6:9, 6:9])
    rows.P_b.append(P[9:15, 9:15])
    if rows.vehicle:
        rows.P_g.append(P[15:18, 15:18])
    if rows.wide_cols:
        sig = np.sqrt(np.clip(np.diag(P)[18 if rows.vehicle else 15:], 0.0, None))
        val, sg, i = {}, {}, 0
        for key, names in rows.wide_cols:
            x = np.atleast_1d(solver.estimate_double(key) if key == K.S else solver.estimate_vector(key))
            for j, name in enumerate(names):
                val[name], sg[name] = float(x[j]), float(sig[i])
                i += 1
        rows.wide.append(val)
        rows.wide_sigma.append(sg)


def _record(rows: _Rows, solver, j, t, filtered: _Rows):
    """Node ``j``'s current (window) estimate into ``rows``."""
    rows.t.append(float(t))
    rows.T.append(solver.estimate_pose3(K.X(j)))
    rows.v.append(solver.estimate_vector(K.V(j)))
    rows.b.append(solver.estimate_bias(K.B(j)))
    if rows.vehicle:
        rows.g.append(solver.estimate_vector(K.G(j)))
    _append_cov(rows, solver, j)
    for name in ("fix", "gnss", "n_sat", "ratio"):
        getattr(rows, name).append(getattr(filtered, name)[j])
