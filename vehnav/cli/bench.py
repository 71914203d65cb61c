"""``vehnav bench``: simulate seeds, run modes x strategies through `vehnav.api.solve`, print
and save the Table 2 comparison (the work is `vehnav.bench.run_bench`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from vehnav.cli import UsageError


def parse_seeds(text: str) -> list[int]:
    """'1-10' or '1,3,5' or '4' -> list of ints."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = part.split("-")
                out += list(range(int(a), int(b) + 1))
            elif part:
                out.append(int(part))
        except ValueError:
            raise argparse.ArgumentTypeError(f"seeds {text!r}: expected e.g. 1-10 or 1,3,5") from None
    if not out:
        raise argparse.ArgumentTypeError(f"no seeds in {text!r}")
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=parse_seeds, default=[1], help="seeds, e.g. 1-10 or 1,2,5 (default 1)")
    p.add_argument("--modes", default="ekf,incremental,batch", help="comma-separated modes (default all three)")
    p.add_argument("--strategies", default="1,2,3,4,5", help="comma-separated strategies (default 1,2,3,4,5)")
    p.add_argument("--duration-s", type=float, default=None, help="shortened scenario length (default: the full drive)")
    p.add_argument("--options", metavar="FILE.toml", default=None,
                   help="estimator options for every run: [estimator] tables (default: the simulated drives')")
    p.add_argument("--out", "-o", default="bench-out", help="output directory (default ./bench-out)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress display")
    p.add_argument("--jobs", "-j", type=int, default=1,
                   help="seeds run on a local Dask cluster of this many worker processes, the engine of "
                        "'vehnav fleet' (default 1: one after the other, no Dask)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run the seeds on an existing Dask cluster (its workers must reach --out)")
    p.add_argument("--no-wheel-slip", action="store_true",
                   help="simulate wheel speeds without tyre longitudinal slip (the paper's WSS model): a "
                        "diagnostic that separates the estimators from the slip the paper does not model")


def run(args: argparse.Namespace) -> int:
    from vehnav.bench import MODES, Progress, run_bench

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in MODES]
    if bad:
        raise UsageError(f"unknown mode(s) {', '.join(bad)}; choose from {', '.join(MODES)}")
    if args.jobs < 1:
        raise UsageError(f"--jobs {args.jobs}: expected a whole number of worker processes >= 1")
    try:
        strategies = [int(s) for s in args.strategies.split(",")]
    except ValueError:
        strategies = []
    if not strategies or any(s not in (1, 2, 3, 4, 5) for s in strategies):
        raise UsageError(f"--strategies {args.strategies}: strategies are 1, 2, 3, 4, 5")
    options = None
    if args.options:
        from vehnav.options import Options

        options = Options.from_toml(args.options)
    out = Path(args.out)
    results = run_bench(args.seeds, modes, strategies, out, duration_s=args.duration_s, progress=Progress(args.quiet),
                        jobs=args.jobs, simulator_name="paper-no-wheel-slip" if args.no_wheel_slip else "paper",
                        options=options, scheduler=args.scheduler)
    print((out / "report.md").read_text())
    print(f"report: {results['report']}")
    return 0
