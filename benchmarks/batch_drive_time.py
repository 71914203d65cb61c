"""Benchmark: batch smoother time on a whole simulated drive, per strategy and phase.

    python benchmarks/batch_drive_time.py [--minutes 30] [--seed 1] [--strategies 1 2 3 4]
                                          [--scenario racetrack|paper] [--profile 3 4]
                                          [--work DIR] [--tag NAME] [--scalar]
                                          [--solutions DIR] [--quick]

Drive: `vehnav.sim.library.racetrack_scenario` cut to ``--minutes`` (as
``benchmarks/incremental_latency.py`` simulates it: 100 s static alignment, 180-s laps,
one 40-s GNSS outage per lap, the simulator's cycle slips; GL/YRS and wheel speeds
present), or the paper's 18.9-min scenario (``--scenario paper``). Simulated once into
``--work`` and reused.

Each strategy runs exactly what ``vehnav solve DRIVE --mode batch --strategy N`` runs
(`vehnav.graph.smoother.solve_batch`, the drive read without truth). Its phases are timed by
wrapping the functions it calls (exclusive time: a phase nested in another is charged to
the inner one), in wall-clock and process CPU time:

* ``gnss_prep``: RINEX, slips, SPP, DD formation (`vehnav.graph.smoother.prepare`);
* ``build``: initial values, graph nodes and factors, vehicle factors (IMU
  preintegration excluded);
* ``imu_compensation``: `ImuData.preintegrate_many` (first build and recompensation);
* ``vehicle_refresh``: `VehicleFactors.refresh_wss`;
* ``lm``: every `vehnav.graph.batch.optimize` call (count and iterations listed);
* ``marginals``: `batch.marginals` and the per-key / joint marginal queries;
* ``output``: `solution_from_values` minus its marginal queries;
* ``other``: the rest of ``solve_batch`` (LAMBDA, bookkeeping).

``--scalar``: LM with the vehicle and DD factors as GTSAM CustomFactors
(``BatchOptions.vectorized = False``) instead of the vectorized blocks
(`vehnav.graph.batch.factor_blocks`); ``--solutions DIR``: each strategy's
``solution.csv`` under ``DIR/sN/`` (compare two with ``studies/batch_same_optimum.py``).

``--profile 3 4``: an extra cProfile run of those strategies; the top functions by
cumulative and by internal time are printed and saved next to the JSON. Writes
``benchmarks/results/batch_drive_time[-TAG].json``. The machine is shared: wall clock
varies with its load; the CPU column is the steadier one.

Measured 2026-12-14, 30-min racetrack drive, seed 1 (1799 nodes; 10299 factors with the
vehicle sensors; 28/28 ambiguities fixed), process CPU seconds (wall in brackets; load
from other jobs 2-3 on the 2 cores):

    strategy   before (1886b81)   after (batch-speed c4b586a)   LM iterations before -> after
    S1         27.6 (27.8)        26.0 (26.1)   [24.2 (24.4)]   6 -> 6
    S2         47.8 (63.2)        47.4 (47.9)   [46.9 (47.0)]   9 -> 9
    S3         92.9 (101.9)       67.9 (67.9)   [75.7 (91.3)]   28 (4+20+4) -> 21 (4+13+4)
    S4         110.2 (132.0)      81.9 (79.7)   [89.5 (131.9)]  43 (4+22+17) -> 26 (4+10+12)

(in brackets: a second run of the same code under heavier load; run-to-run noise ~10 %.)

Vectorized factor blocks (branch vecveh), measured 2026-12-14, same drive, process CPU s
(load 1.5-2.5 on the 2 cores; "scalar" = the same code with ``--scalar``):

    strategy   before (efb2f83)      after (vecveh)        scalar   LM iterations
               total   LM            total   LM            LM
    S1         25.3    3.6           27.6    2.4           4.2      6 (4+2)
    S2         43.0   10.1           44.1    5.0          11.7      9 (4+3+2)
    S3         83.4   47.1           56.4   18.2          48.5     28 (4+21+3)
    S4         99.4   59.4           58.5   21.9          55.6     31 (4+24+3)

(efb2f83 took 28 and 31 LM iterations in S3/S4 on this run, not the 21 and 26 listed
for c4b586a above; not investigated. The S1/S2 totals did not fall: GNSS preprocessing
went 10.7 -> 11.8-12.0 s with the machine's load, more than LM saved.) After,
S4 by phase: GNSS preprocessing 12.2, build 7.8, IMU compensation 3.9, vehicle-factor
refresh 5.1, LM 21.9, marginals 5.8, output 1.2. Same optimum (`batch_same_optimum.py`,
vectorized vs ``--scalar``): positions within 2.1e-8 m, velocities 2.7e-9 m/s, marginal
position sigmas 1.3e-10 m, calibration 2.1e-6 sigma, every strategy. The rest of LM: 31
eliminations (~10 s profiled), replay callbacks (~12 us each, 3 per node), damping graphs.

Branch batchspeed2 (issue 6), measured 2026-12-14 03:00-03:37, same drive and seed,
process CPU s (wall in brackets), a 10-seed benchmark running alongside (load 3.5-5.7 on
the 2 cores: wall is ~1.5-2x CPU). Before = main 220063f (``--tag b2-before``), after =
16ac774 (``--tag b2-after``); ``python benchmarks/batch_drive_time.py --work /work/bdt
--tag TAG --strategies 4 3 2 1 --solutions DIR``:

    strategy   before           after           LM iterations (unchanged)
    S1         16.2 (21.6)      11.5 (33.2)     6 (4+2)
    S2         33.2 (38.3)      19.1 (41.3)     9 (4+3+2)
    S3         48.6 (50.6)      31.3 (61.0)     28 (4+21+3)
    S4         51.4 (76.4)      30.3 (48.4)     31 (4+24+3)

    S4 by phase    gnss  build  imu   refresh  lm    marginals+output  other
    before         0.9   9.9    4.6   5.1      22.3  6.4+1.5           0.7
    after          0.9   3.8    4.1   1.2      15.1  4.2+0.1           0.8

What changed: eq (16)'s expansion and its inputs for all intervals at once
(`vehnav.factors.glyrs_batch`, build 9.9 -> 3.8, refresh 5.1 -> 1.2); every key's marginal
from one Bayes-tree sweep (`vehnav.graph.bayes_tree_marginals`) instead of 7199
`gtsam.Marginals` queries; in LM each node's GL/YRS and WSS replays merged into one
factor, Jacobians handed over with one ``extend``, poses/vectors read at once
(`vehnav.factors.values_read`), damping priors grouped, the Hessian diagonal from the
sparse Jacobian (LM 22.3 -> 15.1); the output vectorized. Same optimum
(``batch_same_optimum.py --pos-tol 1e-6 --cal-tol 1e-3``, after vs before, each
strategy): positions within 1.8e-8 m, velocities 1.7e-9 m/s, calibration 2.5e-6 sigma,
marginal position sigmas 1.8e-10 m. The marginals phase still costs ~4 s CPU: numpy's
OpenBLAS threads spin on this loaded machine (the S1 sweep: 1.2 s CPU, 0.6 s with
``OPENBLAS_NUM_THREADS=1``; scipy's ``solve_triangular`` took ~2 ms per 9x9 solve).

c4b586a, S4 by phase (CPU s): GNSS preprocessing 10.7, build 7.0 (vehicle factors ~5 of
it), IMU compensation 3.7, vehicle-factor refresh 4.6, LM 48.5, marginals 5.9, output
1.4. cProfile of S3 (before; profiler overhead ~1.5x): 32 linearizations 59.9 s, of
which the WSS callbacks 25.5 s, GL/YRS 19.5 s, DD 17.4 s; elimination 9.5 s (36 solves);
7199 per-key marginals 8.0 s; SPP 10.0 s; GL/YRS propagation expansion 11.8 s.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # as `vehnav` does (`vehnav.cli.single_threaded_blas`)

import argparse  # noqa: E402
import cProfile
import io
import json
import platform
import pstats
import time
from contextlib import contextmanager
from pathlib import Path
from vehnav.io.output_dir import write_text  # a temporary name, renamed when complete

PHASES = ("gnss_prep", "build", "imu_compensation", "vehicle_refresh", "lm", "marginals", "output", "other")


class PhaseTimer:
    """Exclusive wall / CPU time per phase with a stack (nested phases charge the inner one)."""

    def __init__(self):
        self.wall = {p: 0.0 for p in PHASES}
        self.cpu = {p: 0.0 for p in PHASES}
        self.stack = [("other", time.perf_counter(), time.process_time())]
        self.lm_calls: list[dict] = []

    def _charge(self, now_w, now_c):
        name, w0, c0 = self.stack[-1]
        self.wall[name] += now_w - w0
        self.cpu[name] += now_c - c0

    @contextmanager
    def phase(self, name):
        w, c = time.perf_counter(), time.process_time()
        self._charge(w, c)
        self.stack.append((name, w, c))
        try:
            yield
        finally:
            w, c = time.perf_counter(), time.process_time()
            self._charge(w, c)
            self.stack.pop()
            n, _, _ = self.stack[-1]
            self.stack[-1] = (n, w, c)

    def close(self):
        w, c = time.perf_counter(), time.process_time()
        self._charge(w, c)
        self.stack[-1] = (self.stack[-1][0], w, c)


@contextmanager
def instrumented(timer: PhaseTimer):
    """Wrap the functions `solve_batch` calls; restore them afterwards (instrumentation
    for the phase timing, no option changed: what runs is exactly ``vehnav solve``'s)."""
    import vehnav.graph.initial as initial
    import vehnav.graph.output as output
    import vehnav.graph.smoother as smoother
    from vehnav.factors.imu import ImuData
    from vehnav.graph import batch
    from vehnav.graph.builder import GraphBuilder
    from vehnav.graph.vehicle import VehicleFactors

    saved = []

    def wrap(owner, attr, phase, after=None):
        orig = getattr(owner, attr)
        saved.append((owner, attr, orig))

        def f(*a, **kw):
            with timer.phase(phase):
                out = orig(*a, **kw)
            if after is not None:
                after(out)
            return out

        setattr(owner, attr, f)

    def lm_done(res):
        timer.lm_calls.append(dict(iterations=res.iterations, linearizations=res.linearizations,
                                   reason=res.reason, error=res.error, initial_error=res.initial_error))

    wrap(smoother, "prepare", "gnss_prep")
    wrap(initial, "initial_states", "build")
    wrap(GraphBuilder, "add_nodes", "build")
    wrap(VehicleFactors, "add_all", "build")
    wrap(ImuData, "preintegrate_many", "imu_compensation")
    wrap(VehicleFactors, "refresh_wss", "vehicle_refresh")
    wrap(batch, "optimize", "lm", after=lm_done)
    wrap(batch, "marginals", "marginals")
    for m in ("cov", "sigma", "joint"):
        wrap(batch.MarginalCovariances, m, "marginals")
    for opt in ("marginals_for", "MarginalsOfKeys"):
        if hasattr(batch, opt):
            wrap(batch, opt, "marginals")
    wrap(output, "solution_from_values", "output")
    try:
        yield
    finally:
        for owner, attr, orig in reversed(saved):
            setattr(owner, attr, orig)


def _options(drive, vectorized: bool = True):
    """The drive's estimator options, with ``BatchOptions.vectorized`` as asked."""
    import dataclasses

    opts = drive.config.estimator
    return dataclasses.replace(opts, batch=dataclasses.replace(opts.batch, vectorized=vectorized))


def run_strategy(root: Path, strategy: int, vectorized: bool = True, solutions: Path | None = None) -> dict:
    from vehnav.graph.smoother import solve_batch
    from vehnav.io.drive_dir import read_drive

    w0, c0 = time.perf_counter(), time.process_time()
    drive = read_drive(root, with_truth=False)
    read_w, read_c = time.perf_counter() - w0, time.process_time() - c0
    timer = PhaseTimer()
    w0, c0 = time.perf_counter(), time.process_time()
    with instrumented(timer):
        sol, info = solve_batch(drive, strategy, options=_options(drive, vectorized))
    timer.close()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    if solutions is not None:
        from vehnav.io.solution_csv import write_solution_csv

        (solutions / f"s{strategy}").mkdir(parents=True, exist_ok=True)
        write_solution_csv(sol, solutions / f"s{strategy}" / "solution.csv")
    out = dict(strategy=strategy, nodes=info["nodes"], factors=info["factors"], read_drive_s=read_w,
               read_drive_cpu_s=read_c, solve_s=wall, solve_cpu_s=cpu,
               phases_s=dict(timer.wall), phases_cpu_s=dict(timer.cpu), lm_calls=timer.lm_calls,
               lm_iterations=sum(c["iterations"] for c in timer.lm_calls), final_error=info["final_error"],
               n_fixed=info["n_fixed"], n_ambiguities=info["n_ambiguities"], vectorized=vectorized)
    truth = read_drive(root).truth
    if truth is not None:
        import numpy as np

        from vehnav.eval.metrics import position_errors

        e = position_errors(sol, truth)
        fix = sol.status["fix"][np.searchsorted(sol.t_gps_s, e.t_gps_s)]
        g = fix > 0
        out["h_rms_gnss_m"] = float(np.sqrt(np.mean(e.horizontal_m[g] ** 2)))
        ends, maxes = [], []
        for o in drive.config.outages:
            m = (e.t_gps_s >= o.start_gps_s) & (e.t_gps_s < o.end_gps_s)
            if m.any():
                ends.append(float(e.horizontal_m[np.nonzero(m)[0][-1]]))
                maxes.append(float(e.horizontal_m[m].max()))
        out["end_of_outage_m"] = ends
        out["max_in_outage_m"] = maxes
    return out


def profile_strategy(root: Path, strategy: int, dest: Path, top: int = 30) -> str:
    from vehnav.graph.smoother import solve_batch
    from vehnav.io.drive_dir import read_drive

    drive = read_drive(root, with_truth=False)
    pr = cProfile.Profile()
    pr.enable()
    solve_batch(drive, strategy, options=_options(drive))
    pr.disable()
    pr.dump_stats(str(dest))
    s = io.StringIO()
    st = pstats.Stats(pr, stream=s)
    st.sort_stats("cumulative").print_stats(top)
    st.sort_stats("tottime").print_stats(top)
    return s.getvalue()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--strategies", type=int, nargs="*", default=[1, 2, 3, 4])
    ap.add_argument("--scenario", choices=("racetrack", "paper"), default="racetrack")
    ap.add_argument("--profile", type=int, nargs="*", default=[])
    ap.add_argument("--work", default="/tmp/vehnav-batch-drive-time")
    ap.add_argument("--tag", default="")
    ap.add_argument("--scalar", action="store_true",
                    help="vehicle factors as CustomFactors in LM (BatchOptions.vectorized = False)")
    ap.add_argument("--solutions", default=None, help="write each strategy's solution.csv under DIR/sN/")
    ap.add_argument("--quick", action="store_true",
                    help="a 10-min racetrack drive, strategies 1 and 4 (make bench; overrides --minutes, --strategies)")
    args = ap.parse_args()
    if args.quick:
        args.scenario, args.minutes, args.strategies = "racetrack", 10.0, [1, 4]
    from vehnav.sim.simulate import simulate

    if args.scenario == "paper":
        root = Path(args.work) / f"paper-seed{args.seed}"
    else:
        root = Path(args.work) / f"racetrack-{args.minutes:g}min-seed{args.seed}"
    if not (root / "drive.toml").is_file():
        t0 = time.perf_counter()
        if args.scenario == "paper":
            simulate(root, "paper", args.seed)
        else:
            from vehnav.sim.library import racetrack_scenario

            simulate(root, racetrack_scenario(args.minutes), args.seed, duration_s=args.minutes * 60.0)
        print(f"simulated {root} in {time.perf_counter() - t0:.0f} s", flush=True)
    res_dir = Path(__file__).resolve().parent / "results"
    res_dir.mkdir(exist_ok=True)
    suffix = f"-{args.tag}" if args.tag else ""
    results = dict(machine=platform.platform(), load_average_at_start=os.getloadavg(), drive=str(root),
                   scenario=args.scenario, minutes=args.minutes if args.scenario == "racetrack" else None,
                   seed=args.seed, strategies={})
    for s in args.strategies:
        r = run_strategy(root, s, vectorized=not args.scalar,
                         solutions=None if args.solutions is None else Path(args.solutions))
        results["strategies"][str(s)] = r
        ph, pc = r["phases_s"], r["phases_cpu_s"]
        lm = ", ".join(f"{c['iterations']}" for c in r["lm_calls"])
        print(f"S{s}: {r['nodes']} nodes, {r['factors']} factors: solve {r['solve_s']:.1f} s wall, "
              f"{r['solve_cpu_s']:.1f} s CPU (read drive {r['read_drive_s']:.1f} s)", flush=True)
        print("    " + "  ".join(f"{p} {ph[p]:.1f}/{pc[p]:.1f}" for p in PHASES) + "   [wall/CPU s]")
        print(f"    LM calls {len(r['lm_calls'])}, iterations {r['lm_iterations']} ({lm}); "
              f"fixed {r['n_fixed']}/{r['n_ambiguities']}; F {r['final_error']:.6e}"
              + (f"; h RMS with GNSS {100 * r['h_rms_gnss_m']:.2f} cm, max in outage "
                 f"{max(r['max_in_outage_m']):.3f} m" if "h_rms_gnss_m" in r else ""), flush=True)
    results["load_average_at_end"] = os.getloadavg()
    path = res_dir / f"batch_drive_time{suffix}.json"
    write_text(path, json.dumps(results, indent=2))
    print(f"wrote {path}")
    for s in args.profile:
        dest = res_dir / f"batch_drive_time{suffix}-s{s}.prof"
        text = profile_strategy(root, s, dest)
        write_text((res_dir / f"batch_drive_time{suffix}-s{s}-profile.txt"), text)
        print(f"--- cProfile S{s} (saved {dest}) ---\n{text}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
