"""``vehnav solve``: one argument set for every estimator, through `vehnav.api.solve`.

Modes ``ekf``, ``incremental`` and ``batch`` on a drive directory write ``solution.csv``,
``track.geojson``, ``info.json`` and ``options.toml`` (the exact options used) into
``--out`` (default ``DRIVE/solution-MODE-sN``); the incremental mode with
``[estimator.incremental] smoothed = true`` also writes ``solution-smoothed.csv`` (each node
as it left the fixed-lag window). ``--options
FILE.toml`` overrides the drive's ``[estimator]`` tables key by key. ``rtk`` is the
GNSS-only RTK solver (`vehnav.gnss.rtk`); ``batch`` with ``--rover --base --nav`` and no
drive is the GNSS-only batch graph (`vehnav.graph.batch_gnss`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from vehnav.cli import UsageError

MODES = ("rtk", "ekf", "incremental", "batch")


def _strategy(text: str):
    """argparse type of ``--strategy`` (`vehnav.strategies.parse`)."""
    from vehnav.strategies import parse

    try:
        return parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("drive", nargs="?", help="drive directory (drive.toml, CSV streams, RINEX)")
    p.add_argument("--mode", required=True, choices=MODES, help="estimator")
    p.add_argument("--strategy", type=_strategy, default=1, metavar="{1,2,3,4,5,nhc,nhc+wheels,nhc+speed}",
                   help="the paper's integration strategy: 1 GPS/INS, 2 +GL/YRS/WSS with two non-holonomic "
                        "constraints, 3 +lateral velocity from GL/YRS, 4 +WSS decomposed by side slip; or the "
                        "constraints from the sensors present: nhc (IMU alone: NHC, ZUPT/ZARU), nhc+wheels "
                        "(+ the wheel speeds, no GL/YRS), nhc+speed (+ one vehicle speed, speed.csv) (default 1)")
    p.add_argument("--options", metavar="FILE.toml", default=None,
                   help="estimator options: [estimator] tables over the drive's (see docs/options.md)")
    p.add_argument("--gnss", choices=("auto", "tight", "loose"), default=None,
                   help="GNSS coupling: tight (DD from the RINEX files), loose (gnss_fix.csv), auto (loose when "
                        "the drive has gnss_fix.csv and no RINEX); default: [estimator.gnss] coupling")
    p.add_argument("--out", "-o", default=None, help="output directory (default: DRIVE/solution-MODE-sN)")
    p.add_argument("--force", action="store_true",
                   help="replace a --out directory that holds another estimator's or strategy's solution")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress display")
    p.add_argument("--no-checks", action="store_true",
                   help="skip the checks against the drive's own GNSS (base position, time offsets, sensor units "
                        "and wheel speeds against the Doppler motion; vehnav.io.gnss_plausibility)")
    from vehnav.cli.gnss_only import add_rtk_arguments

    add_rtk_arguments(p)  # --rover --base --nav (default: the drive's RINEX files), --rtk-mode, ...


def progress_bar(stream=sys.stderr):
    """A `vehnav.api.Progress` that draws one updating line: fraction, message, elapsed, ETA."""
    t0 = time.perf_counter()

    def show(frac: float, message: str) -> None:
        el = time.perf_counter() - t0
        eta = el / frac * (1 - frac) if frac > 0 else float("nan")
        end = "\n" if frac >= 1.0 else ""
        stream.write(f"\r{message[:60]:60s} {100 * frac:5.1f} %  {el:6.1f} s elapsed, ETA {eta:5.1f} s" + end)
        stream.flush()
    return show


def run(args: argparse.Namespace) -> int:
    if args.mode == "rtk":
        return _run_rtk(args)
    if args.mode == "batch" and args.drive is None and getattr(args, "rover", None) is not None:
        from vehnav.cli.gnss_only import run_batch_files

        return run_batch_files(args)              # GNSS-only: the RTK solver's files, the batch graph
    if args.drive is None:
        raise UsageError(f"--mode {args.mode}: a drive directory is required"
                         + (" (or --rover/--base/--nav: GNSS-only batch)" if args.mode == "batch" else ""))

    from vehnav.api import solve
    from vehnav.io.drive_dir import read_drive
    from vehnav.options import Options

    drive = read_drive(args.drive, with_truth=False, imu_gaps="allow")   # solve splits at IMU gaps
    opts = Options.from_toml(args.options, base=drive.config.estimator) if args.options else drive.config.estimator
    if getattr(args, "gnss", None) is not None:
        import dataclasses

        opts = dataclasses.replace(opts, gnss=dataclasses.replace(opts.gnss, coupling=args.gnss))
    from vehnav.io.output_dir import check_target, locked

    from vehnav.strategies import label

    out = Path(args.out) if args.out else Path(args.drive) / f"solution-{args.mode}-{label(args.strategy)}"
    check_target(out, args.mode, args.strategy, force=getattr(args, "force", False))   # before the work
    with locked(out):                              # one run per output directory
        res = solve(drive, args.mode, args.strategy, opts, progress=None if args.quiet else progress_bar(),
                    checks=not getattr(args, "no_checks", False))
        csv_path = res.write(out, lock=False)
    print(f"{res.summary()} -> {csv_path}")
    return 0


def _run_rtk(args: argparse.Namespace) -> int:
    """``--mode rtk [DRIVE]``: the RINEX files and base position default to the drive's."""
    from vehnav.cli.gnss_only import run_rtk

    if args.drive is not None:
        from vehnav.io.drive_dir import read_drive

        drive = read_drive(args.drive, with_truth=False, imu_gaps="allow")   # rtk: the IMU is not used
        for name, attr in (("rover", "rover_obs"), ("base", "base_obs"), ("nav", "nav")):
            if getattr(args, name, None) is None:
                setattr(args, name, getattr(drive, attr))
        if getattr(args, "base_pos", None) is None and drive.config.gnss and drive.config.gnss.base_ecef_m:
            args.base_pos = list(drive.config.gnss.base_ecef_m)
        if args.out is None:
            args.out = Path(args.drive) / "solution-rtk.csv"
    if args.out is None:
        args.out = Path("out/rtk.csv")
    return int(run_rtk(args) or 0)
