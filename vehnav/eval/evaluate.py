"""Evaluate solutions against a drive's truth: `evaluate(drive, solutions) -> dict`.

Per solution: horizontal and 3-D RMS with GNSS, NEES per ENU axis, the outage table (end
and maximum horizontal error), and on a simulated drive (``truth.toml``) the calibration
at the solution's end against the truth (`vehnav.eval.calibration`) and against the WSS
model's optimum for the estimator and options that made it (`vehnav.eval.model_fit`).
The estimator, strategy and options are read from the solution's sidecar files
(``info.json``, ``options.toml``, written by `vehnav.api.Result.write`), or given.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import numpy as np

from vehnav.io.output_dir import write_text
from vehnav.options import Options


class EvaluationError(ValueError):
    """A solution that cannot be evaluated against the drive (message names the file)."""


def sidecar(solution_csv: str | Path) -> tuple[str | None, int | None, Options | None]:
    """``(mode, strategy, options)`` from the ``info.json`` and ``options.toml`` beside a
    solution (None for what is not there)."""
    d = Path(solution_csv).resolve().parent
    mode = strategy = opts = None
    info = d / "info.json"
    if info.is_file():
        data = json.loads(info.read_text())
        mode, strategy = data.get("estimator"), data.get("strategy")
    if (d / "options.toml").is_file():
        opts = Options.from_toml(d / "options.toml")
    from vehnav.strategies import parse

    return mode, (parse(strategy) if strategy is not None else None), opts


def evaluate(drive, solutions, out_dir: str | Path | None = None, *, skip_start_s: float = 60.0,
             recovery_s: float = 10.0, plot: bool = True, mode: str | None = None, strategy: int | None = None,
             say: Callable[[str], None] = print) -> dict:
    """Evaluate solution CSV files against ``drive`` (a directory with truth.csv).

    ``mode``/``strategy``: the estimator that wrote them, for the WSS model's optimum
    (default: each solution's sidecar). Writes ``evaluation.json`` (and ``outages.png``
    unless ``plot`` is false) into ``out_dir`` (default: beside the first solution);
    ``say`` prints the report lines. Returns the report by solution label.
    """
    from vehnav.eval.metrics import position_errors, summarize
    from vehnav.io.drive_dir import read_drive
    from vehnav.io.solution_csv import read_solution_csv

    root = Path(drive)
    drv = read_drive(root)
    if drv.truth is None:
        raise EvaluationError(f"{root}: no truth.csv: nothing to evaluate against")
    solutions = [solutions] if isinstance(solutions, (str, Path)) else list(solutions)
    if drv.config.truth is not None and drv.config.truth.time_offset_s:
        say(f"{root}: truth.csv compared with its stamps moved by [truth] time_offset_s = "
            f"{drv.config.truth.time_offset_s:+.4f} s (onto the GNSS fixes' clock; 0 compares on its own stamps)")
    truth_toml = root / "truth.toml"
    if not truth_toml.is_file():
        say(f"{root}: no truth.toml (not a simulated drive): the calibration is not evaluated")
    outages = drv.config.outages
    out = Path(out_dir) if out_dir else Path(solutions[0]).resolve().parent
    out.mkdir(parents=True, exist_ok=True)
    report, errors = {}, {}
    for f in solutions:
        label = Path(f).stem if len(solutions) == 1 else f"{Path(f).resolve().parent.name}/{Path(f).stem}"
        sol = read_solution_csv(f, label=label)
        _check_overlap(f, sol, drv.truth, root)
        try:
            s = summarize(sol, drv.truth, outages, skip_start_s=skip_start_s, recovery_s=recovery_s)
        except ValueError as exc:
            raise EvaluationError(f"{f}: {exc} (--skip-start-s {skip_start_s:g}, --recovery-s {recovery_s:g})") from None
        errors[label] = position_errors(sol, drv.truth)
        nees = "n/a" if s.nees_per_axis is None else " ".join(f"{x:.2f}" for x in s.nees_per_axis)
        say(f"{label}: {s.n_epochs} epochs; with GNSS: horizontal RMS {s.rms_horizontal_with_gnss_m * 100:.2f} cm, "
            f"3-D RMS {s.rms_3d_with_gnss_m * 100:.2f} cm, NEES E N U {nees}"
            + (f"; {s.n_outside_truth} epochs outside the truth span (not evaluated)" if s.n_outside_truth else ""))
        for o in s.outages:
            say(f"  outage {o.label:>2s}: end {o.end_error_m:7.3f} m   max {o.max_error_m:7.3f} m")
        r = {"rms_horizontal_with_gnss_m": s.rms_horizontal_with_gnss_m, "rms_3d_with_gnss_m": s.rms_3d_with_gnss_m,
             "nees_per_axis_enu": s.nees_per_axis, "n_epochs": s.n_epochs, "outages": [o.__dict__ for o in s.outages]}
        m_side, s_side, opts = sidecar(f)
        m_used, s_used = mode or m_side, strategy or s_side
        r.update(estimator=m_used, strategy=s_used, options_file=opts is not None)
        if truth_toml.is_file():
            cal = _calibration(sol, drv, truth_toml, m_used, s_used, opts, say)
            if cal is not None:
                r["calibration"] = cal
        report[label] = r
    write_text(out / "evaluation.json", json.dumps(report, indent=2))
    say(f"wrote {out / 'evaluation.json'}")
    if outages and plot:
        from vehnav.eval.report import plot_outages

        say(f"wrote {plot_outages(errors, drv.truth, outages, out / 'outages.png')}")
    return report


def _check_overlap(path, sol, truth, root) -> None:
    t, tt = sol.t_gps_s, truth.t_gps_s
    if t.size == 0 or not np.any((t >= tt[0]) & (t <= tt[-1])):
        span = f"{t[0]:.1f}-{t[-1]:.1f}" if t.size else "no rows"
        raise EvaluationError(f"{path}: no epoch inside the truth's span ({tt[0]:.1f}-{tt[-1]:.1f} GPS s) of {root} "
                              f"(the solution: {span}): is it this drive's solution?")


def _calibration(sol, drv, truth_toml: Path, mode, strategy, opts, say) -> dict | None:
    from vehnav.eval.calibration import check_at_end

    model_rows = {}
    if mode in ("ekf", "incremental", "batch") and strategy is not None:
        from vehnav.eval.model_fit import model_truth_for

        model_rows = model_truth_for(drv.truth, truth_toml, drv.config.wheels, mode, strategy, opts)
        if opts is None:
            say("  no options.toml beside the solution: the WSS model's optimum assumes the default options")
    cal = check_at_end(sol, drv.truth, truth_toml, model_rows)
    if cal is None:
        say("  no calibration columns in this solution (e.g. rtk, or strategy 1 without them)")
        return None
    say(f"  calibration at t = {cal.t_gps_s:.1f} s, (estimate - truth) / sigma:")
    for name, z in cal.z.items():
        say(f"    {name:31s} {z:+8.2f}   (error {cal.error[name]:+.3e})")
    return {"t_gps_s": cal.t_gps_s, "z": cal.z, "error": cal.error}
