"""Many drives, one mode and strategy: `run_fleet` (the work of ``vehnav fleet``).

Each drive is one task (`vehnav.fleet.task.solve_drive`) on an engine
(`vehnav.fleet.engine`: a Dask cluster, or this process). As each drive finishes, its row
goes into ``OUT/fleet.csv``, which is rewritten whole (`vehnav.io.output_dir.write_text`) with
the rows of every finished drive in the order the drives were given: a killed fleet loses no
finished drive, and the rerun skips them (`vehnav.fleet.drives.is_complete`). One fleet at a
time writes ``OUT`` (the lock ``OUT/.fleet.csv.lock``).
"""

from __future__ import annotations

import csv
import io
import sys
import threading
import time
from pathlib import Path
from typing import Sequence

from vehnav.fleet.drives import DriveRef
from vehnav.fleet.task import COLUMNS, FAILED, OK, SKIPPED, DriveJob, solve_drive

FLEET_CSV = "fleet.csv"


def format_csv(rows: Sequence[dict]) -> str:
    """fleet.csv text (`vehnav.fleet.task.COLUMNS`): times to 0.01 s, errors to 0.1 mm."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([_cell(c, r.get(c)) for c in COLUMNS])
    return buf.getvalue()


def _cell(column: str, v) -> str:
    if v is None:
        return ""
    if isinstance(v, (list, tuple)):
        return ";".join(f"{x:.4f}" for x in v)
    if isinstance(v, float):
        fmt = {"run_time_s": ".2f", "cpu_time_s": ".2f", "realtime_factor": ".1f", "span_s": ".1f", "fix_rate": ".4f",
               "rms_h_with_gnss_m": ".5f"}.get(column, ".6g")
        return format(v, fmt)
    return str(v)


def _format_s(s: float) -> str:
    s = max(0.0, s)
    return f"{s:.0f} s" if s < 90 else f"{s / 60:.0f} min" if s < 5400 else f"{s / 3600:.1f} h"


class FleetProgress:
    """The progress over drives on a stream (stderr): ``fleet: 3/10 drives done, 1 failed,
    ETA 4 min``. ``live`` (default: the stream is a terminal) keeps one line updated with
    each running drive's progress (`vehnav.api.solve`'s callback); otherwise one line per
    finished drive. ``quiet``: nothing. Safe to call from the engine's event thread."""

    def __init__(self, n_drives: int, stream=None, live: bool | None = None, quiet: bool = False):
        self.stream = sys.stderr if stream is None else stream
        self.live = (getattr(self.stream, "isatty", lambda: False)() if live is None else live)
        self.quiet, self.n = quiet, n_drives
        self.t0 = time.perf_counter()
        self.done = self.failed = self.skipped = 0
        self.running: dict[str, tuple[float, str]] = {}
        self.finished: set[str] = set()
        self.events = 0
        self._lock = threading.Lock()

    def say(self, line: str) -> None:
        """A line of its own (e.g. the dashboard's address)."""
        if not self.quiet:
            with self._lock:
                self.stream.write(("\n" if self.live else "") + line + "\n")
                self.stream.flush()

    def drive_progress(self, name: str, fraction: float, message: str) -> None:
        """One running drive's progress (ignored once the drive has finished)."""
        with self._lock:
            self.events += 1
            if name in self.finished:
                return
            self.running[name] = (fraction, message)
            if self.live and not self.quiet:
                self._draw()

    def drive_done(self, row: dict) -> None:
        with self._lock:
            name = row["drive"]
            self.finished.add(name)
            self.running.pop(name, None)
            self.done += 1
            self.failed += row["status"] == FAILED
            self.skipped += row["status"] == SKIPPED
            if self.quiet:
                return
            if self.live:
                self._draw()
            else:
                extra = f" ({row['message']})" if row["status"] == FAILED else ""
                self.stream.write(self.line() + f"  [{name}: {row['status']}{extra}]\n")
                self.stream.flush()

    def line(self) -> str:
        el = time.perf_counter() - self.t0
        solved = self.done - self.skipped
        left = self.n - self.done
        eta = "" if not left else f", ETA {_format_s(el / solved * left)}" if solved else ", ETA -"
        parts = [f"fleet: {self.done}/{self.n} drives done"]
        if self.failed:
            parts.append(f"{self.failed} failed")
        if self.skipped:
            parts.append(f"{self.skipped} skipped")
        return ", ".join(parts) + eta + f" ({_format_s(el)} elapsed)"

    def _draw(self) -> None:
        run = "  ".join(f"{n} {100 * f:.0f} %" for n, (f, _) in sorted(self.running.items()))
        self.stream.write("\r" + (self.line() + ("  |  " + run if run else ""))[:160].ljust(160))
        if self.done == self.n:
            self.stream.write("\n")
        self.stream.flush()


