"""``vehnav evaluate DRIVE SOLUTION.csv [...]``: errors against the drive's truth, the outage
table (end-of-outage and maximum horizontal error), RMS with GNSS, NEES, a plot, and, for a
simulated drive (``truth.toml``), the calibration at the solution's end against the truth
(`vehnav.eval.calibration`; with ``--mode`` and ``--strategy`` also against the WSS model's
optimum, `vehnav.eval.model_fit`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("drive", help="drive directory with truth.csv and the outage windows in drive.toml")
    p.add_argument("solutions", nargs="+", help="solution CSV file(s) written by vehnav solve")
    p.add_argument("--out", "-o", help="directory for evaluation.json and outages.png (default: next to the first solution)")
    p.add_argument("--skip-start-s", type=float, default=60.0, help="initial seconds left out of the with-GNSS statistics (default 60)")
    p.add_argument("--recovery-s", type=float, default=10.0, help="seconds after each outage left out of the with-GNSS statistics (default 10)")
    p.add_argument("--no-plot", action="store_true", help="do not write outages.png")
    p.add_argument("--mode", choices=["ekf", "incremental", "batch"],
                   help="the estimator that wrote the solutions (with --strategy: the calibration against the WSS "
                        "model's optimum too)")
    p.add_argument("--strategy", type=int, choices=[1, 2, 3, 4], help="the strategy of the solutions (with --mode)")


def run(args: argparse.Namespace) -> int:
    from vehnav.eval.calibration import check_at_end
    from vehnav.eval.metrics import position_errors, summarize
    from vehnav.io.drive_dir import read_drive
    from vehnav.io.solution_csv import read_solution_csv

    drive = read_drive(args.drive)
    if drive.truth is None:
        raise SystemExit(f"vehnav evaluate: {args.drive} has no truth.csv")
    if (args.mode is None) != (args.strategy is None):
        raise SystemExit("vehnav evaluate: give --mode and --strategy together (the WSS model's optimum depends on both)")
    truth_toml = Path(args.drive) / "truth.toml"
    model_rows = {}
    if not truth_toml.is_file():
        print(f"{args.drive}: no truth.toml (not a simulated drive): the calibration is not evaluated")
    elif args.mode is not None:
        from vehnav.eval.model_fit import model_truth_for

        model_rows = model_truth_for(drive.truth, truth_toml, drive.config.wheels, args.mode, args.strategy)
    outages = drive.config.outages
    out_dir = Path(args.out) if args.out else Path(args.solutions[0]).resolve().parent
    out_dir.mkdir(parents=True, exist_ok=True)
    report, errors = {}, {}
    for f in args.solutions:
        label = Path(f).stem
        sol = read_solution_csv(f, label=label)
        s = summarize(sol, drive.truth, outages, skip_start_s=args.skip_start_s, recovery_s=args.recovery_s)
        errors[label] = position_errors(sol, drive.truth)
        nees = "n/a" if s.nees_per_axis is None else " ".join(f"{x:.2f}" for x in s.nees_per_axis)
        print(f"{label}: {s.n_epochs} epochs; with GNSS: horizontal RMS {s.rms_horizontal_with_gnss_m * 100:.2f} cm, "
              f"3-D RMS {s.rms_3d_with_gnss_m * 100:.2f} cm, NEES E N U {nees}"
              + (f"; {s.n_outside_truth} epochs outside the truth span (not evaluated)" if s.n_outside_truth else ""))
        for o in s.outages:
            print(f"  outage {o.label:>2s}: end {o.end_error_m:7.3f} m   max {o.max_error_m:7.3f} m")
        report[label] = {"rms_horizontal_with_gnss_m": s.rms_horizontal_with_gnss_m, "rms_3d_with_gnss_m": s.rms_3d_with_gnss_m,
                         "nees_per_axis_enu": s.nees_per_axis, "n_epochs": s.n_epochs,
                         "outages": [o.__dict__ for o in s.outages]}
        cal = check_at_end(sol, drive.truth, truth_toml, model_rows) if truth_toml.is_file() else None
        if cal is None and truth_toml.is_file():
            print("  no calibration columns in this solution (e.g. rtk, or strategy 1 without them)")
        if cal is not None:
            print(f"  calibration at t = {cal.t_gps_s:.1f} s, (estimate - truth) / sigma:")
            for name, z in cal.z.items():
                print(f"    {name:22s} {z:+8.2f}   (error {cal.error[name]:+.3e})")
            report[label]["calibration"] = {"t_gps_s": cal.t_gps_s, "z": cal.z, "error": cal.error}
    (out_dir / "evaluation.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {out_dir / 'evaluation.json'}")
    if outages and not args.no_plot:
        from vehnav.eval.report import plot_outages
        print(f"wrote {plot_outages(errors, drive.truth, outages, out_dir / 'outages.png')}")
    return 0
