"""The fault table's machinery: one clean simulated drive, copies corrupted one fault at a
time, ``vehnav solve`` run in-process on each, and what it did measured against the truth.

`clean_drive` simulates the fault drive (`fault_scenario`: 20 s at rest, a launch, two turns,
a 20-s GNSS outage while cruising, a stop, 10 s at rest; 120 s in all); `corrupt` copies it;
the ``edit_*`` helpers change one file of the copy; `run_solve` runs ``vehnav solve`` through
`vehnav.cli.main` and returns an `Outcome`: the exit status, the one line printed on an
error, every warning logged by vehnav, and the solution's errors against the clean drive's
truth (which the estimators never see).
"""

from __future__ import annotations

import contextlib
import io
import logging
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vehnav.io.csvtable import read_table, write_table
from vehnav.sim.scenario import Phase, Scenario

SEED = 11               # seeds 1-10 are the bench's: never tuned on


def fault_scenario() -> Scenario:
    """The fault drive: at rest, launch east, a left turn, a cruise with a 20-s outage, a
    right turn, a stop, at rest (120 s)."""
    return Scenario(name="faults", azimuth_deg=90.0, phases=[
        Phase(20.0, label="static"),
        Phase(15.0, speed_mps=12.0, label="accelerate"),
        Phase(10.0, turn_deg=-60.0, label="turn left"),
        Phase(35.0, outage_at_s=5.0, outage_s=20.0, outage_label="cruise", label="cruise"),
        Phase(10.0, turn_deg=45.0, label="turn right"),
        Phase(20.0, speed_mps=0.0, label="stop"),
        Phase(10.0, label="static end")])


def clean_drive(out_dir: Path, seed: int = SEED, scenario: Scenario | None = None) -> Path:
    from vehnav.sim.simulate import simulate

    return simulate(out_dir, scenario or fault_scenario(), seed=seed).out_dir


def corrupt(clean: Path, tmp: Path, name: str = "d") -> Path:
    """A copy of the clean drive without its truth files (the truth stays with the clean drive)."""
    root = Path(shutil.copytree(clean, tmp / name, ignore=shutil.ignore_patterns("solution*")))
    return root


# --- editing one file of a copy ------------------------------------------------------------------
def edit_csv(path: Path, fn) -> None:
    """``fn(table)`` edits the columns (a dict of arrays; it may return a new dict with other
    row counts); the file is written back with its header."""
    cols = tuple(path.read_text().split("\n", 1)[0].split(","))
    tab = read_table(path, cols)
    out = fn(tab)
    tab = tab if out is None else out
    write_table(path, cols, [np.asarray(tab[c]) for c in cols])


def edit_toml(path: Path, pattern: str, repl: str) -> None:
    """One regex substitution in drive.toml (must match exactly once)."""
    text = path.read_text()
    new, n = re.subn(pattern, repl, text, count=1, flags=re.MULTILINE)
    if n != 1:
        raise AssertionError(f"{path}: {pattern!r} not found")
    path.write_text(new)


def set_toml_vector(path: Path, key: str, values) -> None:
    """Replace a (multi-line) vector key ``key = [ ... ]`` of drive.toml."""
    text = path.read_text()
    new, n = re.subn(rf"^{re.escape(key)} = \[[^\]]*\]", f"{key} = [{', '.join(repr(float(v)) for v in values)}]",
                     text, count=1, flags=re.MULTILINE)
    if n != 1:
        raise AssertionError(f"{path}: {key} not found")
    path.write_text(new)


def toml_vector(path: Path, key: str) -> np.ndarray:
    m = re.search(rf"^{re.escape(key)} = \[([^\]]*)\]", path.read_text(), flags=re.MULTILINE)
    return np.array([float(x) for x in m.group(1).replace("\n", " ").split(",") if x.strip()])


# --- running vehnav --------------------------------------------------------------------------------
@dataclass
class Outcome:
    """What one ``vehnav solve`` run did."""

    exit: int
    error_lines: list            # the lines vehnav printed on stderr (progress off)
    warnings: list               # messages of vehnav's WARNING+ log records
    info: dict = field(default_factory=dict)
    h_rms_m: float = float("nan")        # horizontal RMS vs truth over the epochs with GNSS
    h_max_m: float = float("nan")        # horizontal maximum over every epoch
    outage_end_m: float = float("nan")   # horizontal error at the end of the outage
    fixed_rows_bad: int = 0              # rows flagged fix=2 with a horizontal error above 0.1 m

    @property
    def said(self) -> str:
        """Everything vehnav told the user (error lines and warnings)."""
        return "\n".join(self.error_lines + self.warnings)


class _Records(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


def run_solve(root: Path, mode: str, strategy: int = 1, truth_root: Path | None = None, extra=()) -> Outcome:
    """``vehnav solve root --mode M --strategy S -q`` in-process; errors vs ``truth_root``'s truth."""
    from vehnav.cli import main

    out = root / f"solution-{mode}-s{strategy}"
    handler = _Records()
    logger = logging.getLogger("vehnav")
    logger.addHandler(handler)
    old_level = logger.level
    logger.setLevel(logging.WARNING)
    err, sink = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(sink):
            code = main(["solve", str(root), "--mode", mode, "--strategy", str(strategy), "-q", "--out", str(out),
                         *extra])
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)
    res = Outcome(int(code), [ln for ln in err.getvalue().splitlines() if ln.strip()], handler.messages)
    if code == 0 and truth_root is not None:
        _measure(res, out, truth_root)
    return res


def _measure(res: Outcome, out: Path, truth_root: Path) -> None:
    import json

    from vehnav.config import load_config
    from vehnav.eval.metrics import outage_results, position_errors
    from vehnav.io.drive_dir import read_truth
    from vehnav.io.solution_csv import read_solution_csv

    res.info = json.loads((out / "info.json").read_text())
    sol = read_solution_csv(out / "solution.csv")
    truth = read_truth(truth_root / "truth.csv")
    err = position_errors(sol, truth)
    fix = np.asarray(sol.status["fix"])[: err.horizontal_m.size]
    gnss = fix > 0
    if gnss.any():
        res.h_rms_m = float(np.sqrt(np.mean(err.horizontal_m[gnss] ** 2)))
    res.h_max_m = float(np.max(err.horizontal_m))
    res.fixed_rows_bad = int(np.count_nonzero((fix == 2) & (err.horizontal_m > 0.1)))
    outages = load_config(truth_root / "drive.toml").outages
    try:
        ends = [o.end_error_m for o in outage_results(err, outages)]
    except ValueError:          # the solution does not reach the outage's end (a drive split at an IMU gap)
        ends = []
    if ends:
        res.outage_end_m = float(ends[0])
