"""Benchmark (issue 6): the batch smoother's position NEES seed by seed, against the DD
covariance's averaging window (`vehnav.options.GnssOptions.smoother_averaging_window_s`, 10 s), on
simulated paper drives (held-out seeds: the bench uses 1-10).

    python benchmarks/batch_nees_seeds.py --seeds 11 12 13 14 15 16 --windows 10 15 20 [--work DIR] [--ekf]

Per seed and window: the NEES per axis (E N U) over the epochs with GNSS after the first
60 s, the RMS with GNSS, the ambiguities fixed and the mean error, its standard deviation and
the median sigma per axis, to tell a covariance that is too small from one that is too
large; ``--ekf`` adds the filter's NEES (its window is its own). Writes
``benchmarks/results/batch_nees_seeds.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
from vehnav.io.output_dir import write_text  # a temporary name, renamed when complete


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="+", default=[11, 12, 13, 14, 15, 16])
    ap.add_argument("--windows", type=float, nargs="+", default=[10.0])
    ap.add_argument("--strategy", type=int, default=1)
    ap.add_argument("--ekf", action="store_true")
    ap.add_argument("--work", default="/tmp/vehnav-nees-seeds")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "batch_nees_seeds.json"))
    a = ap.parse_args(argv)
    from vehnav.cli import single_threaded_blas

    single_threaded_blas()
    from vehnav.eval.metrics import in_any_outage, position_errors, summarize
    from vehnav.graph.smoother import solve_batch
    from vehnav.io.drive_dir import read_drive, read_truth
    from vehnav.sim.simulate import simulate_paper

    results = {}
    for seed in a.seeds:
        root = Path(a.work) / f"seed{seed}"
        if not (root / "drive.toml").exists():
            root = Path(simulate_paper(root, seed))
        drive = read_drive(root, with_truth=False)
        truth = read_truth(root / drive.config.files.truth)
        outages = drive.config.outages
        if a.ekf:
            from vehnav.ekf.run import run_ekf

            sol, _ = run_ekf(drive, a.strategy)
            s = summarize(sol, truth, outages, skip_start_s=60.0, recovery_s=10.0)
            results[f"seed{seed}/ekf"] = {"nees_enu": list(s.nees_per_axis)}
            print(f"seed {seed} EKF: NEES E N U " + " ".join(f"{x:.2f}" for x in s.nees_per_axis), flush=True)
        for w in a.windows:
            opts = drive.config.estimator
            opts = dataclasses.replace(opts, gnss=dataclasses.replace(opts.gnss, smoother_averaging_window_s=w))
            sol, info = solve_batch(drive, a.strategy, options=opts)
            s = summarize(sol, truth, outages, skip_start_s=60.0, recovery_s=10.0)
            e = position_errors(sol, truth)
            m = ~in_any_outage(e.t_gps_s, outages) & (e.t_gps_s > e.t_gps_s[0] + 60.0)
            en, sg = e.enu_m[m], e.sigma_enu_m[m]
            r = {"nees_enu": list(s.nees_per_axis), "rms_with_gnss_m": s.rms_horizontal_with_gnss_m,
                 "n_fixed": info["n_fixed"], "n_ambiguities": info["n_ambiguities"],
                 "mean_error_mm": (1e3 * en.mean(0)).tolist(), "std_error_mm": (1e3 * en.std(0)).tolist(),
                 "median_sigma_mm": (1e3 * np.median(sg, 0)).tolist()}
            results[f"seed{seed}/window{w:g}"] = r
            print(f"seed {seed} window {w:g} s: NEES E N U " + " ".join(f"{x:.2f}" for x in r["nees_enu"])
                  + f"; fixed {r['n_fixed']}/{r['n_ambiguities']}; error std E N U "
                  + " ".join(f"{x:.1f}" for x in r["std_error_mm"]) + " mm, median sigma "
                  + " ".join(f"{x:.1f}" for x in r["median_sigma_mm"]) + " mm", flush=True)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text(out, json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
