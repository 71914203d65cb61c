"""Loose GNSS in the factor graph: node times on the fixes, and the batch smoother's pipeline.

The fixes are `vehnav.gnss.loose.LooseFix` epochs (already at IMU stamps, one per node
interval, outages dropped). Nodes: on every fix, and inside gaps and outages on a
``1 / node_rate_hz`` grid snapped to the nearest IMU stamp (`loose_node_times`). Each fix
is `vehnav.graph.builder.GraphBuilder.add_loose_fix` (GTSAM's ``GPSFactorArm`` and the
lever-arm velocity factor, Huber beyond the filter's gate).

Batch (`solve_batch_loose`): initial values from the loose filter's run on the same fixes
(`vehnav.ekf.run.run_ekf`; a MEMS IMU's attitude from levelling and gyro integration alone
is too poor for LM's start), nodes from the filter's start; LM; for vehicle strategies the
vehicle factors about that solution and a second solve; IMU recompensation about the
solution and the final solve; marginals. No ambiguities. Status ``fix``: 2 where the node's
fix is RTK-fixed, 1 for other fixes, 0 without a fix.
"""

from __future__ import annotations

import time

import gtsam
import numpy as np

from vehnav.gnss.loose import fix_status
from vehnav.options import Options


def _nearest_stamp(imu_t: np.ndarray, t: float) -> float:
    i = int(np.clip(np.searchsorted(imu_t, t), 1, imu_t.size - 1))
    return float(imu_t[i - 1] if abs(imu_t[i - 1] - t) <= abs(imu_t[i] - t) else imu_t[i])


def loose_node_times(imu_t, fix_t, step_s: float, t_start: float, t_end: float) -> np.ndarray:
    """``t_start``, then every fix time in ``(t_start + step/2, t_end]``, with nodes on a
    ``step_s`` grid (snapped to IMU stamps) filling any gap longer than 1.5 steps, and to
    ``t_end``."""
    imu_t = np.asarray(imu_t, float)
    ft = np.asarray(fix_t, float)
    ft = ft[(ft > t_start + 0.5 * step_s) & (ft <= t_end)]
    nodes = [float(t_start)]

    def fill(limit: float, gap: float) -> None:
        while limit - nodes[-1] > gap:
            nxt = _nearest_stamp(imu_t, nodes[-1] + step_s)
            if nxt <= nodes[-1] or nxt > t_end:
                return
            nodes.append(nxt)

    for t in ft:
        fill(float(t), 1.5 * step_s)
        nodes.append(float(t))
    fill(t_end, step_s - 1e-6)
    return np.asarray(nodes)


def _initial_from_filter(sol, t_nodes):
    """``(T_e_b list, v_e list)`` at the node times from a filter `Solution` (the nearest
    row, its position moved by ``v dt``)."""
    i = np.clip(np.searchsorted(sol.t_gps_s, t_nodes), 1, sol.t_gps_s.size - 1)
    i = np.where(np.abs(sol.t_gps_s[i - 1] - t_nodes) <= np.abs(sol.t_gps_s[i] - t_nodes), i - 1, i)
    R = sol.R_e_b
    Ts, vs = [], []
    for t, j in zip(t_nodes, i):
        dt = float(np.clip(t - sol.t_gps_s[j], -1.0, 1.0))
        Ts.append(gtsam.Pose3(gtsam.Rot3(R[j]), sol.r_e[j] + sol.v_e[j] * dt))
        vs.append(np.array(sol.v_e[j], float))
    return Ts, vs


def solve_batch_loose(drive, strategy, opts: Options, say, lm_params=None):
    """The batch smoother with loose GNSS (module docstring); returns ``(Solution, info)``.

    With ``[estimator.batch] loose_time_offset_sigma_s > 0`` (the default) two passes: the
    first estimates the IMU-GNSS time offset ``TAU`` (`vehnav.factors.time_offset`), the
    second is the smoother on the IMU stamps moved by it -- its rows and sigmas in GPST,
    conditional on the estimated offset (info ``imu_time_offset_s`` and its sigma; the
    solution's ``imu_time_offset_s`` column). An offset the fixes do not determine (its
    sigma above ``loose_time_offset_determined`` x the prior's: a short drive, metre-level fixes) is
    reported, set to 0 and not applied. Without, one pass on drive.toml's stamps."""
    bo = opts.batch
    if bo.loose_time_offset_sigma_s == 0:
        return _solve_once(drive, strategy, opts, say, lm_params, None)
    t_start = time.perf_counter()
    first, info1 = _solve_once(drive, strategy, opts, say, lm_params, bo.loose_time_offset_sigma_s)
    tau, s_tau = float(first.calibration["imu_time_offset_s"][0]), float(first.calibration_sigma["imu_time_offset_s"][0])
    estimate = tau
    if s_tau > bo.loose_time_offset_determined * bo.loose_time_offset_sigma_s:
        say(f"batch: IMU-GNSS time offset not determined by the fixes ({1e3 * tau:+.1f} +- {1e3 * s_tau:.1f} ms, "
            f"prior sigma {1e3 * bo.loose_time_offset_sigma_s:.0f} ms): not applied")
        tau = 0.0
    else:
        say(f"batch: IMU-GNSS time offset {1e3 * tau:+.1f} +- {1e3 * s_tau:.1f} ms beyond drive.toml's [imu] "
            f"time_offset_s = {drive.config.imu.time_offset_s:g} s (add it there for the filter and the incremental "
            f"mode); second pass on the moved IMU stamps")
    sol, info = _solve_once(drive.with_imu_time_offset(tau), strategy, opts, say, lm_params, None)
    n = sol.t_gps_s.size
    sol.calibration["imu_time_offset_s"] = np.full(n, tau)
    sol.calibration_sigma["imu_time_offset_s"] = np.full(n, s_tau)
    total = time.perf_counter() - t_start
    info.update(imu_time_offset_s=tau, imu_time_offset_sigma_s=s_tau, imu_time_offset_estimate_s=estimate,
                first_pass_s=info1["total_s"], total_s=total,
                cpu_s=info["cpu_s"] + info1["cpu_s"], x_realtime=info["span_s"] / total if total > 0 else float("inf"))
    return sol, info


