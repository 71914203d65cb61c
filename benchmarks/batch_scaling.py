"""Benchmark: batch LM time vs drive length (10, 20, 30, 60 min at 1 Hz nodes).

    python benchmarks/batch_scaling.py [--minutes 10 20 30 60] [--sats 8] [--quick]

The graph has the batch solver's structure: per node X, V, B with native IMU factors
(`vehnav.factors.imu`, compensated 100 Hz preintegration), Gauss-Markov bias factors,
one Python CustomFactor per epoch with all DD carrier phases and pseudoranges
(`vehnav.factors.gnss_dd.dd_epoch_factor`, full covariance), SD ambiguities for the whole drive. The drive
is synthetic (straight line at 10 m/s, zero-noise IMU, exact GNSS) and the initial
values are perturbed (metres, dm/s, float ambiguities off by cycles) so LM works.

For comparison, a native-only graph of equal size: the same factors but each DD factor
replaced by GTSAM's single-pair native ``DoubleDifference*FactorArm`` factors (same rows,
diagonal noise). Reported: build time, LM wall time, iterations, time per node, and the
process CPU time per node per linearization (the scaling measure: on this shared 2-core
machine wall-clock time per node varied by 1.5x between runs of the same graph), and the
custom/native ratio. Prints a table; writes
``benchmarks/results/batch_scaling.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import gtsam
import numpy as np

from vehnav import frames
from vehnav.config import paper_config
from vehnav.factors import bias as fbias
from vehnav.factors import gnss_dd as fdd
from vehnav.factors import imu as fimu
from vehnav.gnss.ephemeris import geometric_range_m
from vehnav.graph import batch
from vehnav.factors.keys import B, N, V, X
from vehnav.io.output_dir import write_text  # a temporary name, renamed when complete

LAM = 0.190293672798365
LEVER_B = np.array([0.0, 0.2, 0.25])
T0 = 1.0e9


def _trajectory(minutes: float):
    llh0 = np.array([np.radians(51.08), np.radians(-114.13), 1100.0])
    R_en = frames.R_e_n(llh0[0], llh0[1])
    R_e_b = R_en @ frames.R_n_b_from_rpa(0.0, 0.0, 0.0)
    r0 = frames.llh_to_ecef(llh0)
    v_e = R_en @ np.array([0.0, 10.0, 0.0])
    n = int(minutes * 60 * 100)
    t = T0 + np.arange(n + 1) * 0.01
    t_mid = (t - T0) - 0.005
    r_mid = r0 + t_mid[:, None] * v_e
    W = frames.earth_rate_e()
    f_e = 2 * np.cross(W, v_e) + np.cross(W, np.cross(W, r_mid)) - frames.gravitation_e(r_mid)
    acc = f_e @ R_e_b            # R_b_e f_e for row vectors
    gyro = np.tile(R_e_b.T @ W, (n + 1, 1))
    return t, gyro, acc, R_e_b, r0, v_e, llh0


def build(minutes: float, n_sat: int, native: bool, seed: int = 0):
    rng = np.random.default_rng(seed)
    cfg = paper_config()
    t, gyro, acc, R_e_b, r0, v_e, llh0 = _trajectory(minutes)
    n_nodes = int(minutes * 60) + 1
    t_nodes = T0 + np.arange(n_nodes, dtype=float)
    R_en = frames.R_e_n(llh0[0], llh0[1])
    el = np.radians(np.linspace(20, 80, n_sat))
    az = np.linspace(0, 2 * np.pi, n_sat, endpoint=False)
    los = np.stack([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)], -1) @ R_en.T
    base = r0 + R_en @ np.array([1500.0, -500.0, 0.0])
    N_true = rng.integers(-10000, 10000, n_sat).astype(float)
    D = fdd.dd_operator(n_sat)
    sig = (0.003 / np.sin(el)) ** 2 * 2
    cov_phase = D @ np.diag(sig) @ D.T
    cov_code = cov_phase * (0.3 / 0.003) ** 2

    t_build = time.perf_counter()
    vals = gtsam.Values()
    truth_T = []
    for k in range(n_nodes):
        T = gtsam.Pose3(gtsam.Rot3(R_e_b), r0 + v_e * (t_nodes[k] - T0))
        truth_T.append(T)
        vals.insert(X(k), T.retract(np.r_[rng.normal(0, 1e-3, 3), rng.normal(0, 1.0, 3)]))
        vals.insert(V(k), v_e + rng.normal(0, 0.1, 3))
        vals.insert(B(k), gtsam.imuBias.ConstantBias())
    for i in range(n_sat):
        vals.insert(N(i), N_true[i] + rng.normal(0, 3.0))
    g = gtsam.NonlinearFactorGraph()
    g.add(gtsam.PriorFactorPose3(X(0), vals.atPose3(X(0)), gtsam.noiseModel.Diagonal.Sigmas(np.r_[[0.01] * 3, [10.0] * 3])))
    g.add(gtsam.PriorFactorVector(V(0), vals.atVector(V(0)), gtsam.noiseModel.Isotropic.Sigma(3, 1.0)))
    g.add(gtsam.PriorFactorConstantBias(B(0), gtsam.imuBias.ConstantBias(),
                                        gtsam.noiseModel.Diagonal.Sigmas(fbias.steady_state_sigma_imu(cfg.imu))))
    data = fimu.ImuData(t, gyro, acc, cfg.imu)
    chain = fimu.ImuChain(data, t_nodes)
    chain.add_to(g, vals)
    for k in range(n_nodes - 1):
        g.add(fbias.imu_bias_factor(B(k), B(k + 1), cfg.imu, 1.0))
    n1 = gtsam.noiseModel.Isotropic.Sigma(1, 0.005)
    n1c = gtsam.noiseModel.Isotropic.Sigma(1, 0.5)
    for k in range(n_nodes):
        sat = base + 2.02e7 * los + (t_nodes[k] - T0) * 1.0  # slowly moving constellation
        ant = truth_T[k].translation() + truth_T[k].rotation().matrix() @ LEVER_B
        ph_r = geometric_range_m(sat, ant) + LAM * N_true
        ph_b = geometric_range_m(sat, base)
        pr_r, pr_b = ph_r - LAM * N_true, ph_b
        if native:
            for j in range(1, n_sat):
                g.add(gtsam.DoubleDifferenceCarrierPhaseFactorArm(
                    X(k), N(0), N(j), ph_r[0], ph_b[0], ph_r[j], ph_b[j], sat[0], sat[j], sat[0], sat[j], base,
                    LAM, LEVER_B, n1))
                g.add(gtsam.DoubleDifferencePseudorangeFactorArm(
                    X(k), pr_r[0], pr_b[0], pr_r[j], pr_b[j], sat[0], sat[j], sat[0], sat[j], base, LEVER_B, n1c))
        else:
            # one bundled factor per epoch (what vehnav.graph.builder uses)
            g.add(fdd.dd_epoch_factor(X(k), sat, sat, base, LEVER_B, D,
                                      {"L1": ([N(i) for i in range(n_sat)], D @ (ph_r - ph_b), cov_phase, LAM)},
                                      {"L1": (D @ (pr_r - pr_b), cov_code)}))
    # pin the SD ambiguities' common null space (one per reference set)
    g.add(gtsam.PriorFactorDouble(N(0), vals.atDouble(N(0)), gtsam.noiseModel.Isotropic.Sigma(1, 1e-3)))
    t_build = time.perf_counter() - t_build
    return g, vals, truth_T, t_build, n_nodes


def run(minutes, n_sat, native):
    g, vals, truth_T, t_build, n_nodes = build(minutes, n_sat, native)
    cpu0 = time.process_time()
    res = batch.optimize(g, vals, batch.LMParams(max_iterations=30))
    cpu = time.process_time() - cpu0
    t_marg = time.perf_counter()
    m = batch.marginals(res)
    s_last = m.sigma(X(n_nodes - 1))
    t_marg = time.perf_counter() - t_marg
    err = max(np.linalg.norm(res.values.atPose3(X(k)).translation() - truth_T[k].translation())
              for k in range(0, n_nodes, 10))
    return dict(minutes=minutes, nodes=n_nodes, factors=g.size(), native=native, build_s=t_build,
                solve_s=res.time_s, solve_cpu_s=cpu, iterations=res.iterations, linearizations=res.linearizations,
                solve_per_node_ms=1e3 * res.time_s / n_nodes,
                per_node_per_lin_us=1e6 * cpu / n_nodes / res.linearizations,
                marginal_one_key_s=t_marg, final_error=res.error, max_pos_error_m=err,
                sigma_last_pos_m=float(np.max(s_last[3:])), reason=res.reason)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, nargs="+", default=[10, 20, 30, 60])
    ap.add_argument("--sats", type=int, default=8)
    ap.add_argument("--quick", action="store_true", help="10 min only (make bench; overrides --minutes)")
    args = ap.parse_args()
    if args.quick:
        args.minutes = [10.0]
    rows = []
    print(f"{'min':>4} {'nodes':>6} {'graph':>7} {'build s':>8} {'solve s':>8} {'it':>3} {'lin':>4} "
          f"{'ms/node':>8} {'cpu us/node/lin':>15} {'max|dr| m':>10}")
    for minutes in args.minutes:
        for native in (False, True):
            r = run(minutes, args.sats, native)
            rows.append(r)
            print(f"{minutes:4.0f} {r['nodes']:6d} {'native' if native else 'custom':>7} {r['build_s']:8.2f} "
                  f"{r['solve_s']:8.2f} {r['iterations']:3d} {r['linearizations']:4d} {r['solve_per_node_ms']:8.3f} "
                  f"{r['per_node_per_lin_us']:15.1f} {r['max_pos_error_m']:10.2e}", flush=True)
    custom = [r for r in rows if not r["native"]]
    per = [r["per_node_per_lin_us"] for r in custom]
    ratio = [c["per_node_per_lin_us"] / n["per_node_per_lin_us"]
             for c, n in zip(custom, [r for r in rows if r["native"]])]
    print(f"CPU time per node per linearization, custom graph: {min(per):.1f} .. {max(per):.1f} us "
          f"(max/min {max(per) / min(per):.2f}); custom/native ratio {', '.join(f'{x:.2f}' for x in ratio)}")
    out = Path(__file__).resolve().parent / "results"
    out.mkdir(exist_ok=True)
    write_text((out / "batch_scaling.json"), json.dumps(
        dict(machine=platform.platform(), python=platform.python_version(), sats=args.sats, rows=rows,
             per_node_per_lin_max_over_min=max(per) / min(per), custom_over_native=ratio), indent=2))
    print(f"wrote {out / 'batch_scaling.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
