"""``vehnav demo`` (``make demo``): simulate the paper's drive for one seed, shortened so the
whole run fits in a few minutes on two cores, run every estimator mode
(ekf, incremental, batch, through `vehnav.api.solve`) for the paper's four strategies and vehnav's adaptive S5 on the same data, and print the
outage table (the paper's Table 2 layout, with the published values beside it) and the
path of the report. ``vehnav bench`` runs the full drive over many seeds.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vehnav.cli import UsageError

DEFAULT_DURATION_S = 360.0   # static alignment, the GNSS-aided warm-up loop, and outage 1


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", "-o", default="demo-out", help="output directory (default ./demo-out)")
    p.add_argument("--seed", type=int, default=1, help="simulation seed (default 1)")
    p.add_argument("--duration-s", type=float, default=DEFAULT_DURATION_S,
                   help=f"length of the simulated drive [s] (default {DEFAULT_DURATION_S:.0f}: up to the end of "
                        "outage 1; the full paper drive is about 1070 s)")
    p.add_argument("--modes", default="ekf,incremental,batch", help="modes to run (default: all built ones)")
    p.add_argument("--strategies", default="1,2,3,4,5", help="strategies (default 1,2,3,4,5)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress display")


def run(args: argparse.Namespace) -> int:
    from vehnav.bench import MODES, Progress, run_bench

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in MODES]
    if bad or not modes:
        raise UsageError(f"--modes {args.modes}: choose from {', '.join(MODES)}")
    strategies = [int(s) for s in args.strategies.split(",")]
    out = Path(args.out)
    res = run_bench([args.seed], modes, strategies, out, duration_s=args.duration_s, progress=Progress(args.quiet))
    print()
    print((out / "report.md").read_text())
    print(f"report: {res['report']}")
    return 0
