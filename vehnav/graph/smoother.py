"""The batch smoother on a drive: `solve_batch(drive, strategy, options) -> (Solution, info)`.

Pipeline (data only; ``truth.csv`` is not read): the GNSS front end
(`vehnav.gnss.frontend.load_gnss`: RINEX, cycle-slip arcs, SPP, DD epochs with the
smoother's averaging window; epochs and fixes inside the drive's ``[[outage]]`` windows
dropped) -> node times on the GNSS epochs -> initial values (`vehnav.graph.initial`) ->
graph (`vehnav.graph.builder`) -> Levenberg-Marquardt (`vehnav.graph.batch.optimize`) ->
for strategies 2-4 the vehicle factors about the GNSS/INS solution and a second solve ->
IMU recompensation -> LAMBDA fixing and the fixed re-solve (`vehnav.graph.ambiguity`) ->
marginals -> `vehnav.solution.Solution`.

Status column ``fix``: 0 no GNSS, 1 float, 2 fixed. With ``BatchOptions.estimate_iono``
the residual ionosphere is estimated as three drive-wide parameters
(`vehnav.models.ionosphere`; not the paper's), returned in ``info["iono"]`` with sigmas.
Every choice is a `vehnav.options.Options` field (``[estimator.batch]``).
"""

from __future__ import annotations

import logging
import time

import numpy as np

from vehnav.gnss.frontend import load_gnss, without_outages
from vehnav.options import Options

log = logging.getLogger(__name__)


def prepare(drive, options: Options | None = None, estimate_iono: bool | None = None):
    """The smoother's GNSS data: DD epochs and SPP antenna fixes outside the outages.

    ``estimate_iono`` (default ``options.batch.estimate_iono``): the graph estimates the
    residual ionosphere, so the DD covariance leaves it out. Returns ``(epochs, fix_t_s,
    fix_r_e, base_r_e, report, slips)``."""
    opts = options or drive.config.estimator
    est_iono = opts.batch.estimate_iono if estimate_iono is None else bool(estimate_iono)
    g = without_outages(load_gnss(drive, opts, smoother=True, estimate_iono=est_iono), drive.config.outages)
    return g.epochs, g.spp_t_s, g.spp_r_e, g.base_r_e, g.report, g.slips


def _check(drive, strategy) -> None:
    from vehnav.strategies import NAMES, is_constraint

    if strategy not in NAMES:
        raise ValueError(f"strategy must be 1..5, 'nhc', 'nhc+wheels' or 'nhc+speed', got {strategy!r}")
    if is_constraint(strategy):
        return
    cfg = drive.config
    if strategy > 1 and (drive.wheels is None or drive.glyrs is None or cfg.wheels is None or cfg.glyrs is None):
        raise ValueError(f"strategy {strategy} needs wheels.csv, glyrs.csv and their [wheels]/[glyrs] tables")


def node_times(imu_t, ep_t, step_s: float) -> np.ndarray:
    """Node times at ``step_s`` from the first GNSS epoch after the IMU's second sample to
    the last epoch (or the IMU's end), snapped to IMU stamps (within 1 us, else an error)."""
    t_first = ep_t[ep_t >= imu_t[1] - 1e-9][0]
    t_last = min(ep_t[-1], imu_t[-1])
    t_nodes = t_first + step_s * np.arange(int(np.floor((t_last - t_first) / step_s + 1e-9)) + 1)
    idx = np.clip(np.searchsorted(imu_t, t_nodes), 1, imu_t.size - 1)
    near = np.where(np.abs(imu_t[idx - 1] - t_nodes) < np.abs(imu_t[idx] - t_nodes), idx - 1, idx)
    if np.max(np.abs(imu_t[near] - t_nodes)) > 1e-6:
        raise ValueError("GNSS epochs are not IMU sample stamps (node alignment)")
    return imu_t[near]


def first_solve(b, drive, strategy, opts: Options, lm_params, say):
    """LM from ``b.initial`` and, for the paper's vehicle strategies (2-5), the vehicle
    factors added about that solution and a second solve (`_add_vehicle_and_resolve`): the
    tight and the loose batch alike. Returns ``(result, LM parameters)``."""
    from vehnav.graph import batch
    from vehnav.strategies import is_constraint

    bo = opts.batch
    params = lm_params or batch.LMParams(max_iterations=bo.max_iterations, relative_error_tol=bo.relative_error_tol)
    res = batch.optimize(b.graph, b.initial, params, blocks=batch.factor_blocks(b, bo.vectorized))
    if not is_constraint(strategy) and strategy > 1:
        res = _add_vehicle_and_resolve(b, drive, res, opts, params, bo.vectorized, say)
    return res, params


