"""Benchmark: incremental mode latency and robustness on long simulated drives.

    python benchmarks/incremental_latency.py [--minutes 10 30 60] [--seed 1] [--strategy 1]
                                             [--lag-s 5] [--work DIR]

Drive: a racetrack scenario built here (100 s static alignment, then 180-s laps: straight,
180 deg turn, straight, 180 deg turn, weave), one 40-s GNSS outage per lap (20 outages
in 60 min), with the simulator's cycle slips (flagged and unflagged, after 150 s); the
10- and 30-min drives are the first minutes of the 60-min one (`vehnav.sim.simulate`
with ``duration_s``). Each drive is run by `vehnav.graph.online.run_incremental` as if
live, the drive read without truth.

Printed per drive length: per-epoch update p50 / p99 / max (the solver step: iSAM2
update incl. ambiguity holds and iterations), the per-node loop time p50 / p99 (all the
per-epoch work: IMU preintegration, factors, update, fixing, marginals), total loop
time and GNSS preprocessing time (RINEX, SPP, slips, DDs: shared by all modes), and the
real-time factor of the loop (wall clock, and process CPU time: the machine is shared,
wall-clock numbers vary 2-3x with its load) and of the whole run; robustness: exceptions (none
expected), horizontal error with GNSS (RMS, max after the first minute), end-of-outage
errors, fix rate. Writes ``benchmarks/results/incremental_latency.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np


def racetrack(minutes: float):
    from vehnav.sim.scenario import Phase as P
    from vehnav.sim.scenario import Scenario

    phases = [P(100.0, label="static")]
    n_laps = int(np.ceil((minutes * 60.0 - 100.0) / 180.0))
    for i in range(n_laps):
        phases += [
            P(30.0, speed_mps=15.0, ramp_s=8.0 if i == 0 else None, outage_at_s=5.0, label=f"lap {i + 1} straight",
              outage_label=f"outage {i + 1}"),
            P(40.0, turn_deg=180.0, turn_at_s=5.0, turn_s=30.0, speed_mps=12.0, label="turn"),
            P(40.0, speed_mps=17.0, grade_pct=1.0, bumps=2, bump_height_m=0.02, label="back straight"),
            P(40.0, turn_deg=180.0, turn_at_s=5.0, turn_s=30.0, speed_mps=12.0, grade_pct=0.0, label="turn"),
            P(30.0, weave_deg=6.0, weave_period_s=8.0, speed_mps=15.0, label="weave"),
        ]
    return Scenario(name="racetrack", phases=phases, azimuth_deg=90.0, mu=0.9)


def run_one(root: Path, strategy: int, lag_s: float) -> dict:
    from vehnav.ekf.run import load_gnss
    from vehnav.eval.metrics import position_errors
    from vehnav.graph.online import OnlineOptions, run_incremental
    from vehnav.io.drive_dir import read_drive

    drive = read_drive(root, with_truth=False)
    t0, c0 = time.perf_counter(), time.process_time()
    gnss = load_gnss(drive)
    t_gnss, c_gnss = time.perf_counter() - t0, time.process_time() - c0
    node_s = []
    out = {"exception": None}
    try:
        res = run_incremental(drive, strategy, options=OnlineOptions(lag_s=lag_s), gnss=gnss,
                              node_timer=node_s)
    except Exception as exc:  # noqa: BLE001 (the benchmark reports it)
        out["exception"] = f"{type(exc).__name__}: {exc}"
        return out
    info = res.info
    sol = res.filtered
    truth = read_drive(root).truth
    e = position_errors(sol, truth)
    g = (sol.status["gnss_used"] > 0) & (sol.t_gps_s > sol.t_gps_s[0] + 60.0)
    ends = []
    for o in drive.config.outages:
        m = np.nonzero((sol.t_gps_s < o.end_gps_s) & (sol.t_gps_s >= o.start_gps_s))[0]
        if m.size:
            ends.append(float(e.horizontal_m[m[-1]]))
    step_ms = np.asarray(info["step_s"]) * 1e3
    node_ms = np.asarray(node_s) * 1e3
    q = len(step_ms) // 4
    out.update({
        "span_s": info["span_s"], "nodes": info["nodes"], "outages": len(drive.config.outages),
        "step_p50_ms": float(np.percentile(step_ms, 50)), "step_p99_ms": float(np.percentile(step_ms, 99)),
        "step_max_ms": float(step_ms.max()),
        "step_p99_first_quarter_ms": float(np.percentile(step_ms[:q], 99)),
        "step_p99_last_quarter_ms": float(np.percentile(step_ms[-q:], 99)),
        "node_p50_ms": float(np.percentile(node_ms, 50)), "node_p99_ms": float(np.percentile(node_ms, 99)),
        "node_p99_first_quarter_ms": float(np.percentile(node_ms[:len(node_ms) // 4], 99)),
        "node_p99_last_quarter_ms": float(np.percentile(node_ms[-(len(node_ms) // 4):], 99)),
        "loop_s": info["loop_s"], "loop_cpu_s": info["loop_cpu_s"],
        "x_realtime_loop_cpu": info["span_s"] / info["loop_cpu_s"], "gnss_preprocessing_s": t_gnss, "gnss_preprocessing_cpu_s": c_gnss, "total_s": info["wall_s"] + t_gnss,
        "x_realtime_loop": info["span_s"] / info["loop_s"],
        "x_realtime_total": info["span_s"] / (info["wall_s"] + t_gnss),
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
    args = ap.parse_args()
    from vehnav.sim.simulate import simulate

    longest = max(args.minutes)
    sc = racetrack(longest)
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
        print(f"{minutes:4g} min ({r['nodes']} nodes, {r['outages']} outages): step p50 {r['step_p50_ms']:.1f} "
              f"p99 {r['step_p99_ms']:.1f} max {r['step_max_ms']:.1f} ms (p99 first/last quarter "
              f"{r['step_p99_first_quarter_ms']:.1f}/{r['step_p99_last_quarter_ms']:.1f}); per node p50 "
              f"{r['node_p50_ms']:.1f} p99 {r['node_p99_ms']:.1f} ms; loop {r['loop_s']:.1f} s = "
              f"{r['x_realtime_loop']:.0f}x real time (CPU {r['loop_cpu_s']:.1f} s: {r['x_realtime_loop_cpu']:.0f}x); + GNSS preprocessing {r['gnss_preprocessing_s']:.1f} s: "
              f"{r['x_realtime_total']:.0f}x; h RMS with GNSS {r['h_rms_gnss_m'] * 100:.1f} cm "
              f"(max {r['h_max_gnss_m'] * 100:.1f}), fixed {100 * r['fix_rate']:.0f} %, end-of-outage median "
              f"{np.median(r['end_of_outage_m']) if r['end_of_outage_m'] else float('nan'):.2f} m", flush=True)
    out = Path(__file__).resolve().parent / "results"
    out.mkdir(exist_ok=True)
    (out / "incremental_latency.json").write_text(json.dumps(results, indent=2))
    print(f"wrote {out / 'incremental_latency.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
