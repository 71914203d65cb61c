"""The ``vehnav`` command: ``demo | simulate | solve | evaluate | bench | import``.

Each subcommand is a module of this package with ``add_arguments(parser)`` and
``run(args) -> int``: `vehnav.cli.demo`, `vehnav.cli.simulate`, `vehnav.cli.solve`,
`vehnav.cli.evaluate`, `vehnav.cli.bench`, `vehnav.cli.importer` (``import``). A subcommand's module is imported only when it
runs, so ``vehnav --help`` imports nothing heavy. argparse lives only in this package.
"""

from __future__ import annotations

import argparse
import os
import sys

# name -> one-line help (the module is vehnav.cli.<name>)
COMMANDS: dict[str, str] = {
    "demo": "simulate the paper's drive (shortened), run the estimators, print the outage table",
    "simulate": "write a simulated drive directory (the paper's scenario or a TOML scenario)",
    "solve": "estimate a drive's trajectory: --mode rtk | ekf | incremental | batch",
    "evaluate": "compare a solution with a drive's truth: errors, outage table, NEES, plots",
    "bench": "simulate seeds, run the modes and strategies, print and save the Table 2 comparison",
    "import": "write a drive directory from another format: rtklib-pos | imu-csv | comma2k19 | gnss-imu",
}
# a command whose module is not vehnav.cli.<name> ("import" is a Python keyword)
MODULES: dict[str, str] = {"import": "importer"}


def _top_parser() -> argparse.ArgumentParser:
    from vehnav import __version__

    p = argparse.ArgumentParser(
        prog="vehnav",
        description="Tightly coupled GNSS/INS/vehicle-sensor navigation (factor graph on GTSAM, iSAM2, and the "
                    "paper's Kalman filter).",
        epilog="Run 'vehnav COMMAND --help' for a command's options.")
    p.add_argument("--version", action="version", version=f"vehnav {__version__}")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error (first argument)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        sub.add_parser(name, help=help_text)
    return p


class UsageError(ValueError):
    """A command-line argument that is not usable (printed as one line, exit status 2)."""


def single_threaded_blas() -> None:
    """One OpenBLAS thread unless the environment says otherwise (before numpy is
    imported): vehnav's numpy work is 3x3 to ~100x100 matrices, where BLAS threads only
    spin (docs/design.md, "Speed"). GTSAM's own linear algebra (Eigen) is not affected."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main(argv: list[str] | None = None) -> int:
    import importlib

    single_threaded_blas()
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv[:1]
    if debug:
        argv = argv[1:]
    top = _top_parser()
    if not argv or argv[0].startswith("-") or argv[0] not in COMMANDS:
        top.parse_args(argv)  # prints help / version / a usage error, and exits
        top.print_help()      # no command given
        return 2
    name, rest = argv[0], argv[1:]
    parser = argparse.ArgumentParser(prog=f"vehnav {name}", description=COMMANDS[name])
    module = importlib.import_module(f"vehnav.cli.{MODULES.get(name, name)}")
    module.add_arguments(parser)
    args = parser.parse_args(rest)
    try:
        return int(module.run(args) or 0)
    except input_errors() as exc:
        if debug:
            raise
        print(f"vehnav: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:                            # the output piped into `head` and closed
        return 1
    except Exception as exc:                           # an estimation failure (or a bug)
        if debug:
            raise
        print(f"vehnav {name}: failed: {type(exc).__name__}: {exc} (run 'vehnav --debug {name} ...' for the "
              "traceback)", file=sys.stderr)
        return 1


def input_errors() -> tuple[type, ...]:
    """The exceptions that report a problem with the user's input (file, line, what was
    expected): printed as one line, exit status 2 (``vehnav --debug ...`` shows the traceback)."""
    from vehnav.api import SolveInputError
    from vehnav.config import ConfigError
    from vehnav.eval.evaluate import EvaluationError
    from vehnav.gnss.ephemeris import EphemerisError
    from vehnav.io.csvtable import DriveFormatError
    from vehnav.io.importers.errors import ImportInputError
    from vehnav.io.output_dir import OutputError
    from vehnav.io.rinex import RinexError
    from vehnav.sim.scenario import ScenarioError

    return (UsageError, ConfigError, DriveFormatError, RinexError, EphemerisError, ScenarioError, OutputError,
            EvaluationError, SolveInputError, ImportInputError)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
