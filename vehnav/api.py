"""The front door: `solve` a drive with one estimator, get a `Result`, `Result.write` it.

Every caller (the ``vehnav`` command, `vehnav.bench`, `vehnav.fleet`, `vehnav.demo`, scripts) goes through
`solve`; the estimators behind it are

* ``"ekf"``: the paper's error-state Kalman filter (`vehnav.ekf.run.run_ekf`);
* ``"incremental"``: the fixed-lag iSAM2 smoother's latest state, the real-time answer
  (`vehnav.graph.online.run_incremental`);
* ``"batch"``: the Levenberg-Marquardt smoother of the whole drive
  (`vehnav.graph.smoother.solve_batch`).

Strategies are the paper's: 1 GPS/INS; 2 + GL/YRS + WSS with two non-holonomic
constraints (case I); 3 + lateral velocity from GL/YRS (case II); 4 + WSS decomposed by
the rear side-slip angle (case III).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from vehnav.drive import Drive
from vehnav.options import Options
from vehnav.solution import Solution

MODES = ("ekf", "incremental", "batch")
log = logging.getLogger(__name__)
STRATEGIES = (1, 2, 3, 4, 5, "nhc", "nhc+wheels", "nhc+speed")   # `vehnav.strategies`
Progress = Callable[[float, str], None]
"""``progress(fraction, message)``: ``fraction`` in [0, 1] of the run, ``message`` what is done."""


class SolveInputError(ValueError):
    """A mode, strategy or drive that cannot be solved as asked (the message says what is missing)."""


@dataclass
class Result:
    """One estimator run: the solution, what happened (``info``), the exact options used."""

    solution: Solution
    info: dict
    options: Options
    mode: str
    strategy: int | str
    smoothed: Solution | None = None     # incremental with ``options.incremental.smoothed``
    outages: tuple = field(default=(), repr=False)   # the drive's [[outage]] windows (for the track)

    def write(self, out_dir: str | Path, lock: bool = True) -> Path:
        """Write ``solution.csv``, ``track.geojson`` (with the outage segments),
        ``info.json`` and ``options.toml`` (and ``solution-smoothed.csv``) as the directory
        ``out_dir``, replacing it as a whole (`vehnav.io.output_dir.replace_dir`: a killed
        write leaves the previous solution intact). ``lock``: hold the directory's lock
        while writing (false when the caller holds it). Returns the path of ``solution.csv``."""
        from vehnav.io.output_dir import locked, replace_dir

        out = Path(out_dir)
        with (locked(out) if lock else contextlib.nullcontext()):
            replace_dir(out, self._write_files)
        return out / "solution.csv"

    def _write_files(self, d: Path) -> None:
        from vehnav.io.solution_csv import write_geojson_track, write_solution_csv

        sol = self.solution
        write_solution_csv(sol, d / "solution.csv")
        if self.smoothed is not None:
            write_solution_csv(self.smoothed, d / "solution-smoothed.csv")
        tracks = {f"{self.mode} strategy {self.strategy}": sol.r_e}
        for o in self.outages:
            m = (sol.t_gps_s >= o.start_gps_s) & (sol.t_gps_s <= o.end_gps_s)
            if m.sum() >= 2:
                tracks[f"outage {o.label or ''}".strip()] = sol.r_e[m]
        write_geojson_track(d / "track.geojson", tracks, {"mode": self.mode, "strategy": self.strategy})
        info = {k: v for k, v in self.info.items() if not isinstance(v, (list, np.ndarray)) or len(v) <= 16}
        (d / "info.json").write_text(json.dumps(info, indent=2, default=_json_default))
        self.options.write(d / "options.toml")

    def summary(self) -> str:
        """One line: epochs, span, real-time factor, share of GNSS epochs with fixed ambiguities."""
        i = self.info
        gnss = (f"RTK-fixed fixes used at {100 * i['fixed_fraction']:.0f} % of the GNSS epochs (loose GNSS)"
                if i.get("gnss_coupling") == "loose" else
                f"ambiguities fixed at {100 * i['fixed_fraction']:.0f} % of the GNSS epochs")
        return (f"{self.mode} strategy {self.strategy}: {i['n_rows']} epochs over {i['span_s']:.0f} s, "
                f"{i['x_realtime']:.1f}x real time, " + gnss)


def _json_default(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if dataclasses.is_dataclass(x):
        return dataclasses.asdict(x)
    return str(x)


def input_errors() -> tuple[type, ...]:
    """The exceptions by which vehnav reports a problem with the user's input (a file, a
    line, a key, an option; the message says what was expected), as opposed to a failure
    while estimating: the command line prints them as one line with exit status 2, the
    fleet records their message as it is."""
    from vehnav.config import ConfigError
    from vehnav.eval.evaluate import EvaluationError
    from vehnav.gnss.ephemeris import EphemerisError
    from vehnav.io.csvtable import DriveFormatError
    from vehnav.io.output_dir import OutputError
    from vehnav.io.rinex import RinexError
    from vehnav.sim.scenario import ScenarioError

    return (ConfigError, DriveFormatError, RinexError, EphemerisError, ScenarioError, OutputError,
            EvaluationError, SolveInputError)


def _drive_and_options(drive, options) -> tuple[Drive, Options]:
    if not isinstance(drive, Drive):
        from vehnav.io.drive_dir import read_drive

        drive = read_drive(drive, with_truth=False, imu_gaps="allow")   # `solve` splits at IMU gaps
    if drive.truth is not None:
        drive = dataclasses.replace(drive, truth=None)      # no estimator ever sees the truth
    if options is None:
        opts = drive.config.estimator
    elif isinstance(options, Options):
        opts = options
    else:
        opts = Options.from_toml(options, base=drive.config.estimator)
    if opts != drive.config.estimator:
        drive = dataclasses.replace(drive, config=dataclasses.replace(drive.config, estimator=opts))
    return drive, opts


def _check_drive(drive: Drive, mode: str, strategy: int) -> None:
    if mode not in MODES:
        raise SolveInputError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    from vehnav import strategies as ST

    if strategy not in STRATEGIES:
        raise SolveInputError(f"strategy must be one of 1, 2, 3, 4, 5, 'nhc', 'nhc+wheels', 'nhc+speed', "
                              f"got {strategy!r}")
    if drive.imu is None:
        raise SolveInputError(f"{drive.root}: mode {mode} needs an IMU stream (imu.csv)")
    from vehnav.gnss.loose import coupling

    try:
        coupling(drive)                      # tight needs the RINEX files, loose gnss_fix.csv
    except ValueError as exc:
        raise SolveInputError(str(exc)) from None
    missing = ST.missing_streams(drive, strategy)
    if missing:
        raise SolveInputError(f"{drive.root}: strategy {strategy} needs " + " and ".join(missing))


def solve(drive: Drive | str | Path, mode: str, strategy: int = 1, options: Options | str | Path | None = None,
          progress: Progress | None = None, checks: bool = True) -> Result:
    """Estimate a drive's trajectory.

    Parameters
    ----------
    drive : Drive or path
        A `Drive`, or its directory (read here); its truth, if any, is never passed on.
    mode : {"ekf", "incremental", "batch"}
        The estimator (module docstring).
    strategy : {1, 2, 3, 4, 5, "nhc", "nhc+wheels", "nhc+speed"}
        The paper's integration strategy, or a constraint strategy (`vehnav.strategies`).
    options : Options, path or None
        Estimator options; a path is a TOML file of ``[estimator]`` tables applied over the
        drive's; None: the drive's ``[estimator]`` table (defaults where it has none).
    progress : callable or None
        ``progress(fraction, message)`` during the run.
    checks : bool
        Check the drive against its own GNSS observations first
        (`vehnav.io.gnss_plausibility.check_gnss`: the base position, swapped files, time
        offsets, gyro, accelerometer and wheel speeds against the Doppler motion); a problem
        raises `vehnav.io.csvtable.DriveFormatError` or `vehnav.config.ConfigError`.

    Returns
    -------
    Result
        ``solution`` (`vehnav.solution.Solution`), ``info`` (counts, timing, ambiguity
        fixing; ``fixed_fraction``, ``span_s``, ``x_realtime``, ``n_rows`` always), and the
        exact ``options`` used.
    """
    drive, opts = _drive_and_options(drive, options)
    from vehnav import segments
    from vehnav import strategies as ST

    try:
        strategy = ST.parse(strategy)
    except ValueError as exc:
        raise SolveInputError(str(exc)) from None
    _check_drive(drive, mode, strategy)
    gaps = segments.imu_gaps(drive)
    if not gaps:
        return _solve_one(drive, opts, mode, strategy, progress, checks)
    return _solve_parts(drive, opts, mode, strategy, progress, checks, gaps)


def _solve_parts(drive, opts, mode, strategy, progress, checks, gaps) -> Result:
    """A drive with IMU gaps: each part between them solved on its own and the solutions
    joined (`vehnav.segments`), said in a warning; a part shorter than
    `vehnav.segments.MIN_PART_S` is left out, said too."""
    from vehnav import segments

    parts = segments.split(drive, gaps)
    spans = [(float(p.imu.t_gps_s[0]), float(p.imu.t_gps_s[-1])) for p in parts]
    log.warning("imu.csv: %d gap(s) in the IMU stream (%s): the drive is solved as %d parts, "
                "each from its own alignment, with no solution inside a gap", len(gaps),
                ", ".join(f"{b - a:.2f} s after t_gps_s {a:.3f}" for a, b in gaps), len(parts))
    results, used = [], []
    for p, (a, b) in zip(parts, spans):
        if b - a < segments.MIN_PART_S:
            log.warning("imu.csv: the part %.3f .. %.3f GPS s (%.1f s) is shorter than %.0f s: not solved", a, b,
                        b - a, segments.MIN_PART_S)
            continue
        results.append(_solve_one(p, opts, mode, strategy, progress, checks))
        used.append((a, b))
    if not results:
        raise SolveInputError(f"{drive.root}: every part between the IMU gaps is shorter than "
                              f"{segments.MIN_PART_S:.0f} s: nothing to solve")
    sol = segments.join([r.solution for r in results])
    info = dict(results[0].info)
    info.update(parts=[{"t0_gps_s": a, "t1_gps_s": b, **{k: r.info.get(k) for k in ("span_s", "fixed_fraction")}}
                       for (a, b), r in zip(used, results)],
                imu_gaps=[{"after_gps_s": a, "length_s": b - a} for a, b in gaps],
                n_rows=int(sol.t_gps_s.size), span_s=float(sol.t_gps_s[-1] - sol.t_gps_s[0]),
                solve_wall_s=float(sum(r.info.get("solve_wall_s", 0.0) for r in results)))
    if info["solve_wall_s"] > 0:
        info["x_realtime"] = float(sum(b - a for a, b in used) / info["solve_wall_s"])
    gnss_rows = _gnss_rows(sol)
    info["fixed_fraction"] = float(np.mean(sol.status["fix"][gnss_rows] == 2)) if gnss_rows.any() else 0.0
    return Result(sol, info, opts, mode, strategy, None, tuple(drive.config.outages))


def _solve_one(drive, opts, mode, strategy, progress, checks) -> Result:
    """`solve` on a drive with a continuous IMU stream."""
    from vehnav import strategies as ST

    if checks:
        from vehnav.io.gnss_plausibility import check_gnss

        check_gnss(drive)
    wheel_file = ST.is_constraint(strategy) and "wheels" in ST.CONSTRAINTS[strategy]   # not nhc+speed's speed.csv
    if wheel_file or (not ST.is_constraint(strategy) and strategy > 1):
        from vehnav.io.wheel_screen import screen_wheels

        drive = screen_wheels(drive)        # spikes and a disagreeing rear wheel out of the WSS update (logged)
    from vehnav.ins.rest_noise import with_rest_noise

    from vehnav.ins.gap_noise import with_gap_noise
    from vehnav.ins.innovation_noise import with_innovation_noise

    declared_imu = drive.config.imu
    t0 = time.perf_counter()                    # the noise calibration counts in the run time
    drive = with_rest_noise(drive, opts)        # [imu] noise as the standstills show it, if larger
    drive, innovation_noise = with_innovation_noise(drive, opts)   # loose GNSS: as the innovations show it
    drive, gap_noise = with_gap_noise(drive, opts)                 # loose GNSS: bias instability, short gaps
    calibration_s = time.perf_counter() - t0
    smoothed = None
    if mode == "ekf":
        from vehnav.ekf.run import run_ekf

        sol, info = run_ekf(drive, strategy, progress=_fraction_cb(progress, mode, strategy), options=opts)
    elif mode == "incremental":
        from vehnav.graph.online import run_incremental

        res = run_incremental(drive, strategy, _fraction_cb(progress, mode, strategy), options=opts)
        sol, info, smoothed = res.filtered, res.info, res.smoothed
    else:
        from vehnav.graph.smoother import solve_batch

        sol, info = solve_batch(drive, strategy, opts, progress=_message_cb(progress))
    wall = time.perf_counter() - t0
    info = dict(info)
    if drive.config.imu is not declared_imu:
        info["imu_noise_from_rest"] = {k: getattr(drive.config.imu, k) for k in (
            "gyro_arw_rad_per_sqrt_s", "acc_vrw_mps_per_sqrt_s")}
    if innovation_noise is not None:
        info["imu_noise_from_innovations"] = innovation_noise
    if gap_noise is not None:
        info["imu_bias_from_gaps"] = gap_noise
    info["noise_calibration_s"] = calibration_s
    gnss_rows = _gnss_rows(sol)
    span = float(sol.t_gps_s[-1] - sol.t_gps_s[0]) if sol.t_gps_s.size else 0.0
    info.update(estimator=mode, strategy=strategy, n_rows=int(sol.t_gps_s.size), span_s=span,
                solve_wall_s=wall, x_realtime=span / wall if wall > 0 else float("inf"),
                fixed_fraction=float(np.mean(sol.status["fix"][gnss_rows] == 2)) if gnss_rows.any() else 0.0)
    if progress is not None:
        progress(1.0, f"{mode} S{strategy}: done in {wall:.1f} s")
    return Result(sol, info, opts, mode, strategy, smoothed, tuple(drive.config.outages))


def _gnss_rows(sol: Solution) -> np.ndarray:
    st = sol.status
    if "gnss_used" in st:
        return np.asarray(st["gnss_used"]) > 0
    return np.asarray(st["fix"]) > 0


def _fraction_cb(progress: Progress | None, mode: str, strategy: int):
    if progress is None:
        return None
    return lambda frac: progress(float(frac), f"{mode} S{strategy}")


def _message_cb(progress: Progress | None):
    """The batch smoother reports its stages as messages: fractions by stage count."""
    if progress is None:
        return None
    n = [0]

    def say(msg: str) -> None:
        n[0] += 1
        progress(min(0.95, n[0] / 7.0), msg)
    return say
