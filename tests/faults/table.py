"""The fault table: one row per fault, each run on a corrupted copy of the fault drive.

Each `Row` names a fault of `tests.faults.catalogue`, the mode and strategy it is run with,
and its ``expect`` function, which asserts what vehnav must do (exit status, the one line it
prints, a warning with its number, or the solution error bounded against the clean drive's)
and returns the table's two cells: what vehnav did and the measured effect. The tests
(`tests/faults/test_fault_table.py`) and the README's table (``python -m tests.faults.table``)
run the same rows.
"""

from __future__ import annotations

import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from tests.faults import catalogue as C
from tests.faults.harness import Outcome, clean_drive, corrupt, run_solve

FIX_BAD_MAX = 0          # rows flagged fixed with a horizontal error above 0.1 m


@dataclass(frozen=True)
class Row:
    fault: str                       # a `catalogue.FAULTS` name, or a special runner's name
    text: str                        # the fault in words
    mode: str
    strategy: int
    expect: Callable                 # expect(outcome, clean_outcome) -> (does, effect); asserts
    xfail: str = ""                  # not handled yet: why (the test is xfail(strict=True))
    drive: str = "faults"            # "faults" or "parked"


def _one_line(o: Outcome) -> str:
    assert len(o.error_lines) == 1, o.error_lines          # one line, never a traceback
    assert o.error_lines[0].startswith("vehnav"), o.error_lines
    return o.error_lines[0]


def refused(*patterns: str, code: int = 2):
    """Exit ``code`` with one line matching every regex in ``patterns``."""
    def expect(o: Outcome, clean: Outcome):
        assert o.exit == code, (o.exit, o.said)
        line = _one_line(o)
        for p in patterns:
            assert re.search(p, line), (p, line)
        return f"exit {code}: `{_short(line)}`", "no solution written"
    return expect


def survived(max_rms_extra_m: float = 0.02, max_outage_extra_m: float = 0.15, warn: str | None = None):
    """Exit 0, the horizontal RMS with GNSS and the end-of-outage error within the given
    amounts of the clean drive's, no row flagged fixed with an error above 0.1 m; ``warn``: a
    regex one of vehnav's warnings must match."""
    def expect(o: Outcome, clean: Outcome):
        assert o.exit == 0, o.said
        assert o.h_rms_m <= clean.h_rms_m + max_rms_extra_m, (o.h_rms_m, clean.h_rms_m)
        has_outage = clean.outage_end_m == clean.outage_end_m
        if has_outage:
            assert o.outage_end_m <= clean.outage_end_m + max_outage_extra_m, (o.outage_end_m, clean.outage_end_m)
        assert o.fixed_rows_bad <= FIX_BAD_MAX, o.fixed_rows_bad
        does = "exit 0"
        if warn is not None:
            hits = [w for w in o.warnings if re.search(warn, w)]
            assert hits, o.warnings
            does += f", warns: `{_short(hits[0])}`"
        effect = f"horizontal RMS {100 * o.h_rms_m:.1f} cm (clean {100 * clean.h_rms_m:.1f})"
        if has_outage:
            effect += f", outage end {o.outage_end_m:.2f} m (clean {clean.outage_end_m:.2f})"
        return does, effect
    return expect


def warned(warn: str):
    """A fault vehnav cannot correct but reports: exit 0, a warning matching ``warn`` (the
    solution's error is measured and shown, not bounded)."""
    def expect(o: Outcome, clean: Outcome):
        assert o.exit == 0, o.said
        hits = [w for w in o.warnings if re.search(warn, w)]
        assert hits, o.warnings
        effect = f"horizontal RMS {100 * o.h_rms_m:.1f} cm (clean {100 * clean.h_rms_m:.1f})"
        if o.outage_end_m != o.outage_end_m:
            effect += ", no solution from the gap to the outage's end (no GNSS to align the second part)"
        return f"exit 0, warns: `{_short(hits[0])}`", effect
    return expect