def _add_vehicle_and_resolve(b, drive, res, opts: Options, params, vectorized: bool, say):
    """Stage 2 (strategies 2-4): the vehicle factors about the GNSS/INS solution (a good V0
    for eq (16) and for the case II/III measurements), then the whole graph again."""
    from vehnav.graph import batch
    from vehnav.graph.vehicle import VehicleFactors

    vf = VehicleFactors(b, drive, opts.batch.vehicle(opts.vehicle))
    if vf.adaptive:
        vf.slip_robust_k = vf.opt.gate_sigma       # strategy 5: robust first pass, then gated
    vf.add_all(res.values)
    b.vehicle_factors = vf
    t_s1 = res.time_s
    res = batch.optimize(b.graph, res.values, params, blocks=batch.factor_blocks(b, vectorized))
    if vf.adaptive:
        t_s1 += res.time_s
        vf.regate_slip(res.values, vf.opt.gate_sigma)
        res = batch.optimize(b.graph, res.values, params, blocks=batch.factor_blocks(b, vectorized))
    res.time_s += t_s1
    say(f"batch: + {len(vf.wss_index)} WSS (case {vf.case}) and {len(vf.glyrs_index)} GL/YRS factors")
    return res


def _fix_ambiguities(b, res, opts: Options, params, vectorized: bool, say):
    """The estimate-dependent parts (IMU compensation, GL/YRS expansion, case II/III WSS)
    about the float solution, then LAMBDA and the fixed re-solve (or a float re-solve)."""
    from vehnav.graph import batch
    from vehnav.graph.ambiguity import fix_and_resolve

    float_error = res.error
    b.recompensate_imu(res.values)
    t_float = res.time_s
    blocks = batch.factor_blocks(b, vectorized)          # rebuilt after the refresh
    res, fix = fix_and_resolve(b, res, ratio_threshold=opts.ambiguity.ratio_threshold, params=params,
                               sigma_cyc=opts.ambiguity.hold_sigma_cyc, blocks=blocks,
                               min_fixed=opts.ambiguity.min_fixed)
    if fix is None or not fix.result.fixed:
        res = batch.optimize(b.graph, res.values, params, blocks=blocks)
    res.time_s += t_float
    r = None if fix is None else fix.result
    say(f"batch: float F {float_error:.3e}; ambiguities: "
        + ("none" if r is None else f"{r.n_fixed} of {len(fix.keys)} fixed, ratio {r.ratio:.1f}"
           + (f" ({r.note})" if r.note else "")) + f"; F {res.error:.3e}")
    return res, fix


def _fix_flags(t_nodes, by_t: dict, fix, fixed_sigma_cyc: float) -> np.ndarray:
    """The solution's ``fix`` column: 0 without GNSS, 2 where every DD ambiguity of the
    node's epoch is fixed (all of them after a full fix; after a partial fix, per epoch by
    `vehnav.graph.ambiguity.AmbiguityFix.epoch_fixed`), else 1 (float)."""
    flags = np.zeros(len(t_nodes))
    for i, t in enumerate(t_nodes):
        ep = by_t.get(round(float(t), 3))
        if ep is not None:
            flags[i] = 2.0 if fix is not None and fix.epoch_fixed(ep, tuple(ep.dd_phase_m), fixed_sigma_cyc) else 1.0
    return flags


# the batch optimum's chi-square per degree of freedom above which the data contradict their
# noise models: clean simulated drives give 0.38-0.48 (paper seeds 1, 2 in S1/S4/S5, seed 11
# 200 s, racetrack seed 12, stop-and-go seed 13), an antenna lever arm 2 m off 2.2 (the fault
# table's 120-s drive) to 5.5 (200 s, more turns)
CHI2_PER_DOF_WARN = 1.5         # 3x the largest clean value


def _posterior_consistency(graph, res) -> float:
    """``2 F / (m - n)``: the optimum's residuals against their noise models per degree of
    freedom (measurement rows ``m``, variable dimensions ``n``; about 1 when the models hold).
    Above `CHI2_PER_DOF_WARN` a warning: the data contradict themselves, as a wrong lever
    arm, base position or time stamp makes them (a fault the input checks cannot see)."""
    m = sum(graph.at(i).dim() for i in range(graph.size()) if graph.at(i) is not None)
    n = res.values.dim()
    ratio = float(2.0 * res.error / max(m - n, 1))
    if ratio > CHI2_PER_DOF_WARN:
        log.warning("batch: the solution's residuals are %.1f times their noise models allow (chi-square per degree "
                    "of freedom; clean drives give about 0.5, above %.1f the data contradict each other): check the "
                    "lever arms, the base position, the time stamps and the sigmas in drive.toml; the solution may "
                    "be metres off", ratio, CHI2_PER_DOF_WARN)
    return ratio


