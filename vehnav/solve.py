"""``vehnav solve``: one argument set for every estimator; each mode's module runs it.

Modes: ``rtk`` (GNSS only, `vehnav.gnss.rtk`), ``ekf`` (the paper's filter, `vehnav.ekf.cli`),
``incremental`` (iSAM2) and ``batch`` (`vehnav.graph.cli`).
"""

from __future__ import annotations

import argparse

from vehnav.cli import import_optional, not_implemented

MODES = {
    "rtk": ("vehnav.gnss.rtk", 4),
    "ekf": ("vehnav.ekf.cli", 5),
    "batch": ("vehnav.graph.cli", 6),
    "incremental": ("vehnav.graph.cli", 7),
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("drive", nargs="?", help="drive directory (drive.toml, CSV streams, RINEX)")
    p.add_argument("--mode", required=True, choices=list(MODES), help="estimator")
    p.add_argument("--strategy", type=int, choices=[1, 2, 3, 4], default=1,
                   help="the paper's integration strategy: 1 GPS/INS, 2 +GL/YRS/WSS with two non-holonomic "
                        "constraints, 3 +lateral velocity from GL/YRS, 4 +WSS decomposed by side slip (default 1)")
    p.add_argument("--out", "-o", default=None, help="output directory (default: DRIVE/solution-MODE-sN)")
    p.add_argument("--rover", help="rtk without a drive directory: rover RINEX observation file")
    p.add_argument("--base", help="rtk without a drive directory: base RINEX observation file")
    p.add_argument("--nav", help="rtk without a drive directory: RINEX GPS navigation file")
    p.add_argument("--static", action="store_true", help="rtk: one static position for the whole file")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress display")


def run(args: argparse.Namespace) -> int:
    module_name, issue = MODES[args.mode]
    module = import_optional(module_name)
    if module is None or not hasattr(module, "run_solve"):
        return not_implemented(f"vehnav solve --mode {args.mode}", issue)
    if args.drive is None and args.mode != "rtk":
        raise SystemExit(f"vehnav solve --mode {args.mode}: a drive directory is required")
    return int(module.run_solve(args) or 0)
