"""``vehnav evaluate DRIVE SOLUTION.csv [...]``: errors against the drive's truth (or, without
truth.csv, against its gnss_fix.csv: a real drive's RTK fixes), the outage
table (end-of-outage and maximum horizontal error), RMS with GNSS, NEES, a plot, and, for a
simulated drive (``truth.toml``), the calibration at the solution's end against the truth
(`vehnav.eval.calibration`; with ``--mode`` and ``--strategy`` also against the WSS model's
optimum, `vehnav.eval.model_fit`; by default the estimator, strategy and options of each
solution's sidecar files). The work is `vehnav.eval.evaluate.evaluate`."""

from __future__ import annotations

import argparse

from vehnav.cli import UsageError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("drive", help="drive directory with truth.csv (else its gnss_fix.csv is the reference) and the "
                                 "outage windows in drive.toml")
    p.add_argument("solutions", nargs="+", help="solution CSV file(s) written by vehnav solve")
    p.add_argument("--out", "-o", help="directory for evaluation.json and outages.png (default: next to the first solution)")
    p.add_argument("--skip-start-s", type=float, default=None,
                   help="initial seconds left out of the with-GNSS statistics (default 60, or a quarter of a shorter drive)")
    p.add_argument("--recovery-s", type=float, default=10.0, help="seconds after each outage left out of the with-GNSS statistics (default 10)")
    p.add_argument("--no-plot", action="store_true", help="do not write outages.png")
    p.add_argument("--mode", choices=["ekf", "incremental", "batch"],
                   help="the estimator that wrote the solutions (with --strategy: the calibration against the WSS "
                        "model's optimum too; default: each solution's info.json and options.toml)")
    from vehnav.cli.solve import _strategy

    p.add_argument("--strategy", type=_strategy, metavar="{1,2,3,4,5,nhc,nhc+wheels,nhc+speed}",
                   help="the strategy of the solutions (with --mode)")


def run(args: argparse.Namespace) -> int:
    from vehnav.eval.evaluate import evaluate

    if (args.mode is None) != (args.strategy is None):
        raise UsageError("give --mode and --strategy together (the WSS model's optimum depends on both)")
    evaluate(args.drive, args.solutions, args.out, skip_start_s=args.skip_start_s, recovery_s=args.recovery_s,
             plot=not args.no_plot, mode=args.mode, strategy=args.strategy)
    return 0
