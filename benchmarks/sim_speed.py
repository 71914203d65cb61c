"""Benchmark: ``vehnav simulate OUT --scenario paper --seed N`` (the whole ~16 min paper
drive: dynamics, IMU synthesis, wheels, GL/YRS, GNSS observables, RINEX and CSV writing).
Target: under 30 s on the project's 2-core machine. Runs it twice with the same seed and
checks that the files are byte-identical, and prints the slip peaks of the four outages.

    python benchmarks/sim_speed.py [--seed N] [--keep DIR]

Prints the seconds and writes benchmarks/results/sim_speed.json.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 30.0


def _hashes(d: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.iterdir()) if p.is_file()}


def _run(out: Path, seed: int) -> tuple[float, str]:
    exe = Path(sys.executable).with_name("vehnav")
    cmd = [str(exe), "simulate", str(out), "--scenario", "paper", "--seed", str(seed)]
    t0 = time.perf_counter()
    res = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return time.perf_counter() - t0, res.stdout


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--keep", help="write the drive here (kept) instead of a temporary directory")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        first = Path(args.keep) if args.keep else Path(tmp) / "a"
        second = Path(tmp) / "b"
        t1, log = _run(first, args.seed)
        t2, _ = _run(second, args.seed)
        identical = _hashes(first) == _hashes(second)
        sizes = {p.name: p.stat().st_size for p in sorted(first.iterdir())}
    print(log.rstrip())
    print(f"vehnav simulate (paper, seed {args.seed}): {t1:.1f} s, rerun {t2:.1f} s "
          f"(target < {TARGET_S:.0f} s); byte-identical rerun: {identical}")
    peaks = [line.strip() for line in log.splitlines() if "peak rear side slip" in line]
    result = {"benchmark": "sim_speed", "seconds": t1, "seconds_rerun": t2, "target_s": TARGET_S,
              "pass": bool(max(t1, t2) < TARGET_S and identical), "byte_identical": identical,
              "slip_peaks": peaks, "file_bytes": sizes, "seed": args.seed,
              "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                          "load_avg_1m": os.getloadavg()[0]}}
    out = Path(__file__).resolve().parent / "results"
    out.mkdir(exist_ok=True)
    (out / "sim_speed.json").write_text(json.dumps(result, indent=2))
    return 0 if result["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