def parked(max_rms_m: float = 0.10):
    """A drive that never moves: exit 0, the horizontal RMS with GNSS below ``max_rms_m``. At
    rest the heading comes from gyrocompassing alone (the batch smoother's sigma: ~18 deg on
    the parked drive), and the IMU point is placed from the antenna through the 0.2-m lever
    arm: a few centimetres of horizontal error are the physics, not a fault."""
    def expect(o: Outcome, clean: Outcome):
        assert o.exit == 0, o.said
        assert o.h_rms_m <= max_rms_m, o.h_rms_m
        assert o.fixed_rows_bad <= FIX_BAD_MAX, o.fixed_rows_bad
        return "exit 0", f"horizontal RMS {100 * o.h_rms_m:.1f} cm"
    return expect


def _short(s: str, n: int = 160) -> str:
    s = re.sub(r"/\S*/(\w[\w.-]*)", r"\1", s)       # file names without the temporary directories
    return (s if len(s) <= n else s[: n - 3] + "...").replace("|", "/")


ROWS = [
    Row("base_km", "`base_ecef_m` 2 km off", "batch", 1, refused(r"base_ecef_m", r"2000\.\d m")),
    Row("swap_rinex", "rover and base RINEX swapped", "ekf", 1, refused(r"base moves", r"swapped")),
    Row("imu_gap_2s", "2-s gap in imu.csv while driving", "batch", 1, warned(r"1 gap\(s\) in the IMU stream \(2\.01 s after .* solved as 2 parts")),
    Row("gyro_degps", "gyro in deg/s", "ekf", 1, refused(r"deg/s")),
    Row("acc_in_g", "accelerometer in g", "ekf", 1, refused(r"in g ")),
    Row("gyro_x_sign", "gyro Z axis with the wrong sign", "incremental", 1, refused(r"-0\.99\d* times", r"sign")),
    Row("csv_in_utc", "CSV streams in UTC (18 s), RINEX in GPS time", "incremental", 2,
        refused(r"1[78]\.\d\d s", r"UTC")),
    Row("imu_offset_2s", "CSV streams 2 s late against the RINEX", "batch", 2, refused(r"[12]\.\d\d s late", r"add -")),
    Row("stuck_rear_wheel", "rear-left wheel reads 0 (dead sensor)", "ekf", 2,
        survived(max_outage_extra_m=0.15, warn=r"rl_mps left out of the WSS update in \d+ of")),
    Row("wheels_all_zero", "all wheels 0 while moving", "incremental", 2, refused(r"every wheel", r"12\.0 m/s")),
    Row("wheels_kmh", "wheel speeds in km/h", "incremental", 2, refused(r"3\.6\d* times", r"km/h")),
    Row("wheel_spike", "one wheel-speed sample 40 m/s at 12 m/s", "ekf", 2,
        survived(max_outage_extra_m=0.15, warn=r"1 rl_mps sample\(s\) more than 3 m/s .* 40\.000 m/s")),
    Row("lever_100m", "antenna lever arm 100 m", "ekf", 1, refused(r"100 m long")),
    Row("lever_2m", "antenna lever arm 2 m off (plausible length)", "batch", 1,
        warned(r"residuals are [\d.]+ times their noise models allow")),
    Row("lever_2m", "antenna lever arm 2 m off (plausible length)", "ekf", 1,
        warned(r"\d+ of \d+ GNSS epochs \(\d+ %\) failed the DD innovation test")),
    Row("negative_sigma", "negative `phase_sigma_m`", "batch", 1, refused(r"phase_sigma_m", r"> 0")),
    Row("zero_gyro_arw", "zero gyro ARW", "batch", 1, refused(r"gyro_arw_deg_per_sqrt_h", r"> 0")),
    Row("zero_phase_sigma", "zero phase sigma", "batch", 1, refused(r"phase_sigma_m", r"> 0")),
    Row("imu_rate_wrong", "`[imu] rate_hz` 200 for 100-Hz data", "ekf", 1, refused(r"rate_hz = 200")),
    Row("imu_duplicated_rows", "every 50th imu.csv row twice", "ekf", 1, refused(r"strictly increasing", r"line 3")),
    Row("cycle_slips", "unflagged cycle slips on 4 satellites at once", "ekf", 1, survived()),
    Row("code_blunder_100m", "100-m pseudorange blunder, 1 satellite, 3 epochs", "batch", 1,
        survived(warn=r"GNSS FDE: 3 satellite-epoch\(s\) excluded")),
    Row("code_blunders_launch", "100-m pseudorange blunders on 3 satellites in turn during the launch", "ekf", 1,
        survived(warn=r"GNSS FDE: \d+ satellite-epoch\(s\) excluded")),
    Row("rover_clock_jump", "rover receiver clock jump of 1 ms", "batch", 1, survived()),
    Row("gnss_gap_2s", "2-s gap in rover.obs while driving", "incremental", 1, survived()),
    Row("parked_ekf", "a drive that never moves (120 s parked)", "ekf", 1, parked(), drive="parked"),
    Row("parked_incremental", "a drive that never moves (120 s parked)", "incremental", 1, parked(), drive="parked"),
    Row("parked_batch", "a drive that never moves (120 s parked)", "batch", 1, parked(), drive="parked"),
]