def _solve_once(drive, strategy, opts: Options, say, lm_params, tau_sigma):
    """One pass of the loose batch smoother; ``tau_sigma``: the ``TAU`` prior sigma [s] (None: no ``TAU``)."""
    from vehnav.ekf.run import run_ekf
    from vehnav.factors.imu import ImuData
    from vehnav.gnss.loose import load_loose
    from vehnav.graph import batch
    from vehnav.graph.builder import BuildOptions, GraphBuilder
    from vehnav.graph.output import solution_from_values
    from vehnav.graph.smoother import first_solve
    from vehnav.strategies import is_constraint, label

    bo = opts.batch
    t_start, cpu_start = time.perf_counter(), time.process_time()
    cfg = drive.config
    data = load_loose(drive, opts, smoother=True)
    ekf_sol, ekf_info = run_ekf(drive, strategy, gnss=data, options=opts)
    imu = ImuData(drive.imu.t_gps_s, drive.imu.gyro_radps, drive.imu.acc_mps2, cfg.imu)
    fix_t = np.array([ep.t_gps_s for ep in data.epochs])
    t0 = float(ekf_sol.t_gps_s[0])
    t_end = min(float(imu.t[-1]), float(fix_t[-1]))
    t_nodes = loose_node_times(imu.t, fix_t, 1.0 / opts.node_rate_hz, t0, t_end)
    by_t = {float(ep.t_gps_s): ep for ep in data.epochs}
    eps = [by_t.get(float(t)) for t in t_nodes]
    Ts, vs = _initial_from_filter(ekf_sol, t_nodes)
    constraint = is_constraint(strategy)
    b = GraphBuilder(cfg, imu, data.base_r_e, BuildOptions(strategy=1 if constraint else strategy, use_doppler=False,
                                                           loose_gate_prob=opts.gnss.loose_gate_prob,
                                                           loose_time_offset_sigma_s=tau_sigma))
    if constraint:
        from vehnav.graph.constraints import ConstraintFactors

        b.constraint_factors = ConstraintFactors(b, drive, strategy, opts.constraints)
        b.constraint_factors.set_initial(ekf_sol)         # the filter's mounting: the gate's reference
    b.add_nodes(t_nodes, Ts, vs, eps)
    n_gnss = sum(ep is not None for ep in eps)
    t_build = time.perf_counter() - t_start
    say(f"batch (loose GNSS): {len(t_nodes)} nodes ({n_gnss} with a fix), {b.graph.size()} factors; "
        f"initial values from the filter; built in {t_build:.1f} s")
    res, params = first_solve(b, drive, strategy, opts, lm_params, say)
    t_s1 = res.time_s
    b.recompensate_imu(res.values)
    res = batch.optimize(b.graph, res.values, params, blocks=batch.factor_blocks(b, bo.vectorized))
    res.time_s += t_s1
    t_marg = time.perf_counter()
    m = batch.marginals(res)
    flag = np.array([0.0 if ep is None else float(fix_status(ep)) for ep in eps])
    sol = solution_from_values(t_nodes, res.values, m, label=f"batch-{label(strategy)}", status={"fix": flag})
    t_marg = time.perf_counter() - t_marg
    span = float(t_nodes[-1] - t_nodes[0])
    total = time.perf_counter() - t_start
    info = dict(strategy=strategy, gnss_coupling="loose",
                constraint_factors=None if b.constraint_factors is None else dict(b.constraint_factors.counts), loose_report=data.report, nodes=len(t_nodes),
                gnss_nodes=n_gnss, factors=b.graph.size(), build_s=t_build, solve_s=res.time_s,
                marginals_s=t_marg, iterations=res.iterations, final_error=res.error, reason=res.reason,
                initial_filter_s=ekf_info.get("wall_s"), total_s=total, cpu_s=time.process_time() - cpu_start,
                span_s=span, x_realtime=span / total if total > 0 else float("inf"))
    say(f"batch: LM {res.iterations} iterations ({res.reason}), F {res.initial_error:.3e} -> {res.error:.3e}, "
        f"{res.time_s:.1f} s; marginals {t_marg:.1f} s")
    return sol, info
