"""``vehnav bench``: simulate seeds, run modes x strategies on the same data, and print and
save the comparison (markdown + JSON + PNG): the paper's Table 2 per mode (end-of-outage
horizontal error averaged over seeds, average, % improvement over strategy 1) with the
published values beside it, the maximum in-outage error, RMS with GNSS, NEES, and run time
as a multiple of real time.

Estimators are reached through one contract: a function
``solve_drive(drive, strategy, progress=None) -> Solution`` per mode (`ESTIMATORS`), given
a drive read *without* truth. Truth is read separately, only for evaluation.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

# mode -> "module:function" implementing solve_drive(drive, strategy, progress=None)
ESTIMATORS: dict[str, str] = {
    "ekf": "vehnav.ekf.cli:solve_drive",
    "incremental": "vehnav.graph.online:solve_incremental",
    "batch": "vehnav.graph.cli:solve_batch",
}
SIMULATOR = "vehnav.sim.simulate:simulate_paper"   # simulate_paper(out_dir, seed, duration_s=None) -> Path


def _resolve(spec: str) -> Callable:
    mod, fn = spec.split(":")
    return getattr(importlib.import_module(mod), fn)


def parse_seeds(text: str) -> list[int]:
    """'1-10' or '1,3,5' or '4' -> list of ints."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    if not out:
        raise argparse.ArgumentTypeError(f"no seeds in {text!r}")
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seeds", type=parse_seeds, default=[1], help="seeds, e.g. 1-10 or 1,2,5 (default 1)")
    p.add_argument("--modes", default="ekf,incremental,batch", help="comma-separated modes (default all three)")
    p.add_argument("--strategies", default="1,2,3,4", help="comma-separated strategies (default 1,2,3,4)")
    p.add_argument("--duration-s", type=float, default=None, help="shortened scenario length (default: the full drive)")
    p.add_argument("--out", "-o", default="bench-out", help="output directory (default ./bench-out)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress display")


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


@dataclass
class Progress:
    quiet: bool = False
    stream: object = field(default=sys.stderr)

    def __call__(self, msg: str) -> None:
        if not self.quiet:
            print(msg, file=self.stream, flush=True)


def run_bench(seeds, modes, strategies, out_dir: Path, *, duration_s=None, simulate=None, estimators=None,
              progress: Progress | None = None) -> dict:
    """Run the benchmark; returns the JSON-able results and writes report.md, results.json, PNGs."""
    from vehnav.eval.metrics import position_errors, summarize
    from vehnav.io.drive_dir import read_drive, read_truth

    progress = progress or Progress()
    simulate = simulate or _resolve(SIMULATOR)
    estimators = estimators or {m: _resolve(ESTIMATORS[m]) for m in modes}
    out_dir.mkdir(parents=True, exist_ok=True)
    runs: list[Run] = []
    first_errors: dict[str, object] = {}
    first_truth = first_outages = None
    n_total = len(seeds) * len(modes) * len(strategies)
    done = 0
    for seed in seeds:
        progress(f"[seed {seed}] simulating ...")
        t0 = time.perf_counter()
        root = Path(simulate(out_dir / f"drive-seed{seed}", seed, duration_s=duration_s))
        progress(f"[seed {seed}] simulated {root} in {time.perf_counter() - t0:.1f} s")
        drive = read_drive(root, with_truth=False)
        truth = read_truth(root / drive.config.files.truth)
        outages = drive.config.outages
        t_a, t_b = drive.time_span_gps_s()
        for mode in modes:
            for s in strategies:
                t0 = time.perf_counter()
                sol = estimators[mode](drive, s, progress=None if progress.quiet else progress)
                dt = time.perf_counter() - t0
                summ = summarize(sol, truth, outages, skip_start_s=60.0, recovery_s=10.0)
                runs.append(Run(seed, mode, s, dt, t_b - t_a, summ.rms_horizontal_with_gnss_m, summ.nees_per_axis,
                                [o.end_error_m for o in summ.outages], [o.max_error_m for o in summ.outages]))
                done += 1
                progress(f"[{done}/{n_total}] seed {seed} {mode:11s} S{s}: {dt:6.1f} s ({(t_b - t_a) / dt:6.1f}x real time), "
                         f"RMS with GNSS {summ.rms_horizontal_with_gnss_m * 100:.1f} cm, end of outages "
                         + " ".join(f"{o.end_error_m:.2f}" for o in summ.outages) + " m")
                if seed == seeds[0]:
                    first_errors[f"{mode} S{s}"] = position_errors(sol, truth)
        if seed == seeds[0]:
            first_truth, first_outages = truth, outages
    results = aggregate(runs, modes, strategies)
    results["seeds"] = list(seeds)
    (out_dir / "results.json").write_text(json.dumps(results, indent=2))
    report = render_markdown(results, modes, strategies)
    pngs = []
    if first_outages:
        from vehnav.eval.report import plot_outages
        pngs.append(plot_outages(first_errors, first_truth, first_outages, out_dir / f"outages_seed{seeds[0]}.png"))
    report += "\n" + "\n".join(f"![{p.name}]({p.name})" for p in pngs) + "\n"
    (out_dir / "report.md").write_text(report)
    results["report"] = str(out_dir / "report.md")
    return results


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
                "end_error_m_per_seed": [r.end_m for r in rr],
                "rms_horizontal_with_gnss_m_mean": float(np.mean([r.rms_h_m for r in rr])),
                "nees_enu_mean": np.mean(nees, axis=0).tolist() if nees else None,
                "realtime_factor_mean": float(np.mean([r.drive_seconds / r.seconds for r in rr])),
                "seconds_mean": float(np.mean([r.seconds for r in rr])),
                "n_seeds": len(rr),
            }
        res["modes"][m] = per_s
    return res


def render_markdown(results: dict, modes, strategies) -> str:
    from vehnav.eval.metrics import table2_markdown

    seeds = results.get("seeds", [])
    lines = [f"# vehnav bench: seeds {', '.join(map(str, seeds))}", ""]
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
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    bad = [m for m in modes if m not in ESTIMATORS]
    if bad:
        raise SystemExit(f"vehnav bench: unknown mode(s) {', '.join(bad)}; choose from {', '.join(ESTIMATORS)}")
    strategies = [int(s) for s in args.strategies.split(",")]
    if any(s not in (1, 2, 3, 4) for s in strategies):
        raise SystemExit("vehnav bench: strategies are 1, 2, 3, 4")
    from vehnav.cli import import_optional, not_implemented

    for spec, issue in [(SIMULATOR, 3)] + [(ESTIMATORS[m], {"ekf": 5, "batch": 6, "incremental": 7}[m]) for m in modes]:
        mod, fn = spec.split(":")
        module = import_optional(mod)
        if module is None or not hasattr(module, fn):
            return not_implemented(f"vehnav bench ({spec})", issue)
    out = Path(args.out)
    results = run_bench(args.seeds, modes, strategies, out, duration_s=args.duration_s, progress=Progress(args.quiet))
    print((out / "report.md").read_text())
    print(f"report: {results['report']}")
    return 0
