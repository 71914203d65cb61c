"""``vehnav import FORMAT SRC OUT [--settings FILE.toml] [--force] [--print-settings]``:
write a drive directory from another format (`vehnav.io.importers`)."""

from __future__ import annotations

import argparse
import importlib
import time

from vehnav.cli import UsageError


def add_arguments(p: argparse.ArgumentParser) -> None:
    from vehnav.io.importers import FORMATS

    p.add_argument("format", choices=list(FORMATS), help="input format")
    p.add_argument("src", nargs="?", help="the input: a .pos file, an IMU CSV, a comma2k19 segment or a GNSS_IMU folder")
    p.add_argument("out", nargs="?", help="drive directory to write (replaced whole; an existing import needs --force)")
    p.add_argument("--settings", help="import settings TOML (imu-csv: required; others: overrides; an import.toml "
                                      "written by an earlier import is a complete one)")
    p.add_argument("--force", action="store_true", help="replace an earlier import in OUT")
    p.add_argument("--print-settings", action="store_true", help="print the format's settings with their defaults and exit")
    p.add_argument("-q", "--quiet", action="store_true", help="print only the last line")


def run(args: argparse.Namespace) -> int:
    from vehnav.io.importers import FORMATS
    from vehnav.io.importers.settings import settings_toml
    from vehnav.io.importers.write import write_imported

    module = importlib.import_module(FORMATS[args.format])
    if args.print_settings:
        schema = module.SCHEMA
        values = {t: {k: s.default for k, s in keys.items()} for t, keys in schema.items()}
        print(settings_toml(schema, values, f"vehnav import {args.format} settings (defaults; keys marked "
                                            "'not set' are optional unless the format needs them)"), end="")
        return 0
    if not args.src or not args.out:
        raise UsageError(f"vehnav import {args.format} needs SRC and OUT (or --print-settings)")
    t0 = time.perf_counter()
    imp = module.run(args.src, args.settings)
    out = write_imported(imp, args.out, force=args.force)
    if not args.quiet:
        for line in imp.report:
            print(f"  {line}")
    print(f"imported {args.format} {args.src} in {time.perf_counter() - t0:.1f} s -> {out} "
          f"(assumptions in {out / 'drive.toml'})")
    return 0
