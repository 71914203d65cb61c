"""``vehnav fleet``: solve many drives with one mode and strategy on a Dask cluster, resumable,
with one summary ``OUT/fleet.csv`` (the work is `vehnav.fleet.run_fleet`)."""

from __future__ import annotations

import argparse

from vehnav.cli import UsageError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("drives", nargs="+", metavar="DRIVES",
                   help="drive directories, globs (quote them: 'drives/*') or text files listing drive "
                        "directories one per line (relative to the file; # comments)")
    p.add_argument("--mode", required=True, choices=["ekf", "incremental", "batch"], help="estimator")
    from vehnav.cli.solve import _strategy

    p.add_argument("--strategy", type=_strategy, default=1, metavar="{1,2,3,4,5,nhc,nhc+wheels,nhc+speed}",
                   help="the integration strategy (default 1)")
    p.add_argument("--out", "-o", required=True,
                   help="output directory: OUT/<drive name>/ per drive (the layout of 'vehnav solve') and "
                        "OUT/fleet.csv")
    p.add_argument("--options", metavar="FILE.toml", default=None,
                   help="estimator options: [estimator] tables over each drive's (see docs/options.md)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="an existing Dask scheduler (default: a local cluster on this machine)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--force", action="store_true",
                   help="re-run drives whose output is complete, and replace another mode's or strategy's")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress display")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from vehnav.fleet import ClusterSpec, DaskEngine, FleetProgress, find_drives, run_fleet, summary
    from vehnav.fleet.run import check_fleet

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: expected a whole number of worker processes >= 1")
    if args.workers is not None and args.scheduler:
        raise UsageError("--workers is the local cluster's; an existing cluster (--scheduler) has its own workers")
    drives = find_drives(args.drives)
    check_fleet(args.mode, args.strategy, Path(args.out), args.options)     # before the cluster starts
    progress = FleetProgress(len(drives), quiet=args.quiet)
    with DaskEngine(ClusterSpec(scheduler=args.scheduler, n_workers=args.workers)) as engine:
        progress.say(f"fleet: {len(drives)} drive{'s' if len(drives) != 1 else ''}, {args.mode} strategy {args.strategy}, on {engine.description}"
                     + (f"; dashboard {engine.dashboard_link}" if engine.dashboard_link else ""))
        rows = run_fleet(drives, args.mode, args.strategy, args.out, engine, options_file=args.options,
                         force=args.force, progress=progress)
    print(f"{summary(rows)} -> {Path(args.out) / 'fleet.csv'}")
    return 1 if any(r["status"] == "failed" for r in rows) else 0