def parked_scenario():
    from vehnav.sim.scenario import Phase, Scenario

    return Scenario(name="parked", phases=[Phase(120.0, label="parked")])


def run_row(row: Row, drives: dict, tmp: Path, clean_cache: dict):
    """Corrupt a copy, run vehnav, return ``row.expect``'s cells (asserting on the way)."""
    o, clean = measure_row(row, drives, tmp, clean_cache)
    return row.expect(o, clean)


def measure_row(row: Row, drives: dict, tmp: Path, clean_cache: dict) -> tuple[Outcome, Outcome]:
    """(the corrupted drive's outcome, the clean drive's in the same mode and strategy)."""
    clean = drives[row.drive]
    key = (row.drive, row.mode, row.strategy)
    if key not in clean_cache:
        clean_cache[key] = run_solve(corrupt(clean, tmp, f"clean-{'-'.join(map(str, key))}"), row.mode,
                                     row.strategy, truth_root=clean)
    root = corrupt(clean, tmp, row.fault)
    if row.fault in C.FAULTS:
        C.FAULTS[row.fault](root)
    return run_solve(root, row.mode, row.strategy, truth_root=clean), clean_cache[key]


def markdown(rows=ROWS) -> str:
    """The table as markdown, measured now on freshly simulated drives."""
    lines = ["| fault | run | what vehnav does | measured effect |", "|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        drives = {"faults": clean_drive(tmp / "_faults"), "parked": clean_drive(tmp / "_parked", scenario=parked_scenario())}
        cache: dict = {}
        for i, row in enumerate(rows):
            (tmp / f"row{i}").mkdir()
            o, clean = measure_row(row, drives, tmp / f"row{i}", cache)
            try:
                does, effect = row.expect(o, clean)
                if row.xfail:
                    does = f"**not handled** (test xfail): {does}"
            except AssertionError:
                if not row.xfail:
                    raise
                does = f"**not handled yet** (exit {o.exit}, {'nothing said' if not o.said else _short(o.said)}): {row.xfail}"
                effect = (f"horizontal RMS {o.h_rms_m:.2f} m (clean {clean.h_rms_m:.2f})" if o.exit == 0
                          else _short(o.said, 120))
            lines.append(f"| {row.text} | {row.mode} S{row.strategy} | {does} | {effect} |")
        lines.append(kill_row(tmp / "kill"))
    return "\n".join(lines)


def kill_row(tmp: Path) -> str:
    """The table's row for a run killed while writing: the output directory's own test
    (`tests/io/test_output_dir.py`), run here (it asserts)."""
    from tests.io.test_output_dir import test_a_killed_write_leaves_the_previous_solution_and_the_next_run_cleans_up as t

    tmp.mkdir(parents=True, exist_ok=True)
    t(tmp)
    return ("| killed (SIGKILL) while writing the solution | any | the solution directory is replaced as a whole: "
            "the previous `solution.csv` and `info.json` stay intact, the next run removes the dead run's "
            "leftovers (`tests/io/test_output_dir.py`) | no partial file |")


if __name__ == "__main__":
    print(markdown())
