"""``vehnav solve``: one argument set for every estimator; each mode's module runs it.

Modes: ``rtk`` (GNSS only, `vehnav.gnss.rtk`), ``ekf`` (the paper's filter, `vehnav.ekf.cli`),
``incremental`` (iSAM2) and ``batch`` (`vehnav.graph.cli`; with ``--rover --base --nav`` and no
drive: the GNSS-only batch graph, `vehnav.graph.batch_gnss`).
"""

from __future__ import annotations

import argparse

from vehnav.cli import import_optional, not_implemented

MODES = {
    "rtk": ("vehnav.gnss.rtk", 4),
    "ekf": ("vehnav.ekf.cli", 5),
    "batch": ("vehnav.graph.cli", 6),
    "incremental": ("vehnav.graph.online", 7),
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("drive", nargs="?", help="drive directory (drive.toml, CSV streams, RINEX)")
    p.add_argument("--mode", required=True, choices=list(MODES), help="estimator")
    p.add_argument("--strategy", type=int, choices=[1, 2, 3, 4], default=1,
                   help="the paper's integration strategy: 1 GPS/INS, 2 +GL/YRS/WSS with two non-holonomic "
                        "constraints, 3 +lateral velocity from GL/YRS, 4 +WSS decomposed by side slip (default 1)")
    p.add_argument("--out", "-o", default=None, help="output directory (default: DRIVE/solution-MODE-sN)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress display")
    from vehnav.gnss import rtk  # light: its heavy imports are inside its functions

    rtk.add_arguments(p)  # --rover --base --nav (default: the drive's RINEX files), --rtk-mode, ...


def run(args: argparse.Namespace) -> int:
    module_name, issue = MODES[args.mode]
    if args.mode == "rtk":
        from pathlib import Path

        from vehnav.gnss import rtk

        if args.drive is not None:
            _rtk_from_drive(args)
        if args.out is None:
            args.out = Path("out/rtk.csv")
        return int(rtk.run(args) or 0)
    module = import_optional(module_name)
    if module is None or not hasattr(module, "run_solve"):
        return not_implemented(f"vehnav solve --mode {args.mode}", issue)
    gnss_files = args.mode == "batch" and getattr(args, "rover", None) is not None
    if args.drive is None and args.mode != "rtk" and not gnss_files:
        raise SystemExit(f"vehnav solve --mode {args.mode}: a drive directory is required"
                         + (" (or --rover/--base/--nav: GNSS-only batch)" if args.mode == "batch" else ""))
    return int(module.run_solve(args) or 0)


def _rtk_from_drive(args: argparse.Namespace) -> None:
    """For ``--mode rtk DRIVE``: take the RINEX files and base position from the drive."""
    from pathlib import Path

    from vehnav.io.drive_dir import read_drive

    drive = read_drive(args.drive, with_truth=False)
    for name in ("rover", "base", "nav"):
        if getattr(args, name, None) is None:
            setattr(args, name, getattr(drive, {"rover": "rover_obs", "base": "base_obs", "nav": "nav"}[name]))
    if getattr(args, "base_pos", None) is None and drive.config.gnss and drive.config.gnss.base_ecef_m:
        args.base_pos = list(drive.config.gnss.base_ecef_m)
    if args.out is None:
        args.out = Path(args.drive) / "solution-rtk.csv"
