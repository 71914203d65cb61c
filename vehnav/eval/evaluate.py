"""Evaluate solutions against a drive's truth: `evaluate(drive, solutions) -> dict`.

The reference is truth.csv (a simulated drive, or a real drive's reference pose, on the
fixes' clock by ``[truth] time_offset_s``), else the drive's own gnss_fix.csv (a real drive
with RTK fixes, drive 0708): the solution's antenna against the fixes
(`vehnav.eval.metrics.antenna_errors_vs_fixes`). With GNSS those are the fixes the
estimator was fed (their difference tests consistency, not accuracy); inside the
``[[outage]]`` windows they were dropped and are an independent reference.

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


SKIP_START_S = 60.0           # the default start left out of the with-GNSS statistics (convergence) ...
SKIP_START_SHARE = 0.25       # ... at most this share of a shorter drive's span


def default_skip_start_s(span_s: float) -> float:
    """`SKIP_START_S`, or a quarter of a drive shorter than four times that (the 60-s RAV4 segment: 15 s)."""
    return min(SKIP_START_S, SKIP_START_SHARE * span_s)


def evaluate(drive, solutions, out_dir: str | Path | None = None, *, skip_start_s: float | None = None,
             recovery_s: float = 10.0, plot: bool = True, mode: str | None = None, strategy: int | None = None,
             say: Callable[[str], None] = print) -> dict:
    """Evaluate solution CSV files against ``drive`` (a directory with truth.csv, or with
    gnss_fix.csv as the reference: module docstring).

    ``skip_start_s``: None is `default_skip_start_s` of each solution's span.
    ``mode``/``strategy``: the estimator that wrote them, for the WSS model's optimum
    (default: each solution's sidecar). Writes ``evaluation.json`` (and ``outages.png``
    unless ``plot`` is false) into ``out_dir`` (default: beside the first solution);
    ``say`` prints the report lines. Returns the report by solution label.
    """
    from vehnav.eval.metrics import antenna_errors_vs_fixes, position_errors, summarize_errors
    from vehnav.io.drive_dir import read_drive
    from vehnav.io.solution_csv import read_solution_csv

    root = Path(drive)
    drv = read_drive(root)
    if drv.truth is None and drv.gnss_fix is None:
        raise EvaluationError(f"{root}: no truth.csv and no gnss_fix.csv: nothing to evaluate against")
    reference = "truth" if drv.truth is not None else "gnss_fix"
    if reference == "gnss_fix":
        say(f"{root}: no truth.csv: each solution's antenna against gnss_fix.csv's fixes (with GNSS the fixes it was "
            f"fed: consistency, not accuracy; inside the [[outage]] windows an independent reference)")

    def errors_of(sol):
        if reference == "truth":
            return position_errors(sol, drv.truth)
        return antenna_errors_vs_fixes(sol, drv.gnss_fix, drv.config.gnss.antenna_lever_b_m)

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
        _check_overlap(f, sol, drv.truth.t_gps_s if reference == "truth" else drv.gnss_fix.t_gps_s, root, reference)
        skip = default_skip_start_s(float(sol.t_gps_s[-1] - sol.t_gps_s[0])) if skip_start_s is None else skip_start_s
        err = errors_of(sol)
        try:
            s = summarize_errors(err, outages, skip_start_s=skip, recovery_s=recovery_s)
        except ValueError as exc:
            raise EvaluationError(f"{f}: {exc} (--skip-start-s {skip:g}, --recovery-s {recovery_s:g})") from None
        errors[label] = err
        nees = "n/a" if s.nees_per_axis is None else " ".join(f"{x:.2f}" for x in s.nees_per_axis)
        say(f"{label}: {s.n_epochs} epochs; with GNSS: horizontal RMS {s.rms_horizontal_with_gnss_m * 100:.2f} cm, "
            f"3-D RMS {s.rms_3d_with_gnss_m * 100:.2f} cm, NEES E N U {nees}"
            + (f"; {s.n_outside_truth} epochs " + ("outside the truth span" if reference == "truth" else
                                                     "without a fix within 0.1 s") + " (not evaluated)"
               if s.n_outside_truth else ""))
        for o in s.outages:
            say(f"  outage {o.label:>2s}: end {o.end_error_m:7.3f} m   max {o.max_error_m:7.3f} m")
        r = {"reference": reference, "skip_start_s": skip,
             "rms_horizontal_with_gnss_m": s.rms_horizontal_with_gnss_m, "rms_3d_with_gnss_m": s.rms_3d_with_gnss_m,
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


def _check_overlap(path, sol, t_ref, root, reference="truth") -> None:
    t, tt = sol.t_gps_s, t_ref
    if t.size == 0 or not np.any((t >= tt[0]) & (t <= tt[-1])):
        span = f"{t[0]:.1f}-{t[-1]:.1f}" if t.size else "no rows"
        what = "the truth's" if reference == "truth" else "the fixes'"
        raise EvaluationError(f"{path}: no epoch inside {what} span ({tt[0]:.1f}-{tt[-1]:.1f} GPS s) of {root} "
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
