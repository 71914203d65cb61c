"""Benchmark: incremental mode latency and robustness on long simulated drives.

    python benchmarks/incremental_latency.py [--minutes 10 30 60] [--seed 1] [--strategy 1]
                                             [--lag-s 5] [--work DIR] [--quick]

Drive: `vehnav.sim.library.racetrack_scenario` (100 s static alignment, then 180-s laps: straight,
180 deg turn, straight, 180 deg turn, weave), one 40-s GNSS outage per lap (20 outages
in 60 min), with the simulator's cycle slips (flagged and unflagged, after 150 s); the
10- and 30-min drives are the first minutes of the 60-min one (`vehnav.sim.simulate`
with ``duration_s``). Each drive is run by `vehnav.graph.online.run_incremental` as if
live, the drive read without truth.

Printed per drive length: per-epoch update p50 / p99 / max (all the smoother updates of
a node: its new factors, the ambiguity hold, extra iterations), the per-node time p50 /
p99 (all the per-epoch work: IMU preintegration, factors, updates, fixing, marginals),
each in wall-clock and process CPU time (the machine is shared: wall-clock numbers vary
2-3x with its load), loop time, and the whole run (reading the drive, GNSS preprocessing
- RINEX, SPP, slips, DDs, shared by all modes - and `run_incremental`) as multiples of
real time; robustness: exceptions (none
expected), horizontal error with GNSS (RMS, max after the first minute), end-of-outage
errors, fix rate. Writes ``benchmarks/results/incremental_latency.json``.

Measured 2026-12-13 (seed 1, strategy 1, lag 5 s, relinearization threshold 0.003; load
average 5-6 on the 2 cores, so wall clock is ~3x CPU; CPU ms):

    drive   update/node p50  p99 (1st/last quarter)  whole run CPU (GNSS prep.)  x real time CPU | wall
    10 min  4.5              7.2 (5.9/5.8)           8.9 s (3.7 s)               61x | 21x
    30 min  4.3              6.0 (5.4/6.1)           27.9 s (12.6 s)             62x | 18x
    60 min  4.4              6.8 (5.7/5.7)           54.6 s (23.2 s)             65x | 18x

On a quieter machine at the start of the session (load ~3, threshold 0.1, before the GNSS
preprocessing fixes): update p50 2.6-2.8 ms, p99 4.1-5.0 ms wall, whole run 69x (10 min)
and 48x (60 min) wall.

Strategy 4, 30 min, 2026-12-14 (``--minutes 30 --strategy 4``; the main-branch code and this
one run side by side, load average ~5 on the 2 cores, CPU time inflates by ~10 % at that
load; GNSS preprocessing 0.8-1.1 s CPU):

    code                          update CPU p50 p99   node CPU p99   loop CPU        whole run CPU
    before (main 220063f)         9.3 14.0             28.2           37.2 s: 47x     40.0 s: 43x
    after (issue 7 speed-up)      7.3 10.5             22.8           30.9 s: 56x     33.7 s: 52x

Alone on a less loaded machine (load ~3): whole run 32.7 s CPU (53x), `run_incremental` alone
29.5 s (59x). Strategy 1, 30 min, the same code (load 5): update CPU p50 3.5 ms, p99 4.7 ms,
whole run 21.2 s CPU (82x), 26.7 s wall (65x). The filtered solution equals the old code's within 2.5e-7 m (end-of-outage
errors within 1.2e-7 m). What changed: eq (16)'s sample loop as complex planar rotations
(`vehnav.models.glyrs.propagate_velocity_gy`, 1.7 -> 0.16 ms per interval), the GL/YRS and
case II/III WSS factors keep their last linearization (`vehnav.factors.glyrs.LastPoint`) and
share eq (16) at one point, cheaper exact point compares in `cached_linearization`. Left
(process CPU of `run_incremental` by part after the change, S4 30 min, 31.0 s at load 5):
IMU preintegration with the exact strapdown compensation 8.8 s
(`vehnav.ins.strapdown.body_increments`, `strapdown_step`), the rest of
`GraphBuilder.add_node` 2.1 s, iSAM2 updates with the Python callbacks 12.1 s, the vehicle
factors' construction 3.0 s (`vehnav.graph.vehicle`), marginal covariances per node 1.9 s.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # as `vehnav` does (`vehnav.cli.single_threaded_blas`)

import argparse  # noqa: E402
import dataclasses
import json
import platform
import time
from pathlib import Path

import numpy as np

from vehnav.sim.library import rover_cycle_slips
from vehnav.io.output_dir import write_text  # a temporary name, renamed when complete


def run_one(root: Path, strategy: int, lag_s: float) -> dict:
    from vehnav.eval.metrics import position_errors
    from vehnav.gnss.frontend import load_gnss
    from vehnav.graph.online import run_incremental
    from vehnav.io.drive_dir import read_drive

    t0, c0 = time.perf_counter(), time.process_time()
    drive = read_drive(root, with_truth=False)
    t_read, c_read = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    gnss = load_gnss(drive)
    t_gnss, c_gnss = time.perf_counter() - t0, time.process_time() - c0
    node_s, node_cpu_s = [], []
    out = {"exception": None}
    c0 = time.process_time()
    try:
        opts = dataclasses.replace(drive.config.estimator.incremental, lag_s=lag_s)
        res = run_incremental(drive, strategy, options=opts, gnss=gnss,
                              node_timer=(node_s, node_cpu_s))
        c_run = time.process_time() - c0
    except Exception as exc:  # noqa: BLE001 (the benchmark reports it)
        out["exception"] = f"{type(exc).__name__}: {exc}"
        return out
    info = res.info
    sol = res.filtered
    truth = read_drive(root).truth
    n_slips = len(rover_cycle_slips(root))
    e = position_errors(sol, truth)
    g = (sol.status["gnss_used"] > 0) & (sol.t_gps_s > sol.t_gps_s[0] + 60.0)
    ends = []
    for o in drive.config.outages:
        m = np.nonzero((sol.t_gps_s < o.end_gps_s) & (sol.t_gps_s >= o.start_gps_s))[0]
        if m.size:
            ends.append(float(e.horizontal_m[m[-1]]))
    def pct(name, x_s):
        """p50 / p99 / max of per-node seconds, and p99 of the first and last quarters [ms]."""
        x = np.asarray(x_s) * 1e3
        q = max(len(x) // 4, 1)
        return {f"{name}_p50_ms": float(np.percentile(x, 50)), f"{name}_p99_ms": float(np.percentile(x, 99)),
                f"{name}_max_ms": float(x.max()), f"{name}_p99_first_quarter_ms": float(np.percentile(x[:q], 99)),
                f"{name}_p99_last_quarter_ms": float(np.percentile(x[-q:], 99))}

    out.update({
        "span_s": info["span_s"], "nodes": info["nodes"], "outages": len(drive.config.outages),
        "slips_in_drive": n_slips,
        # per node: the smoother updates (new factors, ambiguity hold, extra iterations)
        **pct("update", info["update_s"]), **pct("update_cpu", info["update_cpu_s"]),
        # per node: all its work (IMU preintegration, factors, updates, fixing, marginals)
        **pct("node", node_s), **pct("node_cpu", node_cpu_s),
        "loop_s": info["loop_s"], "loop_cpu_s": info["loop_cpu_s"],
        "x_realtime_loop": info["span_s"] / info["loop_s"], "x_realtime_loop_cpu": info["span_s"] / info["loop_cpu_s"],
        "read_drive_s": t_read, "read_drive_cpu_s": c_read,
        "gnss_preprocessing_s": t_gnss, "gnss_preprocessing_cpu_s": c_gnss,
        # the whole run: read the drive, GNSS preprocessing, run_incremental (set-up and loop)
        "total_s": t_read + t_gnss + info["wall_s"], "total_cpu_s": c_read + c_gnss + c_run,
        "x_realtime_total": info["span_s"] / (t_read + t_gnss + info["wall_s"]),
        "x_realtime_total_cpu": info["span_s"] / (c_read + c_gnss + c_run),
        "h_rms_gnss_m": float(np.sqrt(np.mean(e.horizontal_m[g] ** 2))), "h_max_gnss_m": float(e.horizontal_m[g].max()),
        "end_of_outage_m": ends, "fix_rate": float(np.mean(sol.status["fix"][sol.status["gnss_used"] > 0] == 2)),
        "extra_iterations": info["extra_iterations"], "holds": info["holds"],
    })
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, nargs="+", default=[10.0, 30.0, 60.0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--strategy", type=int, default=1)
    ap.add_argument("--lag-s", type=float, default=5.0)
    ap.add_argument("--work", default="/tmp/vehnav-incremental-latency")
    ap.add_argument("--quick", action="store_true", help="the 10-min drive only (make bench; overrides --minutes)")
    args = ap.parse_args()
    if args.quick:
        args.minutes = [10.0]
    from vehnav.sim.library import racetrack_scenario
    from vehnav.sim.simulate import simulate

    longest = max(args.minutes)
    sc = racetrack_scenario(longest)
    results = {"machine": platform.platform(), "load_average_at_start": os.getloadavg(), "seed": args.seed, "strategy": args.strategy, "lag_s": args.lag_s,
               "drives": {}}
    for minutes in args.minutes:
        root = Path(args.work) / f"racetrack-{minutes:g}min-seed{args.seed}"
        if not (root / "drive.toml").is_file():
            t0 = time.perf_counter()
            simulate(root, sc, args.seed, duration_s=minutes * 60.0)
            print(f"simulated {minutes:g} min in {time.perf_counter() - t0:.0f} s -> {root}", flush=True)
        r = run_one(root, args.strategy, args.lag_s)
        results["drives"][f"{minutes:g}"] = r
        if r["exception"]:
            print(f"{minutes:4g} min: EXCEPTION {r['exception']}", flush=True)
            continue
        print(f"{minutes:4g} min ({r['nodes']} nodes, {r['outages']} outages, {r['slips_in_drive']} slips): "
              f"update per node p50 {r['update_p50_ms']:.1f} p99 {r['update_p99_ms']:.1f} max {r['update_max_ms']:.1f} ms "
              f"(CPU p50 {r['update_cpu_p50_ms']:.1f} p99 {r['update_cpu_p99_ms']:.1f}; p99 first/last quarter "
              f"{r['update_p99_first_quarter_ms']:.1f}/{r['update_p99_last_quarter_ms']:.1f}); all work per node p50 "
              f"{r['node_p50_ms']:.1f} p99 {r['node_p99_ms']:.1f} ms (CPU p99 {r['node_cpu_p99_ms']:.1f}); "
              f"loop {r['loop_s']:.1f} s = {r['x_realtime_loop']:.0f}x real time (CPU {r['loop_cpu_s']:.1f} s: "
              f"{r['x_realtime_loop_cpu']:.0f}x); whole run (read {r['read_drive_s']:.1f} s + GNSS preprocessing "
              f"{r['gnss_preprocessing_s']:.1f} s + incremental) {r['total_s']:.1f} s: {r['x_realtime_total']:.0f}x "
              f"(CPU {r['total_cpu_s']:.1f} s: {r['x_realtime_total_cpu']:.0f}x); h RMS with GNSS "
              f"{r['h_rms_gnss_m'] * 100:.1f} cm (max {r['h_max_gnss_m'] * 100:.1f}), fixed {100 * r['fix_rate']:.0f} %, "
              f"end-of-outage median "
              f"{np.median(r['end_of_outage_m']) if r['end_of_outage_m'] else float('nan'):.2f} m", flush=True)
    out = Path(__file__).resolve().parent / "results"
    out.mkdir(exist_ok=True)
    write_text((out / "incremental_latency.json"), json.dumps(results, indent=2))
    print(f"wrote {out / 'incremental_latency.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