def check_fleet(mode: str, strategy: int, out_dir: Path, options_file: str | Path | None = None) -> str | None:
    """The fleet-wide input errors, before any work: the mode, the strategy, an ``out_dir``
    that is a file or a drive directory, an options file that does not read (file, line,
    key). Returns the options file's text (None without one)."""
    from vehnav.api import MODES, STRATEGIES, SolveInputError
    from vehnav.io.output_dir import OutputError

    if mode not in MODES:
        raise SolveInputError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    from vehnav import strategies as ST

    try:
        strategy = ST.parse(strategy)
    except ValueError as exc:
        raise SolveInputError(str(exc)) from None
    if strategy not in STRATEGIES:
        raise SolveInputError(f"strategy must be one of {', '.join(map(str, STRATEGIES))}, got {strategy!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: --out is an existing file; give a directory for the fleet's outputs")
    if (out / "drive.toml").exists():
        raise OutputError(f"{out}: --out is a drive directory (it has a drive.toml); give a directory of its own")
    if options_file is None:
        return None
    from vehnav.options import Options

    Options.from_toml(options_file)                   # its errors now, with file and line, not per drive
    return Path(options_file).read_text(encoding="utf-8")


def run_fleet(drives: Sequence[DriveRef], mode: str, strategy: int, out_dir: str | Path, engine, *,
              options_file: str | Path | None = None, force: bool = False,
              progress: FleetProgress | None = None) -> list[dict]:
    """Solve every drive with ``mode`` and ``strategy`` on ``engine`` (entered by the caller)
    into ``out_dir/<drive name>``, writing ``out_dir/fleet.csv`` after each finished drive.

    ``options_file``: ``[estimator]`` tables applied over each drive's own (read and checked
    here, sent to the workers as text); ``force``: re-run complete drives and replace another
    mode's or strategy's output. Returns the rows (`vehnav.fleet.task.COLUMNS`) in the
    drives' order. A failing drive is a row with status ``failed``; input errors that concern
    the whole fleet (mode, strategy, options file, ``out_dir``) raise before any work.
    """
    from vehnav.io.output_dir import locked, write_text

    out = Path(out_dir)
    text = check_fleet(mode, strategy, out, options_file)
    name = None if options_file is None else str(options_file)
    # absolute paths: a worker's working directory is not the caller's
    jobs = [DriveJob(d.name, str(d.path.absolute()), str(out.absolute() / d.name), mode, int(strategy), text, name,
                     force) for d in drives]
    progress = progress or FleetProgress(len(jobs), quiet=True)
    rows: list[dict | None] = [None] * len(jobs)

    def on_event(i: int, payload) -> None:
        progress.drive_progress(*payload)

    with locked(out / FLEET_CSV):
        for i, row, exc in engine.run(solve_drive, jobs, [j.name for j in jobs], on_event):
            if exc is not None:                       # the engine's failure (e.g. a worker that died)
                j = jobs[i]
                row = {"drive": j.name, "mode": mode, "strategy": int(strategy), "drive_dir": j.drive_dir,
                       "status": FAILED, "message": f"{type(exc).__name__}: {' '.join(str(exc).split())}"}
            rows[i] = row
            write_text(out / FLEET_CSV, format_csv([r for r in rows if r is not None]))
            progress.drive_done(row)
    return [r for r in rows if r is not None]


def summary(rows: Sequence[dict]) -> str:
    """One line: how many drives ok, skipped, failed."""
    n = {s: sum(r["status"] == s for r in rows) for s in (OK, SKIPPED, FAILED)}
    return (f"{len(rows)} drive{'s' if len(rows) != 1 else ''}: {n[OK]} solved, {n[SKIPPED]} skipped (already "
            f"done), {n[FAILED]} failed")
