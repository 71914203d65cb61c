"""Benchmark: what strategy 5 ("adaptive") costs against strategy 4, per mode (issue 17's
target: S5 at most 1.5x S4's run time in each mode).

    python benchmarks/adaptive_speed.py [--seed 11] [--duration-s S] [--modes ekf,incremental,batch]
                                        [--repeat 1] [--work DIR] [--quick]

The drive: the simulated paper drive (`vehnav.sim.simulate.simulate_paper`, 18.9 min, four
40-s GNSS outages) of ``--seed`` (11: outside the bench's seeds 1-10), simulated once into
``--work`` (default a temporary directory) and reused when it is already there;
``--duration-s`` cuts it (``--quick``: the first 360 s, `vehnav demo`'s drive). The drive is
read once without truth; each run is ``vehnav.api.solve(drive, mode, strategy)`` -- what
``vehnav solve`` runs, load-time checks and wheel screen included -- timed in wall-clock and
process CPU seconds. With ``--repeat N`` the strategies alternate (S4, S5, S4, S5, ...) so a
change of the machine's load falls on both, and each strategy's minimum counts.

The ratio S5/S4 is taken on the CPU time (the machine is shared: wall clock varies with
the other jobs' load, CPU much less); the wall-clock ratio is printed beside it. Exit
status 1 when a mode's CPU ratio exceeds the target. Writes
``benchmarks/results/adaptive_speed.json`` (`_results`).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # as `vehnav` does (`vehnav.cli.single_threaded_blas`)

import argparse  # noqa: E402
import importlib  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import _results  # noqa: E402

TARGET_RATIO = 1.5          # S5 / S4 run time, each mode (issue 17)
MODES = ("ekf", "incremental", "batch")
STRATEGIES = (4, 5)
WARM_IMPORTS = ("vehnav.api", "vehnav.gnss.frontend", "vehnav.gnss.fde", "vehnav.io.gnss_plausibility",
                "vehnav.io.wheel_screen", "vehnav.ins.rest_noise", "vehnav.ekf.run", "vehnav.graph.online",
                "vehnav.graph.smoother")


def simulated_drive(work: Path, seed: int, duration_s: float | None) -> Path:
    """The paper drive of ``seed`` in ``work`` (simulated unless its drive.toml is there)."""
    from vehnav.sim.simulate import simulate_paper

    name = f"paper-seed{seed}" + ("" if duration_s is None else f"-{duration_s:g}s")
    root = work / name
    if not (root / "drive.toml").is_file():
        t0 = time.perf_counter()
        simulate_paper(root, seed=seed, duration_s=duration_s)
        print(f"simulated {root} in {time.perf_counter() - t0:.1f} s")
    return root


def time_solve(drive, mode: str, strategy: int) -> dict:
    """One `vehnav.api.solve`: wall and process CPU seconds, and what S5 rejected."""
    from vehnav.api import solve

    w0, c0 = time.perf_counter(), time.process_time()
    res = solve(drive, mode, strategy)
    run = {"wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0,
           "span_s": res.info.get("span_s"), "iterations": res.info.get("iterations")}
    if "vehicle_rejections" in res.info:
        rej = res.info["vehicle_rejections"]
        run["rejected"] = rej["rejected"]
        run["standstill_refused"] = rej.get("standstill_refused")
    return run


def bench_mode(drive, mode: str, repeat: int) -> dict:
    """``repeat`` alternating runs of S4 and S5 in ``mode``; the minimum of each and the ratios."""
    runs = {s: [] for s in STRATEGIES}
    for i in range(repeat):
        for s in STRATEGIES:
            r = time_solve(drive, mode, s)
            runs[s].append(r)
            print(f"  {mode:11s} S{s} run {i + 1}: {r['cpu_s']:7.1f} s CPU, {r['wall_s']:7.1f} s wall", flush=True)
    best = {s: {k: min(r[k] for r in runs[s]) for k in ("cpu_s", "wall_s")} for s in STRATEGIES}
    a, b = STRATEGIES
    return {"runs": {f"S{s}": runs[s] for s in STRATEGIES}, "best": {f"S{s}": best[s] for s in STRATEGIES},
            "ratio_cpu": best[b]["cpu_s"] / best[a]["cpu_s"], "ratio_wall": best[b]["wall_s"] / best[a]["wall_s"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=11, help="the paper drive's seed (default 11, outside 1-10)")
    ap.add_argument("--duration-s", type=float, default=None, help="cut the drive to its first S seconds")
    ap.add_argument("--modes", default=",".join(MODES))
    ap.add_argument("--repeat", type=int, default=1, help="alternating runs per strategy (the minimum counts)")
    ap.add_argument("--work", type=Path, default=None, help="where the drive is simulated (default: a temp dir)")
    ap.add_argument("--quick", action="store_true", help="the first 360 s (overrides --duration-s)")
    args = ap.parse_args(argv)
    if args.quick:
        args.duration_s = 360.0
    modes = [m for m in args.modes.split(",") if m]
    bad = [m for m in modes if m not in MODES]
    if bad or args.repeat < 1:
        ap.error(f"--modes from {','.join(MODES)} (got {','.join(bad)}), --repeat >= 1")
    from vehnav.io.drive_dir import read_drive
    for name in WARM_IMPORTS:        # their import time (scipy and the like) not charged to the first run
        importlib.import_module(name)

    with tempfile.TemporaryDirectory(prefix="adaptive_speed-") as tmp:
        root = simulated_drive(args.work or Path(tmp), args.seed, args.duration_s)
        drive = read_drive(root, with_truth=False)
        load0 = os.getloadavg()
        out = {}
        for m in modes:
            out[m] = bench_mode(drive, m, args.repeat)
    print(f"\nS5 / S4 run time, paper drive seed {args.seed}"
          + ("" if args.duration_s is None else f" (first {args.duration_s:g} s)") + f", target <= {TARGET_RATIO}:")
    print("  mode          S4 CPU [s]  S5 CPU [s]  ratio CPU  (wall: S4  S5  ratio)")
    for m, r in out.items():
        b4, b5 = r["best"]["S4"], r["best"]["S5"]
        print(f"  {m:11s} {b4['cpu_s']:11.1f} {b5['cpu_s']:11.1f} {r['ratio_cpu']:10.2f}   "
              f"({b4['wall_s']:.1f}  {b5['wall_s']:.1f}  {r['ratio_wall']:.2f})"
              + ("" if r["ratio_cpu"] <= TARGET_RATIO else "  MISSED"))
    _results.write("adaptive_speed", {
        "seed": args.seed, "duration_s": args.duration_s, "repeat": args.repeat, "target_ratio": TARGET_RATIO,
        "cpus": os.cpu_count(), "python": platform.python_version(), "load_avg_start": load0,
        "load_avg_end": os.getloadavg(), "modes": out})
    return 0 if all(r["ratio_cpu"] <= TARGET_RATIO for r in out.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
