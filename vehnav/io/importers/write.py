"""Write an imported drive: the streams, a commented drive.toml and import.toml, atomically.

`ImportedDrive` is what every importer returns: the streams in vehnav's conventions (b
frame, SI, GPS seconds), the drive.toml tables as (key, value, comment) rows, the
assumptions and the results of the checks (written as comments at the top of drive.toml
and printed), and the settings used (``import.toml``). `write_imported` validates the
drive.toml text with `vehnav.config.parse_config` and the streams with the load-time
checks of `vehnav.io.plausibility`, then writes the directory through
`vehnav.io.output_dir.replace_dir` (a killed import leaves the previous directory whole; a
non-empty directory is replaced only when it is an imported drive, i.e. holds import.toml).
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from vehnav import __version__
from vehnav.config import parse_config
from vehnav.drive import Drive, ImuStream, WheelStream
from vehnav.io.csvtable import write_table
from vehnav.io.importers.errors import ImportInputError
from vehnav.io.importers.fixes import Fixes, write_fixes
from vehnav.io.importers.settings import Schema, inline_value, settings_toml
from vehnav.io.output_dir import OutputError, locked, replace_dir

IMU_COLUMNS = ("t_gps_s", "gyro_x_radps", "gyro_y_radps", "gyro_z_radps", "acc_x_mps2", "acc_y_mps2", "acc_z_mps2")
WHEEL_COLUMNS = ("t_gps_s", "fl_mps", "fr_mps", "rl_mps", "rr_mps")
TRUTH_COLUMNS = ("t_gps_s", "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps", "qw", "qx", "qy", "qz")
MARKER = "import.toml"

Row = tuple[str, Any, str]          # (key, value, comment)


@dataclass
class ImportedDrive:
    """An imported drive before writing (module docstring). Streams: ``imu`` = (t, gyro_b
    [rad/s], acc_b [m/s^2]); ``wheels`` = (t, (n, 4) [m/s] fl fr rl rr); ``truth`` = (t,
    r_e, v_e, q_e_b w x y z) of the IMU point."""

    fmt: str
    source: Path
    tables: dict[str, list[Row]]
    assumptions: list[str] = field(default_factory=list)
    report: list[str] = field(default_factory=list)
    imu: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    wheels: tuple[np.ndarray, np.ndarray] | None = None
    fixes: Fixes | None = None
    truth: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
    schema: Schema | None = None
    settings: dict[str, dict[str, Any]] | None = None


def _value(key: str, v: Any) -> str:
    """``key = value`` with arrays inline (a lever arm on one line, its comment beside it)."""
    return f"{key} = {inline_value(v)}"


def drive_toml(imp: ImportedDrive) -> str:
    """The commented drive.toml text of an import."""
    cmd = f"vehnav import {imp.fmt} {imp.source} OUT --settings OUT/{MARKER} --force"
    lines = [f"# Imported by vehnav {__version__} `vehnav import {imp.fmt}` from {imp.source}",
             f"# on {_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}.",
             "#", "# Assumptions of the import (the settings are in import.toml beside this file; correct one there",
             f"# and re-import: {cmd}):"]
    lines += [f"#   - {a}" for a in imp.assumptions]
    lines += ["#", "# Checks of the data and counts:"] + [f"#   - {r}" for r in imp.report] + ["#",
              "# Keys below marked 'assumed' or 'unknown' are not from the data: correct them here."]
    for table, rows in imp.tables.items():
        lines += ["", f"[{table}]"]
        for key, v, comment in rows:
            text = _value(key, v)
            lines.append(f"{text.ljust(44)} # {comment}" if comment else text)
    return "\n".join(lines) + "\n"


def _drive_for_checks(imp: ImportedDrive, text: str, root: Path) -> tuple[Drive, dict]:
    cfg = parse_config(text, str(root / "drive.toml"))
    kw: dict[str, Any] = {}
    paths: dict[str, Path] = {}
    if imp.imu is not None:
        kw["imu"], paths["imu"] = ImuStream(*imp.imu), root / cfg.files.imu
    if imp.wheels is not None:
        kw["wheels"], paths["wheels"] = WheelStream(*imp.wheels), root / cfg.files.wheels
    return Drive(config=cfg, root=root, **kw), paths


def write_imported(imp: ImportedDrive, out: str | Path, force: bool = False) -> Path:
    """Validate and write ``imp`` as the drive directory ``out`` (module docstring)."""
    from vehnav.io.plausibility import check_drive

    out = Path(out)
    src = imp.source.resolve()
    o = out.resolve()
    if o == src or src in o.parents or (src.is_dir() and o in src.parents) or (src.is_file() and o == src.parent):
        raise OutputError(f"{out}: the output directory would overlap the input {imp.source}; give another OUT")
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a directory")
    if (out / MARKER).is_file() and not force:
        raise OutputError(f"{out}: holds an imported drive already; --force replaces it")
    text = drive_toml(imp)
    drive, paths = _drive_for_checks(imp, text, out)
    check_drive(drive, paths)   # the same load-time checks `vehnav.io.drive_dir.read_drive` will run

    def write(tmp: Path) -> None:
        (tmp / "drive.toml").write_text(text, encoding="utf-8")
        cfg = drive.config
        if imp.imu is not None:
            t, g, a = imp.imu
            write_table(tmp / cfg.files.imu, IMU_COLUMNS, [t, *g.T, *a.T])
        if imp.wheels is not None:
            t, w = imp.wheels
            write_table(tmp / cfg.files.wheels, WHEEL_COLUMNS, [t, *w.T])
        if imp.fixes is not None:
            write_fixes(tmp / cfg.files.gnss_fix, imp.fixes)
        if imp.truth is not None:
            t, r, v, q = imp.truth
            write_table(tmp / cfg.files.truth, TRUTH_COLUMNS, [t, *r.T, *v.T, *q.T])
        title = (f"Settings of `vehnav import {imp.fmt}` for {imp.source} (edit and pass back with --settings)")
        (tmp / MARKER).write_text(settings_toml(imp.schema or {}, imp.settings or {}, title), encoding="utf-8")

    with locked(out):
        replace_dir(out, write, marker=MARKER, what="an imported drive directory")
    return out


def median_rate_hz(t: np.ndarray) -> float:
    """1 / the median sample interval, rounded to 4 significant digits (the declared rate)."""
    return float(f"{1.0 / float(np.median(np.diff(t))):.4g}")


def check_increasing(path, t: np.ndarray, lines: np.ndarray, what: str = "time") -> None:
    """An `ImportInputError` naming the first source line whose time is not after the previous one."""
    d = np.diff(t)
    bad = np.nonzero(~(d > 0))[0]
    if bad.size:
        k = int(bad[0]) + 1
        kind = "the same as" if d[k - 1] == 0 else "earlier than"
        raise ImportInputError(path, int(lines[k]), f"{what} {t[k]!r} is {kind} the previous row's "
                               f"(line {int(lines[k - 1])}); {bad.size} such row(s): times must increase")


