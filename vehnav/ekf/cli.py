"""``vehnav solve DRIVE --mode ekf --strategy N``: the paper's filter on a drive directory.

Writes ``solution.csv`` (`vehnav.io.solution_csv.write_solution_csv`: position, velocity,
attitude, their sigmas, the calibration states with sigmas, fix status) and
``track.geojson`` into ``--out`` (default ``DRIVE/solution-ekf-sN``), and prints a
one-line summary; a progress line on stderr unless ``--quiet``.

`solve_drive(drive, strategy, progress=None)` is the estimator contract of `vehnav.bench`.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from vehnav.ekf.run import run_ekf
from vehnav.solution import Solution


def _progress_bar(label: str, stream=sys.stderr):
    t0 = time.perf_counter()

    def show(frac: float) -> None:
        el = time.perf_counter() - t0
        eta = el / frac * (1 - frac) if frac > 0 else float("nan")
        end = "\n" if frac >= 1.0 else ""
        stream.write(f"\r{label} {100 * frac:5.1f} %  {el:6.1f} s elapsed, ETA {eta:5.1f} s" + end)
        stream.flush()
    return show


def solve_drive(drive, strategy: int, progress=None) -> Solution:
    """Run the EKF on a `Drive` read without truth (`vehnav.bench` contract).

    ``progress``: None, or a callable taking a message string.
    """
    cb = None
    if progress is not None:
        def cb(frac):
            if frac >= 1.0 or int(frac * 10) != int((frac - 1e-9) * 10):
                progress(f"  ekf S{strategy}: {100 * frac:.0f} %")
    sol, _ = run_ekf(drive, strategy, progress=cb)
    return sol


def run_solve(args) -> int:
    from vehnav.io.drive_dir import read_drive
    from vehnav.io.solution_csv import write_geojson_track, write_solution_csv

    root = Path(args.drive)
    drive = read_drive(root, with_truth=False)
    out = Path(args.out) if args.out else root / f"solution-ekf-s{args.strategy}"
    out.mkdir(parents=True, exist_ok=True)
    prog = None if args.quiet else _progress_bar(f"ekf S{args.strategy}")
    sol, info = run_ekf(drive, args.strategy, progress=prog)
    csv_path = write_solution_csv(sol, out / "solution.csv")
    gnss = sol.status["gnss_used"] > 0
    props = {"mode": "ekf", "strategy": int(args.strategy)}
    tracks = {f"ekf strategy {args.strategy}": sol.r_e}
    for o in drive.config.outages:
        m = (sol.t_gps_s >= o.start_gps_s) & (sol.t_gps_s <= o.end_gps_s)
        if m.sum() >= 2:
            tracks[f"outage {o.label or ''}".strip()] = sol.r_e[m]
    write_geojson_track(out / "track.geojson", tracks, props)
    fixed = float(np.mean(sol.status["fix"] == 2))
    info.update({"solution_csv": str(csv_path), "fixed_fraction": fixed, "n_rows": int(sol.t_gps_s.size),
                 "gnss_update_fraction_of_rows": float(gnss.mean())})
    (out / "info.json").write_text(json.dumps(info, indent=2, default=float))
    print(f"ekf strategy {args.strategy}: {sol.t_gps_s.size} epochs over {info['span_s']:.0f} s, "
          f"{info['x_realtime']:.1f}x real time, init {info['mode']}, ambiguities fixed {100 * fixed:.0f} % "
          f"of the time -> {csv_path}")
    return 0
