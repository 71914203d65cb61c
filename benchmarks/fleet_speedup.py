"""Benchmark: many drives serial versus a 2-worker Dask LocalCluster (``vehnav fleet``).

    python benchmarks/fleet_speedup.py [--drives 10] [--workers 2] [--mode batch] [--strategy 1]
                                       [--work DIR]

Drives: the full paper drive (18.9 min) of seeds 1..``--drives``, simulated as ``vehnav
bench`` does (`vehnav.bench.simulator`) into ``--work`` once and reused. Both runs are
`vehnav.fleet.run_fleet` with ``force`` (every drive solved, written and evaluated, as
``vehnav fleet`` does): first on `vehnav.fleet.engine.SerialEngine` (one drive after the
other in this process), then on a `vehnav.fleet.engine.DaskEngine` LocalCluster of
``--workers`` single-threaded processes, its start-up and shut-down included in its wall
time. Speed-up = serial wall / cluster wall (target >= 1.7 on 2 cores); the solutions of
the two runs must be byte-identical. Prints the machine's load (other jobs share the cores:
the speed-up cannot exceed the cores left free) and writes
``benchmarks/results/fleet_speedup.json``; exit status 1 if the target is missed or a
solution differs.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")    # as the vehnav command and the Dask workers

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import _results  # noqa: E402

TARGET = 1.7


def simulate_drives(work: Path, n: int) -> list[Path]:
    """Seeds 1..n of the paper drive under ``work`` (a ``.done`` marker: simulated completely)."""
    from vehnav.bench import simulator

    sim = simulator("paper")
    roots = []
    for seed in range(1, n + 1):
        root = work / f"drive-seed{seed}"
        if not (root / ".done").is_file():
            t0 = time.perf_counter()
            sim(root, seed)
            (root / ".done").write_text("")
            print(f"simulated seed {seed} in {time.perf_counter() - t0:.1f} s -> {root}", flush=True)
        roots.append(root)
    return roots


def timed_fleet(drives, engine, out: Path, mode: str, strategy: int) -> tuple[float, list[dict]]:
    from vehnav.fleet import FleetProgress, run_fleet

    t0 = time.perf_counter()
    with engine:
        rows = run_fleet(drives, mode, strategy, out, engine, force=True,
                         progress=FleetProgress(len(drives), live=False))
    return time.perf_counter() - t0, rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drives", type=int, default=10, help="paper drives, seeds 1..N (default 10)")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes (default 2)")
    ap.add_argument("--mode", default="batch")
    ap.add_argument("--strategy", type=int, default=1)
    ap.add_argument("--work", type=Path, default=Path("/tmp/vehnav-fleet-speedup"),
                    help="drives and outputs (default /tmp/vehnav-fleet-speedup)")
    a = ap.parse_args(argv)

    from vehnav.fleet import ClusterSpec, DaskEngine, SerialEngine, find_drives

    roots = simulate_drives(a.work, a.drives)
    drives = find_drives([str(r) for r in roots])
    load0 = os.getloadavg()
    print(f"load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} on {os.cpu_count()} cores", flush=True)
    serial_s, serial_rows = timed_fleet(drives, SerialEngine(), a.work / "out-serial", a.mode, a.strategy)
    print(f"serial: {len(drives)} drives in {serial_s:.1f} s", flush=True)
    load1 = os.getloadavg()
    spec = ClusterSpec(n_workers=a.workers, dashboard_address=None)
    dask_s, dask_rows = timed_fleet(drives, DaskEngine(spec), a.work / "out-dask", a.mode, a.strategy)
    load2 = os.getloadavg()
    speedup = serial_s / dask_s
    same = [(a.work / "out-serial" / d.name / "solution.csv").read_bytes()
            == (a.work / "out-dask" / d.name / "solution.csv").read_bytes() for d in drives]
    failed = [r["drive"] for r in serial_rows + dask_rows if r["status"] != "ok"]
    cpu_serial = sum(r.get("cpu_time_s") or 0.0 for r in serial_rows)
    cpu_dask = sum(r.get("cpu_time_s") or 0.0 for r in dask_rows)
    print(f"{a.workers}-worker LocalCluster: {len(drives)} drives in {dask_s:.1f} s (start-up included): "
          f"speed-up {speedup:.2f}x (target >= {TARGET}); solutions identical: {sum(same)}/{len(same)}; "
          f"load average after: {load2[0]:.2f} {load2[1]:.2f} {load2[2]:.2f}")
    print(f"solve CPU time summed over the drives: serial {cpu_serial:.1f} s ({cpu_serial / serial_s:.2f} cores "
          f"of its wall time), cluster {cpu_dask:.1f} s ({cpu_dask / dask_s:.2f} cores); the cluster's CPU per drive "
          f"is {cpu_dask / cpu_serial:.2f}x the serial's")
    _results.write("fleet_speedup", {
        "drives": len(drives), "scenario": "paper", "seeds": list(range(1, a.drives + 1)), "mode": a.mode,
        "strategy": a.strategy, "workers": a.workers, "cpus": os.cpu_count(),
        "serial_wall_s": serial_s, "dask_wall_s": dask_s, "speedup": speedup, "target": TARGET,
        "solutions_identical": sum(same), "failed": failed,
        "run_time_s_per_drive_serial": [r.get("run_time_s") for r in serial_rows],
        "run_time_s_per_drive_dask": [r.get("run_time_s") for r in dask_rows],
        "cpu_time_s_per_drive_serial": [r.get("cpu_time_s") for r in serial_rows],
        "cpu_time_s_per_drive_dask": [r.get("cpu_time_s") for r in dask_rows],
        "cpu_time_s_serial": cpu_serial, "cpu_time_s_dask": cpu_dask,
        "load_avg_before": load0, "load_avg_after_serial": load1, "load_avg_after": load2,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
    return 0 if speedup >= TARGET and all(same) and not failed else 1


if __name__ == "__main__":
    raise SystemExit(main())
