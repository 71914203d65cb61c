"""Run the benchmarks and collect their results into one file, ``benchmarks/results/bench.json``.

    .venv/bin/python benchmarks/run_all.py             # the quick set (``make bench``)
    .venv/bin/python benchmarks/run_all.py --full      # every benchmark at its full size (hours)
    .venv/bin/python benchmarks/run_all.py --only io_speed ekf_speed
    .venv/bin/python benchmarks/run_all.py --list

Each benchmark runs as its own process (``python benchmarks/NAME.py ARGS``), prints its
numbers as usual and writes ``benchmarks/results/NAME.json`` (`_results`); this script
records per benchmark the command, exit status (non-zero: it failed or missed its target),
wall time and that JSON (``null`` if the run did not write it), plus the machine and its
load, in ``bench.json``. Exit status 1 if any benchmark's was non-zero.

The quick set uses each benchmark's short form (``--quick`` or its defaults); ``--full`` runs
the sizes the docs quote (30/60-min drives, the 10-seed paper bench ``vehnav bench``) and
the full-only ones (``batch_nees_seeds``: six paper drives). ``readme_tables.py`` is not a
benchmark: it formats a ``vehnav bench`` results.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import _results

HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Bench:
    name: str
    quick: tuple[str, ...] | None   # arguments of the quick set; None: only in --full
    full: tuple[str, ...]           # arguments at full size
    what: str
    command: tuple[str, ...] | None = None   # default: python benchmarks/<name>.py
    results: str | None = None               # default: benchmarks/results/<name>.json

    def argv(self, full: bool) -> list[str]:
        head = list(self.command) if self.command else [sys.executable, str(HERE / f"{self.name}.py")]
        return head + list(self.full if full else self.quick)

    def results_path(self) -> Path:
        return HERE / self.results if self.results else _results.path(self.name)


BENCHMARKS = (
    Bench("io_speed", (), (), "read a 1-h drive directory (target < 2 s)"),
    Bench("gnss_orbit_check", (), (), "broadcast orbits vs RTKLIB (target < 0.1 m)"),
    Bench("gnss_speed", (), (), "DD formation + orbits, SPP, slips on 1 h at 1 Hz (target < 10 s)"),
    Bench("sim_speed", (), (), "simulate the paper drive twice, byte-identical (target < 30 s)"),
    Bench("ekf_speed", ("--quick",), (), "EKF loop, 5-min (quick) / 30-min drive (target >= 20x real time)"),
    Bench("batch_scaling", ("--quick",), (), "batch LM CPU per node per linearization, 10 (quick) / 10-60 min"),
    Bench("incremental_latency", ("--quick",), (),
          "incremental latency, 10-min (quick) / 10-30-60-min racetrack (target >= 50x real time)"),
    Bench("batch_drive_time", ("--quick",), (),
          "batch time per strategy, 10-min S1 S4 (quick) / 30-min S1-S4 racetrack (target < 30 s)"),
    Bench("adaptive_speed", ("--quick",), ("--repeat", "2"),
          "S5 / S4 run time per mode, paper drive seed 11, first 360 s (quick) / whole (target <= 1.5)"),
    Bench("batch_nees_seeds", None, (), "batch position NEES on the held-out seeds 11-16 (six paper drives)"),
    Bench("fleet_speedup", None, (),
          "10 paper drives, batch S1: serial vs a 2-worker Dask LocalCluster, vehnav fleet (target >= 1.7x)"),
    Bench("slip_ceiling", None, ("--seeds", "1-10", "--jobs", "2"),
          "strategy 5 with the simulator's true tyre slip in place of its model (the ceiling; filter)"),
    Bench("vehnav_bench", None, ("--seeds", "1-10", "--out", "results/vehnav_bench", "--quiet"),
          "Table 2 accuracy, 10 seeds x 3 modes x 5 strategies (the paper drive)",
          command=(sys.executable, "-m", "vehnav.cli", "bench"), results="results/vehnav_bench/results.json"),
)


def run_one(b: Bench, full: bool) -> dict:
    argv = b.argv(full)
    print(f"\n=== {b.name}: {' '.join(argv[1:])}", flush=True)
    t0_wall, t0 = time.time(), time.perf_counter()
    rc = subprocess.call(argv, cwd=HERE)
    wall = time.perf_counter() - t0
    res_path = b.results_path()
    fresh = res_path.is_file() and res_path.stat().st_mtime >= t0_wall - 1.0
    print(f"=== {b.name}: exit {rc}, {wall:.1f} s" + ("" if fresh else f" (no new {res_path.name})"), flush=True)
    return {"argv": argv[1:], "returncode": rc, "wall_s": wall, "results_file": str(res_path.relative_to(HERE.parent)),
            "results": json.loads(res_path.read_text()) if fresh else None}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="every benchmark at full size (hours on 2 cores)")
    ap.add_argument("--only", nargs="+", metavar="NAME", help="these benchmarks only")
    ap.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    args = ap.parse_args(argv)
    if args.list:
        for b in BENCHMARKS:
            print(f"{b.name:20s} {'quick+full' if b.quick is not None else 'full only':10s}  {b.what}")
        return 0
    names = {b.name for b in BENCHMARKS}
    unknown = sorted(set(args.only or ()) - names)
    if unknown:
        ap.error(f"unknown benchmark(s) {', '.join(unknown)} (known: {', '.join(sorted(names))})")
    chosen = [b for b in BENCHMARKS if (args.only is None or b.name in args.only) and (args.full or b.quick is not None)]
    out = {"created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "set": "full" if args.full else "quick",
           "machine": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
           "load_avg_at_start": os.getloadavg(), "benchmarks": {}}
    for b in chosen:
        out["benchmarks"][b.name] = run_one(b, args.full)
    out["load_avg_at_end"] = os.getloadavg()
    print()
    for name, r in out["benchmarks"].items():
        print(f"{name:20s} exit {r['returncode']}  {r['wall_s']:7.1f} s")
    _results.write("bench", out)
    return 0 if all(r["returncode"] == 0 for r in out["benchmarks"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
