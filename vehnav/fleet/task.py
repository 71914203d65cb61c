"""One drive of a fleet, as it runs on a worker: `solve_drive(job, emit) -> row`.

The drive goes through the front door, `vehnav.api.solve`, and is written with
`vehnav.api.Result.write` into ``OUT/<drive name>`` (the layout of ``vehnav solve``, atomic,
locked), its `vehnav.fleet.drives.stamp` in ``info.json``. A drive whose output is complete
and matching (`vehnav.fleet.drives.is_complete`) is skipped unless ``force``. Where the
drive has a truth (``truth.csv``), the solution is evaluated (`vehnav.eval.evaluate`,
``evaluation.json`` beside it). Every failure, of the input or of the estimation, becomes a
row with status ``failed`` and the message; nothing is raised.
"""

from __future__ import annotations

import json
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

OK, FAILED, SKIPPED = "ok", "failed", "skipped"
CPU_KEY = "solve_cpu_s"         # info.json: the solve's process CPU time (written by the fleet)
COLUMNS = ("drive", "status", "mode", "strategy", "run_time_s", "cpu_time_s", "realtime_factor", "n_epochs",
           "span_s", "fix_rate", "rms_h_with_gnss_m", "outage_end_errors_m", "outage_max_errors_m", "drive_dir",
           "message")
"""fleet.csv: ``run_time_s`` the solve's wall time (the earlier run's for a skipped drive),
``cpu_time_s`` its worker process's CPU time (below ``run_time_s``: the worker waited for a
core), ``realtime_factor`` drive span / run time, ``fix_rate`` share of GNSS epochs with fixed
ambiguities, ``rms_h_with_gnss_m`` horizontal RMS with GNSS and ``outage_*_errors_m``
(``;``-separated, one per ``[[outage]]``) against the truth when the drive has one."""


@dataclass(frozen=True)
class DriveJob:
    """What a worker needs for one drive (plain data: it is pickled to the worker)."""

    name: str
    drive_dir: str
    out_dir: str
    mode: str
    strategy: int
    options_text: str | None = None     # an --options file's text, applied over the drive's [estimator]
    options_name: str | None = None     # that file's path (for messages)
    force: bool = False


def _options(job: DriveJob, base):
    """The exact options of the run: ``job``'s options text over the drive's ``base``."""
    if job.options_text is None:
        return base
    import tempfile

    from vehnav.options import Options

    with tempfile.TemporaryDirectory() as tmp:        # Options.from_toml reads a file: the client's text
        p = Path(tmp) / Path(job.options_name or "options.toml").name
        p.write_text(job.options_text, encoding="utf-8")
        try:
            return Options.from_toml(p, base=base)
        except ValueError as exc:                      # name the user's file, not the copy
            raise type(exc)(str(exc).replace(str(p), job.options_name or "options")) from None


def _throttled(emit: Callable, name: str, min_interval_s: float = 0.5):
    """``progress(fraction, message)`` for `vehnav.api.solve` that emits ``(name, fraction,
    message)`` at most every ``min_interval_s`` (and always the end)."""
    last = [0.0]

    def progress(frac: float, message: str) -> None:
        now = time.monotonic()
        if frac >= 1.0 or now - last[0] >= min_interval_s:
            last[0] = now
            emit((name, float(frac), message))
    return progress


def solve_drive(job: DriveJob, emit: Callable = lambda payload: None) -> dict:
    """Solve, write and evaluate one drive (module docstring); returns its fleet.csv row
    (`COLUMNS`, values not yet formatted). ``emit((name, fraction, message))`` reports the
    solve's progress."""
    from vehnav.api import input_errors

    t0 = time.perf_counter()
    row = {"drive": job.name, "mode": job.mode, "strategy": job.strategy, "drive_dir": job.drive_dir}
    try:
        return {**row, **_solve(job, emit)}
    except input_errors() as exc:
        return {**row, "status": FAILED, "run_time_s": time.perf_counter() - t0, "message": str(exc)}
    except Exception as exc:                 # noqa: BLE001 -- an estimation failure: recorded, the others go on
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return {**row, "status": FAILED, "run_time_s": time.perf_counter() - t0,
                "message": f"{type(exc).__name__}: {' '.join(str(exc).split())} "
                           f"({Path(where.filename).name}:{where.lineno})"}


def _solve(job: DriveJob, emit: Callable) -> dict:
    from vehnav.api import solve
    from vehnav.config import load_config
    from vehnav.fleet.drives import DRIVE_TOML, STAMP_KEY, is_complete, stamp
    from vehnav.io.drive_dir import read_drive
    from vehnav.io.output_dir import check_target, locked

    root, out = Path(job.drive_dir), Path(job.out_dir)
    config = load_config(root / DRIVE_TOML)
    opts = _options(job, config.estimator)
    expected = stamp(root, config, job.mode, job.strategy, opts)
    if not job.force and is_complete(out, expected, opts):
        info = json.loads((out / "info.json").read_text())
        return {"status": SKIPPED, **_info_columns(info), **_metrics(root, config, out, reuse=True)}
    check_target(out, job.mode, job.strategy, force=job.force)
    with locked(out):                        # one writer per drive output, as `vehnav solve`
        drive = read_drive(root, with_truth=False, imu_gaps="allow")   # solve splits at IMU gaps
        cpu0 = time.process_time()
        res = solve(drive, job.mode, job.strategy, opts, progress=_throttled(emit, job.name))
        res.info[CPU_KEY] = time.process_time() - cpu0
        res.info[STAMP_KEY] = expected
        res.write(out, lock=False)
    return {"status": OK, **_info_columns(res.info), **_metrics(root, config, out, reuse=False)}


def _info_columns(info: dict) -> dict:
    return {"run_time_s": info.get("solve_wall_s"), "cpu_time_s": info.get(CPU_KEY),
            "realtime_factor": info.get("x_realtime"), "n_epochs": info.get("n_rows"), "span_s": info.get("span_s"),
            "fix_rate": info.get("fixed_fraction")}


def _metrics(root: Path, config, out: Path, reuse: bool) -> dict:
    """Accuracy against the drive's truth (none: empty): `vehnav.eval.evaluate` of the solution
    (``reuse``: its ``evaluation.json`` when there is one; the output directory is replaced
    as a whole, so one inside it belongs to this solution)."""
    if not (root / config.files.truth).is_file():
        return {}
    ev_path = out / "evaluation.json"
    report = None
    if reuse and ev_path.is_file():
        try:
            report = json.loads(ev_path.read_text())
        except ValueError:
            report = None
    if report is None:
        from vehnav.eval.evaluate import EvaluationError, evaluate

        try:
            report = evaluate(root, out / "solution.csv", out_dir=out, plot=False, say=lambda line: None)
        except EvaluationError as exc:
            return {"message": f"not evaluated: {exc}"}
    (r,) = report.values()
    outages = r.get("outages", [])
    return {"rms_h_with_gnss_m": r.get("rms_horizontal_with_gnss_m"),
            "outage_end_errors_m": [o["end_error_m"] for o in outages],
            "outage_max_errors_m": [o["max_error_m"] for o in outages]}
