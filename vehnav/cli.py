"""The ``vehnav`` command: ``demo | simulate | solve | evaluate | bench``.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``run(args) -> int``; this file only names them. Modules are imported when their
subcommand runs (two-phase parsing), so ``vehnav --help`` imports nothing heavy.
A subcommand whose module does not exist yet exits with status 2 and says so.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# name -> (module, one-line help, issue that builds it)
COMMANDS: dict[str, tuple[str, str, int]] = {
    "demo": ("vehnav.demo", "simulate the paper's drive (shortened), run the estimators, print the outage table", 7),
    "simulate": ("vehnav.sim.cli", "write a simulated drive directory (the paper's scenario or a TOML scenario)", 3),
    "solve": ("vehnav.solve", "estimate a drive's trajectory: --mode rtk | ekf | incremental | batch", 5),
    "evaluate": ("vehnav.eval.cli", "compare a solution with a drive's truth: errors, outage table, NEES, plots", 5),
    "bench": ("vehnav.bench", "simulate seeds, run the modes and strategies, print and save the Table 2 comparison", 7),
}
NOT_IMPLEMENTED = 2


def _top_parser() -> argparse.ArgumentParser:
    from vehnav import __version__

    p = argparse.ArgumentParser(
        prog="vehnav",
        description="Tightly coupled GNSS/INS/vehicle-sensor navigation (factor graph on GTSAM, iSAM2, and the "
                    "paper's Kalman filter).",
        epilog="Run 'vehnav COMMAND --help' for a command's options.")
    p.add_argument("--version", action="version", version=f"vehnav {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text, _) in COMMANDS.items():
        sub.add_parser(name, help=help_text)
    return p


def import_optional(module: str):
    """Import ``module``; None when that module itself does not exist (not yet built).
    An ImportError from *inside* an existing module is a real error and propagates."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is not None and (module == exc.name or module.startswith(exc.name + ".")):
            return None
        raise


def not_implemented(prog: str, issue: int) -> int:
    print(f"{prog}: not implemented yet (issue {issue}).", file=sys.stderr)
    return NOT_IMPLEMENTED


def single_threaded_blas() -> None:
    """One OpenBLAS thread unless the environment says otherwise (before numpy is
    imported). vehnav's numpy work is 3x3 to ~100x100 matrices, where BLAS threads only
    spin: on this 2-core machine under load the batch S4 30-min drive took 30.3 s CPU with
    the default threads and 26.5 s with one (`benchmarks/batch_drive_time.py`), its
    marginals 4.2 -> 1.1 s. GTSAM's own linear algebra (Eigen) is not affected."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main(argv: list[str] | None = None) -> int:
    single_threaded_blas()
    argv = list(sys.argv[1:] if argv is None else argv)
    top = _top_parser()
    if not argv or argv[0].startswith("-") or argv[0] not in COMMANDS:
        top.parse_args(argv)  # prints help / version / a usage error, and exits
        top.print_help()      # no command given
        return NOT_IMPLEMENTED
    name, rest = argv[0], argv[1:]
    module_name, help_text, issue = COMMANDS[name]
    parser = argparse.ArgumentParser(prog=f"vehnav {name}", description=help_text)
    module = import_optional(module_name)
    if module is None:
        parser.epilog = f"Not implemented yet (issue {issue})."
        parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
        parser.parse_args(rest)  # --help still works
        return not_implemented(f"vehnav {name}", issue)
    module.add_arguments(parser)
    args = parser.parse_args(rest)
    return int(module.run(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