def solve_batch(drive, strategy: int = 1, options: Options | None = None, progress=None, lm_params=None,
                oracle_slip=None):
    """Batch solution of a `vehnav.drive.Drive` read without truth; returns ``(Solution, info)``.

    ``options``: `vehnav.options.Options` (default: the drive's ``[estimator]``);
    ``progress``: None or a callable taking a message string (each stage's summary);
    ``lm_params``: `vehnav.graph.batch.LMParams` replacing the options' LM settings;
    ``oracle_slip``: strategy 5's benchmark-only true slip, ``t -> (beta_r, kappa)``
    (`vehnav.graph.vehicle.VehicleFactors`; tight GNSS only).
    """
    import gtsam  # noqa: F401  (import cost only when solving)

    from vehnav.factors.imu import ImuData
    from vehnav.graph import batch
    from vehnav.factors import keys as K
    from vehnav.graph.builder import BuildOptions, GraphBuilder
    from vehnav.graph.initial import initial_states
    from vehnav.graph.output import solution_from_values
    from vehnav.models.ionosphere import PARAMS as IONO_PARAMS
    from vehnav.strategies import is_constraint, label

    _check(drive, strategy)
    say = progress if progress is not None else (lambda msg: None)
    opts = options or drive.config.estimator
    from vehnav.gnss.loose import coupling

    if coupling(drive, opts) == "loose":
        from vehnav.graph.loose import solve_batch_loose

        return solve_batch_loose(drive, strategy, opts, say, lm_params)
    bo = opts.batch
    t_start, cpu_start = time.perf_counter(), time.process_time()
    cfg = drive.config
    epochs, fix_t, fix_r, base_e, report, (slips_r, slips_b) = prepare(drive, opts)
    if slips_r.events or slips_b.events:
        say(f"batch: cycle slips detected: rover {len(slips_r.events)}, base {len(slips_b.events)} (new arcs)")
    imu = ImuData(drive.imu.t_gps_s, drive.imu.gyro_radps, drive.imu.acc_mps2, cfg.imu)
    t_nodes = node_times(imu.t, np.array([ep.t_gps_s for ep in epochs]), 1.0 / opts.node_rate_hz)
    by_t = {round(ep.t_gps_s, 3): ep for ep in epochs}
    Ts, vs = initial_states(t_nodes, fix_t, fix_r, imu, np.asarray(cfg.gnss.antenna_lever_b_m, float))
    constraint = is_constraint(strategy)
    b = GraphBuilder(cfg, imu, base_e, BuildOptions(strategy=1 if constraint else strategy, use_doppler=bo.use_doppler,
                                                    estimate_iono=bo.estimate_iono,
                                                    ambiguity_pin_sigma_cyc=opts.ambiguity.pin_sigma_cyc))
    b.oracle_slip = oracle_slip
    eps = [by_t.get(round(float(t), 3)) for t in t_nodes]
    n_gnss = sum(ep is not None for ep in eps)
    if constraint:
        from vehnav.graph.constraints import ConstraintFactors

        b.constraint_factors = ConstraintFactors(b, drive, strategy, opts.constraints)
    b.add_nodes(t_nodes, Ts, vs, eps)
    t_build = time.perf_counter() - t_start
    say(f"batch: {len(t_nodes)} nodes ({n_gnss} with GNSS), {b.graph.size()} factors, "
        f"{b.initial.size()} variables; built in {t_build:.1f} s")
    res, params = first_solve(b, drive, strategy, opts, lm_params, say)
    res, fix = _fix_ambiguities(b, res, opts, params, bo.vectorized, say)
    t_marg = time.perf_counter()
    m = batch.marginals(res)
    gnss_flag = _fix_flags(t_nodes, by_t, fix, opts.ambiguity.fixed_sigma_cyc)
    sol = solution_from_values(t_nodes, res.values, m, label=f"batch-{label(strategy)}", status={"fix": gnss_flag})
    t_marg = time.perf_counter() - t_marg
    iono = None
    if res.values.exists(K.IONO):
        iono = dict(value=res.values.atVector(K.IONO), sigma=m.sigma(K.IONO))
        say("batch: residual ionosphere " + ", ".join(
            f"{nm} {v:.4g} +- {s:.2g}" for nm, v, s in zip(IONO_PARAMS, iono["value"], iono["sigma"])))
    span = float(t_nodes[-1] - t_nodes[0])
    total = time.perf_counter() - t_start
    if constraint:
        say(f"batch: constraint factors {b.constraint_factors.counts}")
    info = dict(strategy=strategy, iono=iono, nodes=len(t_nodes), gnss_nodes=n_gnss,
                n_fixed=0 if fix is None else fix.result.n_fixed,
                n_ambiguities=0 if fix is None else len(fix.keys), factors=b.graph.size(), build_s=t_build,
                solve_s=res.time_s, marginals_s=t_marg, iterations=res.iterations, final_error=res.error,
                reason=res.reason, dd_report=report, total_s=total, cpu_s=time.process_time() - cpu_start,
                span_s=span, x_realtime=span / total if total > 0 else float("inf"))
    if b.vehicle_factors is not None and b.vehicle_factors.adaptive:
        info["vehicle_rejections"] = b.vehicle_factors.rejections.summary()
    info["chi2_per_dof"] = _posterior_consistency(b.graph, res)
    say(f"batch: LM {res.iterations} iterations ({res.reason}), F {res.initial_error:.3e} -> {res.error:.3e}, "
        f"{res.time_s:.1f} s; marginals {t_marg:.1f} s")
    return sol, info
