"""``vehnav bench``: simulate seeds, run modes x strategies on the same data, and print and
save the comparison (markdown + JSON + PNG): the paper's Table 2 per mode (end-of-outage
horizontal error averaged over seeds, average, % improvement over strategy 1) with the
published values beside it, the maximum in-outage error, RMS with GNSS, NEES, and run time
as a multiple of real time; means over seeds, with every per-seed value in results.json.

The criteria of the incremental and batch modes against the filter, per strategy (and outage), when the modes involved were run:

- incremental vs ekf ("incremental = filter"): RMS of the horizontal difference between the
  incremental latest-state position and the filter's at the incremental epochs, over the
  drive and with GNSS only (target <= `RMS_DIFF_TARGET_M`), and per outage the ratio of
  their end-of-outage errors (mean over seeds; flagged outside 1 +- `END_RATIO_TOL`);
- batch vs ekf ("batch beats both"): batch maximum in-outage error against
  `BATCH_FACTOR` x the filter's end-of-outage error (both means over seeds); flagged cells
  fail.

Every mode runs through the front door, `vehnav.api.solve` (`ApiEstimator`), on a drive
read *without* truth, with the same `vehnav.options.Options` for every seed; truth is read
separately, only for evaluation. The command line is `vehnav.cli.bench`.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

MODES = ("ekf", "incremental", "batch")          # every mode runs through `vehnav.api.solve`
SIMULATORS = ("paper", "paper-no-wheel-slip")    # `simulator`: the paper's drive; without wheel slip (diagnostic)

RMS_DIFF_TARGET_M = 0.05    # incremental - ekf horizontal difference, RMS over the drive
END_RATIO_TOL = 0.20        # incremental / ekf end-of-outage error within 1 +- this
BATCH_FACTOR = 0.5          # batch max in-outage error <= this x ekf end-of-outage error


def simulator(name: str) -> Callable:
    """The simulator ``name`` (`SIMULATORS`): ``f(out_dir, seed, duration_s=None) -> Path``."""
    from vehnav.sim.simulate import simulate_paper, simulate_paper_no_wheel_slip

    fns = {"paper": simulate_paper, "paper-no-wheel-slip": simulate_paper_no_wheel_slip}
    if name not in fns:
        raise ValueError(f"unknown simulator {name!r} (one of {', '.join(fns)})")
    return fns[name]


@dataclass
class ApiEstimator:
    """``mode`` through `vehnav.api.solve` with ``options`` (None: each drive's):
    ``est(drive, strategy, progress=None) -> Solution``; ``progress(message)`` gets a line
    at every 10 % (filter, incremental) or stage (batch)."""

    mode: str
    options: object = None
    last_info: dict | None = field(default=None, compare=False, repr=False)   # the last run's info

    def __call__(self, drive, strategy: int, progress=None):
        from vehnav.api import solve

        cb = None
        if progress is not None:
            last = [-1]

            def cb(frac: float, message: str) -> None:
                if self.mode == "batch":
                    if frac < 1.0:
                        progress(message)
                    return
                tenth = int(frac * 10 + 1e-9)
                if tenth != last[0]:
                    last[0] = tenth
                    progress(f"  {self.mode} S{strategy}: {10 * tenth} %")
        res = solve(drive, self.mode, strategy, self.options, progress=cb)
        self.last_info = res.info       # the run's info (strategy 5: its constraint rejections)
        return res.solution


@dataclass
class Run:
    seed: int
    mode: str
    strategy: int
    seconds: float
    drive_seconds: float
    rms_h_m: float
    nees: tuple[float, float, float] | None
    end_m: list[float]
    max_m: list[float]
    calib_z: dict | None = None     # (estimate - truth) / sigma of the calibration at the drive's end
    calib_error: dict | None = None
    end_norm_sq: list | None = None  # per outage: mean (e / sigma)^2 east and north at its end
    rejections: dict | None = None   # strategy 5: rejected constraint rows (`vehnav.models.violation`)


@dataclass
class Difference:
    """Horizontal difference of one mode's positions from the filter's (same seed, strategy)."""

    seed: int
    mode: str
    strategy: int
    rms_m: float            # over all the mode's epochs inside the filter's span
    rms_with_gnss_m: float  # outside the outage windows
    max_m: float


@dataclass
class Progress:
    quiet: bool = False
    stream: object = field(default=sys.stderr)

    def __call__(self, msg: str) -> None:
        if not self.quiet:
            print(msg, file=self.stream, flush=True)


def run_bench(seeds, modes, strategies, out_dir: Path, *, duration_s=None, simulate=None, estimators=None,
              progress: Progress | None = None, jobs: int = 1, simulator_name: str = "paper",
              options=None, scheduler: str | None = None) -> dict:
    """Run the benchmark; returns the JSON-able results and writes report.md, results.json, PNGs.

    ``jobs > 1`` runs the seeds on a local Dask cluster of that many single-threaded worker
    processes, ``scheduler`` (``tcp://HOST:PORT``) on an existing one: the engine of ``vehnav
    fleet`` (`vehnav.fleet.engine.DaskEngine`; each seed's simulation and its modes are one
    task, its progress lines relayed here). Otherwise the seeds run one after the other in
    this process (`vehnav.fleet.engine.SerialEngine`). The results are the same either way,
    only the run times see the other workers' load. ``simulator_name``: one of `SIMULATORS`;
    ``options``: `vehnav.options.Options` for every run (None: each drive's).
    ``simulate`` / ``estimators`` (tests): callables replacing the simulator and the
    estimators by mode (in this process only).
    """
    from vehnav.fleet.engine import ClusterSpec, DaskEngine, SerialEngine
    from vehnav.io.output_dir import write_text

    progress = progress or Progress()
    out_dir.mkdir(parents=True, exist_ok=True)
    n_total = len(seeds) * len(modes) * len(strategies)
    per_run = len(modes) * len(strategies)
    if scheduler is not None or (jobs > 1 and len(seeds) > 1):
        if simulate is not None or estimators is not None:
            raise ValueError("run_bench: a Dask cluster runs the registered simulator and estimators only")
        engine = DaskEngine(ClusterSpec(scheduler=scheduler, n_workers=None if scheduler else jobs))
        fn = _seed_worker
        tasks = [SeedTask(seed, tuple(modes), tuple(strategies), str(out_dir.absolute()), duration_s,
                          progress.quiet, seed == seeds[0], n_total, simulator_name, options) for seed in seeds]
    else:
        engine = SerialEngine()
        simulate = simulate or simulator(simulator_name)
        estimators = estimators or {m: ApiEstimator(m, options) for m in modes}

        def fn(task, emit):
            i, seed = task
            return _run_seed(seed, modes, strategies, out_dir, duration_s, simulate, estimators, progress,
                             keep_errors=seed == seeds[0], n_total=n_total, done0=i * per_run)
        tasks = list(enumerate(seeds))
    per_seed = [None] * len(seeds)
    with engine:
        for i, res, exc in engine.run(fn, tasks, [f"seed{s}" for s in seeds], lambda i, line: progress(line)):
            if exc is not None:
                raise exc
            per_seed[i] = res
    runs = [r for rs, _, _ in per_seed for r in rs]
    diffs = [d for _, ds, _ in per_seed for d in ds]
    first = per_seed[0][2]
    results = aggregate(runs, modes, strategies)
    results["seeds"] = list(seeds)
    results["simulator"] = simulator_name
    results["options"] = (options.to_dict() if options is not None else "each drive's [estimator] table")
    results["criteria"] = criteria(runs, diffs, strategies)
    write_text(out_dir / "results.json", json.dumps(results, indent=2))
    report = render_markdown(results, modes, strategies)
    pngs = []
    if first is not None and first[2]:
        from vehnav.eval.report import plot_outages
        first_errors, first_truth, first_outages = first
        pngs.append(plot_outages(first_errors, first_truth, first_outages, out_dir / f"outages_seed{seeds[0]}.png"))
    report += "\n" + "\n".join(f"![{p.name}]({p.name})" for p in pngs) + "\n"
    write_text(out_dir / "report.md", report)
    results["report"] = str(out_dir / "report.md")
    return results


@dataclass(frozen=True)
class SeedTask:
    """One seed of `run_bench` on an engine's worker (plain data: it is pickled)."""

    seed: int
    modes: tuple
    strategies: tuple
    out_dir: str
    duration_s: float | None
    quiet: bool
    keep_errors: bool
    n_total: int
    simulator_name: str = "paper"
    options: object = None


@dataclass(frozen=True)
class _Relay:
    """`Progress` on a worker: each line goes to ``emit`` (printed by `run_bench`'s process)."""

    quiet: bool
    emit: Callable

    def __call__(self, msg: str) -> None:
        if not self.quiet:
            self.emit(msg)


def _seed_worker(task: SeedTask, emit: Callable):
    """One seed on a worker (`run_bench` on a Dask cluster); progress lines carry the seed."""
    simulate = simulator(task.simulator_name)
    estimators = {m: ApiEstimator(m, task.options) for m in task.modes}
    return _run_seed(task.seed, task.modes, task.strategies, Path(task.out_dir), task.duration_s, simulate,
                     estimators, _Relay(task.quiet, emit), keep_errors=task.keep_errors, n_total=task.n_total,
                     done0=None)


def _run_seed(seed, modes, strategies, out_dir: Path, duration_s, simulate, estimators, progress: Progress, *,
              keep_errors: bool, n_total: int, done0: int | None):
    """Simulate one seed and run every mode and strategy on it: (runs, diffs, first-seed plot data or None)."""
    from vehnav.eval.calibration import check_at_end
    from vehnav.eval.metrics import position_errors, summarize
    from vehnav.eval.model_fit import case2_heading_held, model_truth_for
    from vehnav.io.drive_dir import read_drive, read_truth

    runs: list[Run] = []
    diffs: list[Difference] = []
    errors: dict[str, object] = {}
    progress(f"[seed {seed}] simulating ...")
    t0 = time.perf_counter()
    root = Path(simulate(out_dir / f"drive-seed{seed}", seed, duration_s=duration_s))
    progress(f"[seed {seed}] simulated {root} in {time.perf_counter() - t0:.1f} s")
    drive = read_drive(root, with_truth=False)
    truth = read_truth(root / drive.config.files.truth)
    outages = drive.config.outages
    t_a, t_b = drive.time_span_gps_s()
    sols = {}
    model_rows: dict[tuple, dict] = {}       # (strategy, case II heading held) -> the WSS model's optimum
    done = 0
    for mode in modes:
        for s in strategies:
            t0 = time.perf_counter()
            sol = estimators[mode](drive, s, progress=None if progress.quiet else progress)
            if mode in ("ekf", "incremental"):
                sols[mode, s] = sol
            dt = time.perf_counter() - t0
            summ = summarize(sol, truth, outages, skip_start_s=60.0, recovery_s=10.0)
            cal = None
            if (root / "truth.toml").is_file():
                # the WSS model's optimum (strategies 2-4, vehnav.eval.model_fit), once per
                # (strategy, case II heading held); case III's does not depend on the heading
                opts = getattr(estimators[mode], "options", None) or drive.config.estimator
                held = s == 3 and case2_heading_held(mode, opts)
                if (s, held) not in model_rows:
                    model_rows[s, held] = model_truth_for(truth, root / "truth.toml", drive.config.wheels, mode, s,
                                                          opts)
                cal = check_at_end(sol, truth, root / "truth.toml", model_rows[s, held])
            info = getattr(estimators[mode], "last_info", None) or {}
            runs.append(Run(seed, mode, s, dt, t_b - t_a, summ.rms_horizontal_with_gnss_m, summ.nees_per_axis,
                            [o.end_error_m for o in summ.outages], [o.max_error_m for o in summ.outages],
                            cal.z if cal else None, cal.error if cal else None,
                            [o.end_norm_sq for o in summ.outages], info.get("vehicle_rejections")))
            done += 1
            count = f"{done0 + done}/{n_total}" if done0 is not None else f"{done}/{len(modes) * len(strategies)} of seed {seed}"
            progress(f"[{count}] seed {seed} {mode:11s} S{s}: {dt:6.1f} s ({(t_b - t_a) / dt:6.1f}x real time), "
                     f"RMS with GNSS {summ.rms_horizontal_with_gnss_m * 100:.1f} cm, end of outages "
                     + " ".join(f"{o.end_error_m:.2f}" for o in summ.outages) + " m")
            if keep_errors:
                errors[f"{mode} S{s}"] = position_errors(sol, truth)
    for s in strategies:
        if ("ekf", s) in sols and ("incremental", s) in sols:
            d = difference(sols["incremental", s], sols["ekf", s], outages, seed=seed, mode="incremental", strategy=s)
            diffs.append(d)
            progress(f"seed {seed} S{s}: incremental - ekf horizontal difference RMS {d.rms_m * 100:.2f} cm "
                     f"(with GNSS {d.rms_with_gnss_m * 100:.2f} cm, max {d.max_m * 100:.1f} cm)")
    return runs, diffs, ((errors, truth, outages) if keep_errors else None)


def aggregate(runs: list[Run], modes, strategies) -> dict:
    res: dict = {"modes": {}}
    for m in modes:
        per_s = {}
        for s in strategies:
            rr = [r for r in runs if r.mode == m and r.strategy == s]
            if not rr:
                continue
            nees = [r.nees for r in rr if r.nees is not None]
            per_s[str(s)] = {
                "end_error_m_mean": np.mean([r.end_m for r in rr], axis=0).tolist(),
                "max_error_m_mean": np.mean([r.max_m for r in rr], axis=0).tolist(),
                "rms_horizontal_with_gnss_m_mean": float(np.mean([r.rms_h_m for r in rr])),
                "nees_enu_mean": np.mean(nees, axis=0).tolist() if nees else None,
                "realtime_factor_mean": float(np.mean([r.drive_seconds / r.seconds for r in rr])),
                "seconds_mean": float(np.mean([r.seconds for r in rr])),
                "n_seeds": len(rr),
                # per seed, in the order of "seeds"
                "seeds": [r.seed for r in rr],
                "end_error_m_per_seed": [r.end_m for r in rr],
                "max_error_m_per_seed": [r.max_m for r in rr],
                "rms_horizontal_with_gnss_m_per_seed": [r.rms_h_m for r in rr],
                "nees_enu_per_seed": [None if r.nees is None else list(r.nees) for r in rr],
                "seconds_per_seed": [r.seconds for r in rr],
                "realtime_factor_per_seed": [r.drive_seconds / r.seconds for r in rr],
                "calibration": _calibration_summary(rr),
                "end_norm_sq_per_seed": [r.end_norm_sq for r in rr],
                "end_norm_sq_mean": _mean_norm_sq(rr),
                "rejections_per_seed": [r.rejections for r in rr],
            }
        res["modes"][m] = per_s
    return res


def _mean_norm_sq(rr: list[Run]) -> float | None:
    """Mean over seeds and outages of the end-of-outage (e / sigma)^2 (1 if sigma is honest)."""
    v = [x for r in rr if r.end_norm_sq for x in r.end_norm_sq if x is not None]
    return float(np.mean(v)) if v else None


def render_sigma_and_rejections(results: dict, modes) -> list[str]:
    """Per mode: how honest sigma is at the end of the outages (mean square of error / sigma,
    east and north, over seeds and outages: 1 if honest), and strategy 5's rejected
    constraint rows per outage (mean over seeds)."""
    lines: list[str] = []
    for m in modes:
        per_s = results["modes"].get(m, {})
        rows = [(s, v) for s, v in per_s.items() if v.get("end_norm_sq_mean") is not None]
        if not rows:
            continue
        lines += [f"## {m}: (error / sigma)^2 at the end of the outages, east and north, mean over seeds and "
                  "outages (honest: 1; target for S5 [0.5, 2])", "",
                  "| strategy | " + " | ".join(f"S{s}" for s, _ in rows) + " |", "|---" * (1 + len(rows)) + "|",
                  "| mean square | " + " | ".join(f"{v['end_norm_sq_mean']:.2f}" for _, v in rows) + " |", ""]
        for s, v in per_s.items():
            rej = [r for r in v.get("rejections_per_seed") or [] if r]
            if not rej:
                continue
            n_out = len(rej[0]["outages"])
            lines += [f"## {m}: S{s} constraint rows rejected per outage (lateral / forward / vertical, of the "
                      "epochs), mean over seeds", "",
                      "| outage | lateral | forward | vertical | epochs |", "|---|---|---|---|---|"]
            for i in range(n_out):
                mean = {k: np.mean([r["outages"][i]["rejected"][k] for r in rej]) for k in ("lateral", "forward", "vertical")}
                ep = np.mean([r["outages"][i]["epochs"] for r in rej])
                lines.append(f"| {i + 1} | {mean['lateral']:.1f} | {mean['forward']:.1f} | {mean['vertical']:.1f} | {ep:.0f} |")
            tot = {k: np.mean([r["rejected"][k] for r in rej]) for k in ("lateral", "forward", "vertical")}
            lines += [f"| whole drive | {tot['lateral']:.1f} | {tot['forward']:.1f} | {tot['vertical']:.1f} | "
                      f"{np.mean([r['epochs'] for r in rej]):.0f} |", ""]
    return lines


def _calibration_summary(rr: list[Run]) -> dict | None:
    """Per calibration state: error/sigma at the drive's end per seed, its mean, and how many
    seeds are within 3 sigma (`vehnav.eval.calibration`); None when no run has calibration."""
    names = sorted({n for r in rr if r.calib_z for n in r.calib_z})
    if not names:
        return None
    out = {}
    for n in names:
        z = [r.calib_z[n] for r in rr if r.calib_z and n in r.calib_z]
        e = [r.calib_error[n] for r in rr if r.calib_error and n in r.calib_error]
        out[n] = {"z_per_seed": z, "error_per_seed": e, "z_mean": float(np.mean(z)),
                  "within_3_sigma": int(np.sum(np.abs(z) <= 3.0)), "n": len(z)}
    return out


def render_calibration(results: dict, modes) -> list[str]:
    """One table per mode: error/sigma of each calibration state at the drive's end, mean over
    seeds, and [seeds within 3 sigma / seeds]."""
    from vehnav.eval.calibration import ROWS as NAMES

    lines: list[str] = []
    for m in modes:
        per_s = {s: v["calibration"] for s, v in results["modes"].get(m, {}).items() if v.get("calibration")}
        if not per_s:
            continue
        names = [n for n in NAMES if any(n in c for c in per_s.values())]
        lines += [f"## {m}: calibration at the end of the drive, (estimate - truth) / sigma, mean over seeds "
                  "[seeds within 3 sigma / seeds]", "",
                  "| strategy | " + " | ".join(names) + " |", "|---" * (1 + len(names)) + "|"]
        for s, c in per_s.items():
            cells = [f"{c[n]['z_mean']:+.1f} [{c[n]['within_3_sigma']}/{c[n]['n']}]" if n in c else "—" for n in names]
            lines.append(f"| S{s} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _position_at(sol, t_gps_s: np.ndarray, max_gap_s: float = 1.5):
    """``sol``'s position available at each ``t_gps_s``: its first row at or after ``t`` (the
    row that has processed the epoch at ``t``), moved back to ``t`` with its velocity.
    Returns (mask of the times covered within ``max_gap_s``, positions at those times)."""
    t = np.asarray(t_gps_s, float)
    j = np.searchsorted(sol.t_gps_s, t - 1e-6)
    ok = j < sol.t_gps_s.size
    jj = np.minimum(j, sol.t_gps_s.size - 1)
    dt_s = sol.t_gps_s[jj] - t
    ok &= dt_s <= max_gap_s
    return ok, sol.r_e[jj[ok]] - sol.v_e[jj[ok]] * dt_s[ok, None]


def difference(sol, ref, outages=(), *, seed: int = 0, mode: str = "", strategy: int = 0) -> Difference:
    """Horizontal difference of ``sol`` from ``ref`` at ``sol``'s epochs (``ref`` taken as
    available at those times, `_position_at`), RMS over the drive and outside ``outages``."""
    from vehnav import frames
    from vehnav.eval.metrics import in_any_outage

    ok, r_ref = _position_at(ref, sol.t_gps_s)
    if not ok.any():
        raise ValueError("the two solutions share no epoch")
    r = sol.r_e[ok]
    llh = frames.ecef_to_llh(r)
    enu = np.einsum("nji,nj->ni", frames.R_e_n(llh[:, 0], llh[:, 1]), r - r_ref)
    h_m = np.hypot(enu[:, 0], enu[:, 1])
    g = ~in_any_outage(sol.t_gps_s[ok], outages)
    rms_g = float(np.sqrt(np.mean(h_m[g] ** 2))) if g.any() else float("nan")
    return Difference(seed, mode, strategy, float(np.sqrt(np.mean(h_m**2))), rms_g, float(h_m.max()))


def criteria(runs: list[Run], diffs: list[Difference], strategies) -> dict:
    """The modes' criteria against the filter (module docstring) from the runs of every mode; a part is left
    out when a mode it needs was not run. Means over the seeds each mode ran."""
    out: dict = {}

    def mean_over_seeds(mode, s, attr):
        rr = [getattr(r, attr) for r in runs if r.mode == mode and r.strategy == s]
        return np.mean(rr, axis=0) if rr else None

    inc: dict = {}
    for s in strategies:
        ekf_end, inc_end = mean_over_seeds("ekf", s, "end_m"), mean_over_seeds("incremental", s, "end_m")
        dd = [d for d in diffs if d.mode == "incremental" and d.strategy == s]
        if ekf_end is None or inc_end is None:
            continue
        ratio = inc_end / ekf_end
        per_seed = {r.seed: r.end_m for r in runs if r.mode == "ekf" and r.strategy == s}
        inc[str(s)] = {
            "rms_difference_m_mean": float(np.mean([d.rms_m for d in dd])) if dd else None,
            "rms_difference_with_gnss_m_mean": float(np.mean([d.rms_with_gnss_m for d in dd])) if dd else None,
            "max_difference_m": float(np.max([d.max_m for d in dd])) if dd else None,
            "rms_difference_m_per_seed": {str(d.seed): d.rms_m for d in dd},
            "rms_difference_with_gnss_m_per_seed": {str(d.seed): d.rms_with_gnss_m for d in dd},
            "rms_ok": bool(dd) and bool(np.mean([d.rms_m for d in dd]) <= RMS_DIFF_TARGET_M),
            "end_error_ratio": ratio.tolist(),
            "end_error_ratio_per_seed": {str(r.seed): (np.asarray(r.end_m) / np.asarray(per_seed[r.seed])).tolist()
                                         for r in runs if r.mode == "incremental" and r.strategy == s
                                         and r.seed in per_seed},
            "end_error_ratio_flagged_outages": [i + 1 for i, q in enumerate(ratio) if not abs(q - 1.0) <= END_RATIO_TOL],
        }
    if inc:
        out["incremental_vs_ekf"] = {"rms_target_m": RMS_DIFF_TARGET_M, "end_ratio_tolerance": END_RATIO_TOL,
                                     "per_strategy": inc}
    bat: dict = {}
    for s in strategies:
        ekf_end, bat_max = mean_over_seeds("ekf", s, "end_m"), mean_over_seeds("batch", s, "max_m")
        if ekf_end is None or bat_max is None:
            continue
        bound = BATCH_FACTOR * ekf_end
        bat[str(s)] = {"batch_max_error_m_mean": bat_max.tolist(), "bound_m": bound.tolist(),
                       "ratio_to_ekf_end": (bat_max / ekf_end).tolist(),
                       "failed_outages": [i + 1 for i in range(bound.size) if not bat_max[i] <= bound[i]]}
    if bat:
        out["batch_vs_ekf"] = {"factor": BATCH_FACTOR, "per_strategy": bat}
    return out


def render_criteria(crit: dict) -> list[str]:
    lines: list[str] = []
    inc = crit.get("incremental_vs_ekf")
    if inc:
        lines += [f"## incremental vs ekf: horizontal difference (target RMS <= {inc['rms_target_m'] * 100:.0f} cm) and "
                  f"end-of-outage error ratio incremental/ekf (flag ! outside 1 ± {inc['end_ratio_tolerance']:.2f}), "
                  "mean over seeds", ""]
        n_out = max(len(v["end_error_ratio"]) for v in inc["per_strategy"].values())
        lines += ["| strategy | RMS over drive [cm] | RMS with GNSS [cm] | max [cm] | "
                  + " | ".join(f"ratio outage {i + 1}" for i in range(n_out)) + " |",
                  "|---" * (4 + n_out) + "|"]
        for s, v in inc["per_strategy"].items():
            def cm(x):
                return "—" if x is None else f"{x * 100:.2f}"
            rms = cm(v["rms_difference_m_mean"]) + ("" if v["rms_ok"] else " !")
            cells = [f"{q:.2f}" + (" !" if i + 1 in v["end_error_ratio_flagged_outages"] else "")
                     for i, q in enumerate(v["end_error_ratio"])]
            lines.append(f"| S{s} | {rms} | {cm(v['rms_difference_with_gnss_m_mean'])} | {cm(v['max_difference_m'])} | "
                         + " | ".join(cells) + " |")
        lines.append("")
    bat = crit.get("batch_vs_ekf")
    if bat:
        n_out = max(len(v["bound_m"]) for v in bat["per_strategy"].values())
        lines += [f"## batch vs ekf: batch max in-outage error / ekf end-of-outage error (target <= {bat['factor']:.2f}; "
                  "flag ! fails), means over seeds", "",
                  "| strategy | " + " | ".join(f"outage {i + 1}" for i in range(n_out)) + " |", "|---" * (1 + n_out) + "|"]
        for s, v in bat["per_strategy"].items():
            cells = [f"{q:.2f} ({m:.2f} m)" + (" !" if i + 1 in v["failed_outages"] else "")
                     for i, (q, m) in enumerate(zip(v["ratio_to_ekf_end"], v["batch_max_error_m_mean"]))]
            lines.append(f"| S{s} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def render_markdown(results: dict, modes, strategies) -> str:
    from vehnav.eval.metrics import table2_markdown

    seeds = results.get("seeds", [])
    lines = [f"# vehnav bench: seeds {', '.join(map(str, seeds))}", ""]
    if results.get("simulator") == "paper-no-wheel-slip":
        lines += ["Diagnostic drives: wheel speeds without tyre longitudinal slip (`--no-wheel-slip`).", ""]
    for m in modes:
        per_s = results["modes"].get(m, {})
        if not per_s:
            continue
        end = {int(s): v["end_error_m_mean"] for s, v in per_s.items()}
        mx = {int(s): v["max_error_m_mean"] for s, v in per_s.items()}
        lines += [f"## {m}: horizontal error at the end of each outage [m], mean over seeds (max inside the outage)", "",
                  table2_markdown(end, title=m, max_errors_m=mx), ""]
        lines += ["| strategy | RMS with GNSS [cm] | NEES E N U | real time factor | run time [s] |", "|---|---|---|---|---|"]
        for s, v in per_s.items():
            nees = "—" if v["nees_enu_mean"] is None else " ".join(f"{x:.2f}" for x in v["nees_enu_mean"])
            lines.append(f"| S{s} | {v['rms_horizontal_with_gnss_m_mean'] * 100:.2f} | {nees} | "
                         f"{v['realtime_factor_mean']:.0f}x | {v['seconds_mean']:.1f} |")
        lines.append("")
    lines += render_sigma_and_rejections(results, modes)
    lines += render_criteria(results.get("criteria", {}))
    lines += render_calibration(results, modes)
    return "\n".join(lines)
