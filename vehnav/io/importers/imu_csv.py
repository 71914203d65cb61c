"""``vehnav import imu-csv FILE.csv OUT --settings IMU.toml``: a generic IMU CSV -> imu.csv.

The settings TOML (`SCHEMA`; ``vehnav import imu-csv --print-settings`` prints it) says

* ``[csv]`` header line or not, rows to skip, the delimiter;
* ``[columns]`` where time, acc_x..z and gyro_x..z are (1-based index, or header name);
* ``[units]`` acc ``m/s^2 | g | mg``, gyro ``rad/s | deg/s | mdeg/s``, time ``s | ms | us | ns``;
* ``[axes]`` the sensor axes: ``convention`` (an axis code, `vehnav.io.importers.axes`:
  FRD, FLU, RFU, BRU ...) or ``rpy_deg`` / ``matrix``, the rotation ``R_b_s`` into vehnav's b
  (X right, Y forward, Z up);
* ``[time]`` ``base``: ``gpst`` (GPS seconds), ``gps_tow`` (seconds of GPS week ``gps_week``),
  ``utc`` (Unix seconds, UTC: leap seconds applied), ``boot`` (a clock + ``boot_offset_s``
  to GPST), ``ticks`` (a counter at ``tick_hz`` mapped through an RTKLIB TIMETAG file
  ``timetag_file``); ``delay_s`` is then added (a logging delay, e.g. -0.125);
* ``[imu]`` noise of the part (data-sheet units, as drive.toml's [imu]; defaults: an
  assumed consumer MEMS part);
* ``[gnss]`` an optional RTKLIB ``pos_file`` imported beside it (`rtklib_pos`; enables
  the yaw-rate and forward-axis checks) and the IMU -> antenna lever arm in b.

Every row is parsed: a field that is not a number or a short row is an error naming the
file and line; rows with an empty or NaN field are dropped, counted and reported; times
must increase; the checks of `vehnav.io.importers.checks` run on the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vehnav.io.importers import axes as axes_mod
from vehnav.io.importers import checks, rtklib_pos, timebase
from vehnav.io.importers.errors import ImportInputError
from vehnav.io.importers.fixes import estimator_rows
from vehnav.io.importers.settings import Setting, load_settings
from vehnav.io.importers.write import ImportedDrive, check_increasing, median_rate_hz

_TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
_BASES = ("gpst", "gps_tow", "utc", "boot", "ticks")
_COLS = ("time", "acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z")


def _one_of(options):
    return lambda v: None if v in options else f"must be one of {', '.join(map(repr, options))}, got {v!r}"


def _col(v):
    return "a 1-based column number must be >= 1" if isinstance(v, int) and v < 1 else None


def _vec3(v):
    return None if len(v) == 3 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v) \
        else "must be a list of 3 numbers"


def _lever(v):
    p = _vec3(v)
    return p or (None if math.hypot(*v) <= 10.0 else "longer than 10 m: not a lever arm on a car (mm?)")


SCHEMA = {
    "csv": {"header": Setting("bool", False, "the first (non-skipped) line names the columns"),
            "skip_rows": Setting("int", 0, "lines to skip before the header or data", lambda v: None if v >= 0 else ">= 0"),
            "delimiter": Setting("str", ",", "field separator", lambda v: None if len(v) == 1 else "one character")},
    "columns": {c: Setting("str|int", None, f"column of {c}: 1-based number or header name", _col, True) for c in _COLS},
    "units": {"acc": Setting("str", "m/s^2", "accelerometer unit: m/s^2, g or mg", _one_of(("m/s^2", "g", "mg"))),
              "gyro": Setting("str", "rad/s", "gyro unit: rad/s, deg/s or mdeg/s", _one_of(("rad/s", "deg/s", "mdeg/s"))),
              "gyro_sign": Setting("int", 1, "1, or -1 for a gyro whose rates turn the other way (clockwise positive)",
                                   lambda v: None if v in (1, -1) else "must be 1 or -1"),
              "time": Setting("str", "s", "unit of the time column for gpst/gps_tow/utc/boot: s, ms, us, ns",
                              _one_of(tuple(_TIME_UNITS)))},
    "axes": {"convention": Setting("str", None, "sensor x, y, z as vehicle directions (FRD, FLU, RFU, BRU, ...)",
                                   axes_mod.axes_problem),
             "rpy_deg": Setting("list", None, "or R_b_s = Rz(yaw) Ry(pitch) Rx(roll) into b (X right, Y fwd, Z up) [deg]",
                                _vec3),
             "matrix": Setting("list", None, "or R_b_s as 3 rows (sensor vector -> b)", axes_mod.matrix_problem)},
    "time": {"base": Setting("str", "gpst", "gpst | gps_tow | utc | boot | ticks", _one_of(_BASES)),
             "gps_week": Setting("int", None, "GPS week for base = gps_tow"),
             "boot_offset_s": Setting("float", None, "GPS seconds minus the clock, for base = boot [s]"),
             "timetag_file": Setting("str", None, "RTKLIB TIMETAG file for base = ticks (relative to the CSV)"),
             "tick_hz": Setting("float", 1000.0, "tick counter rate for base = ticks [Hz]",
                                lambda v: None if v > 0 else "must be > 0"),
             "delay_s": Setting("float", 0.0, "added to every time stamp after the conversion (logging delay) [s]")},
    "imu": {"gyro_arw_deg_per_sqrt_h": Setting("float", 0.5, "gyro white noise [deg/sqrt(h)] (default: assumed "
                                               "consumer MEMS, ~8 mdeg/s/sqrt(Hz))"),
            "acc_vrw_mps_per_sqrt_h": Setting("float", 0.06, "accelerometer white noise [m/s/sqrt(h)] (default: assumed "
                                              "consumer MEMS, ~100 ug/sqrt(Hz))"),
            "gyro_bias_sigma_deg_per_h": Setting("float", 360.0, "gyro bias, Gauss-Markov sigma [deg/h] (0.1 deg/s)"),
            "gyro_bias_tau_s": Setting("float", 3600.0, "gyro bias time constant [s]"),
            "acc_bias_sigma_mg": Setting("float", 10.0, "accelerometer bias, Gauss-Markov sigma [mg]"),
            "acc_bias_tau_s": Setting("float", 3600.0, "accelerometer bias time constant [s]"),
            "source": Setting("str", "assumed: a consumer MEMS IMU (no data sheet given)", "where the noise values come from")},
    "gnss": {"pos_file": Setting("str", None, "RTKLIB .pos file imported as gnss_fix.csv (relative to the CSV)"),
             "antenna_lever_b_m": Setting("list", None, "IMU -> antenna in b [m]; unset: unknown, 0 assumed", _lever),
             "lever_source": Setting("str", "unknown: 0 assumed", "where the lever arm comes from")},
    "drive": {"name": Setting("str", "imported", "drive name")},
}


@dataclass
class ImuData:
    """An IMU CSV converted: GPS seconds, gyro and accelerometer in b (SI), the rotation used,
    the source line of each row, and the lines dropped for NaN."""

    t_gps_s: np.ndarray
    gyro_b: np.ndarray
    acc_b: np.ndarray
    R_b_s: np.ndarray
    lines: np.ndarray
    nan_lines: list[int]
    axes_text: str


def _resolve_columns(path: Path, s: dict, header: list[str] | None) -> list[int]:
    idx = []
    for c in _COLS:
        v = s["columns"][c]
        if isinstance(v, int):
            idx.append(v - 1)
        elif header is None:
            raise ImportInputError(path, None, f"[columns] {c} = {v!r} is a name but [csv] header = false: give a "
                                   "1-based column number")
        elif v not in header:
            raise ImportInputError(path, s["csv"]["skip_rows"] + 1, f"no column named {v!r} in the header "
                                   f"({', '.join(header)}) for [columns] {c}")
        else:
            idx.append(header.index(v))
    return idx


def parse_rows(path: Path, s: dict) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """(values (n, 7) in the file's units in `_COLS` order, source line numbers, NaN lines)."""
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except FileNotFoundError:
        raise ImportInputError(path, None, "file not found") from None
    first, delim = s["csv"]["skip_rows"], s["csv"]["delimiter"]
    header = None
    if s["csv"]["header"]:
        if first >= len(lines):
            raise ImportInputError(path, None, "no header line")
        header = [h.strip() for h in lines[first].split(delim)]
        first += 1
    idx = _resolve_columns(path, s, header)
    need = max(idx) + 1
    vals, lns, nan_lines = [], [], []
    for i in range(first, len(lines)):
        raw = lines[i]
        if not raw.strip():
            continue
        f = raw.split(delim)
        if len(f) < need:
            raise ImportInputError(path, i + 1, f"{len(f)} fields, expected at least {need} (the highest column used)")
        row = []
        for c, j in zip(_COLS, idx):
            tok = f[j].strip()
            try:
                row.append(float(tok) if tok else math.nan)
            except ValueError:
                raise ImportInputError(path, i + 1, f"field {j + 1} ({c}) '{tok}' is not a number") from None
        if all(math.isfinite(x) for x in row):
            vals.append(row)
            lns.append(i + 1)
        else:
            nan_lines.append(i + 1)
    if not vals:
        raise ImportInputError(path, None, "no data rows")
    return np.array(vals), np.array(lns), nan_lines


def rotation(s: dict, where: str | Path = "settings") -> tuple[np.ndarray, str]:
    """``R_b_s`` and its text from ``[axes]`` (exactly one of convention / rpy_deg / matrix)."""
    a = s["axes"]
    given = [k for k in ("convention", "rpy_deg", "matrix") if a[k] is not None]
    if len(given) != 1:
        raise ImportInputError(where, None, f"[axes] give exactly one of convention, rpy_deg, matrix (got "
                               f"{', '.join(given) or 'none'})")
    if a["convention"] is not None:
        return axes_mod.R_b_s_from_axes(a["convention"]), f"\"{a['convention'].upper()}\""
    if a["rpy_deg"] is not None:
        return axes_mod.R_b_s_from_rpy_deg(*a["rpy_deg"]), f"rpy_deg = {a['rpy_deg']}"
    return np.array(a["matrix"], dtype=float), f"matrix = {a['matrix']}"


def to_gpst(path: Path, t_raw: np.ndarray, s: dict) -> np.ndarray:
    """The time column -> GPS seconds by ``[time]`` (module docstring)."""
    tm, u = s["time"], _TIME_UNITS[s["units"]["time"]]
    base = tm["base"]
    if base == "gpst":
        t = t_raw * u
    elif base == "gps_tow":
        if tm["gps_week"] is None:
            raise ImportInputError(path, None, "[time] base = \"gps_tow\" needs gps_week")
        t = tm["gps_week"] * 604800.0 + t_raw * u
    elif base == "utc":
        t = timebase.gpst_from_unix_utc(t_raw * u)
    elif base == "boot":
        if tm["boot_offset_s"] is None:
            raise ImportInputError(path, None, "[time] base = \"boot\" needs boot_offset_s (GPS seconds minus the clock)")
        t = t_raw * u + tm["boot_offset_s"]
    else:
        if tm["timetag_file"] is None:
            raise ImportInputError(path, None, "[time] base = \"ticks\" needs timetag_file (the RTKLIB .tag file)")
        tag = timebase.read_timetag(path.parent / tm["timetag_file"])
        t = timebase.ticks_to_gpst(path, t_raw, tag, tm["tick_hz"])
    if base != "ticks" and not (3e8 < float(t[0]) < 3e9):
        raise ImportInputError(path, None, f"the first time is {float(t[0])!r} GPS seconds ({float(t[0]) / 604800:.1f} "
                               f"GPS weeks since 1980): not a GPS time; check [time] base and [units] time")
    return t + tm["delay_s"]


def read_imu_csv(path: str | Path, s: dict, settings_path: str | Path | None = None) -> ImuData:
    """Parse and convert an IMU CSV by settings ``s`` (module docstring)."""
    path = Path(path)
    R_b_s, axes_text = rotation(s, settings_path or "settings")
    vals, lns, nan_lines = parse_rows(path, s)
    check_increasing(path, vals[:, 0], lns, "time")
    t = to_gpst(path, vals[:, 0], s)
    acc = vals[:, 1:4] * axes_mod.ACC_UNITS[s["units"]["acc"]] @ R_b_s.T
    gyro = vals[:, 4:7] * (axes_mod.GYRO_UNITS[s["units"]["gyro"]] * s["units"]["gyro_sign"]) @ R_b_s.T
    return ImuData(t, gyro, acc, R_b_s, lns, nan_lines, axes_text)


def imu_checks(path: Path, imu: ImuData, s: dict, track: checks.Track | None) -> list[str]:
    """The axis and unit checks of an imported IMU (gravity; with a track yaw rate and forward axis)."""
    acc_f, gyro_f = axes_mod.ACC_UNITS[s["units"]["acc"]], axes_mod.GYRO_UNITS[s["units"]["gyro"]]
    line, up = checks.check_gravity(path, imu.t_gps_s, imu.acc_b, imu.gyro_b, acc_f, imu.axes_text,
                                    "[units] acc", imu.R_b_s, track)
    out = [line]
    if track is not None:
        out.append(checks.check_yaw_rate(path, imu.t_gps_s, imu.gyro_b, track, gyro_f, imu.axes_text,
                                         "[units] gyro", imu.R_b_s, imu.acc_b))
        out.append(checks.check_forward(path, imu.t_gps_s, imu.acc_b, track, imu.axes_text, imu.R_b_s, up))
    return out


def imu_table(s: dict, rate_hz: float, time_offset_s: float | None = None) -> list:
    """drive.toml [imu] rows from the settings' noise values, and ``time_offset_s`` (0 unless
    an importer measured it)."""
    i = s["imu"]
    keys = ("gyro_arw_deg_per_sqrt_h", "acc_vrw_mps_per_sqrt_h", "gyro_bias_sigma_deg_per_h", "gyro_bias_tau_s",
            "acc_bias_sigma_mg", "acc_bias_tau_s")
    return [("rate_hz", rate_hz, "median of the data"),
            *((k, i[k], i["source"] if j == 0 else "same source") for j, k in enumerate(keys)),
            ("time_offset_s", 0.0, "added to the IMU stamps: the loose batch smoother estimates it (its "
             "imu_time_offset_s column); enter that here for the filter and the incremental mode")
            if time_offset_s is None else
            ("time_offset_s", round(float(time_offset_s), 4), "measured: the boot clock onto the GNSS fixes' (see [wheels]); "
             "the loose batch smoother's imu_time_offset_s is a correction on top")]


def run(src: str | Path, settings_path: str | Path | None = None, base: dict | None = None,
        fmt: str = "imu-csv") -> ImportedDrive:
    """Import an IMU CSV (and the optional .pos) by its settings file."""
    src = Path(src)
    if settings_path is None and base is None:
        raise ImportInputError(src, None, "imu-csv needs --settings FILE.toml (column map, units, axes, time base; "
                               "'vehnav import imu-csv --print-settings' prints a template)")
    s = load_settings(SCHEMA, settings_path, base=base)
    ax = s["axes"]
    if base and (ax["rpy_deg"] is not None or ax["matrix"] is not None) \
            and ax["convention"] == base.get("axes", {}).get("convention"):
        ax["convention"] = None          # the settings file's rotation replaces the layout's axis code
    imu = read_imu_csv(src, s, settings_path)
    fixes = pos = track = None
    report = [f"{src}: {imu.t_gps_s.size} IMU rows, {imu.t_gps_s[0]:.3f} .. {imu.t_gps_s[-1]:.3f} GPS s"]
    if imu.nan_lines:
        report.append(f"{src}: {len(imu.nan_lines)} row(s) with an empty or NaN field dropped (lines "
                      f"{', '.join(map(str, imu.nan_lines[:10]))}{' ...' if len(imu.nan_lines) > 10 else ''})")
    if s["gnss"]["pos_file"]:
        pos_path = src.parent / s["gnss"]["pos_file"]
        pos = rtklib_pos.read_pos(pos_path)
        fixes = pos.fixes
        report += rtklib_pos.report_lines(pos, pos_path)
        # the heading from position differences: RTKLIB's velocity lags its positions (0.13 s on drive 0708)
        track = checks.Track.from_llh_deg(fixes.t_gps_s, fixes.lat_deg, fixes.lon_deg, fixes.h_m)
    report += imu_checks(src, imu, s, track)
    lever = s["gnss"]["antenna_lever_b_m"]
    tables = {"drive": [("name", s["drive"]["name"], "")],
              "sensors": [("imu", True, ""), ("gnss_fix", fixes is not None, "from the .pos file" if fixes else "")],
              "imu": imu_table(s, median_rate_hz(imu.t_gps_s))}
    if fixes is not None:
        tables["gnss"] = [("antenna_lever_b_m", [float(x) for x in (lever or (0.0, 0.0, 0.0))],
                           s["gnss"]["lever_source"] if lever else "unknown: 0 assumed")]
        tables["estimator"] = estimator_rows(fixes)
    t = s["time"]
    assumptions = [f"IMU axes {imu.axes_text} (sensor x, y, z) rotated into b = X right, Y forward, Z up",
                   f"units: acc {s['units']['acc']}, gyro {s['units']['gyro']}",
                   f"time base {t['base']}" + (f", TIMETAG {t['timetag_file']} at {t['tick_hz']:g} Hz" if t['base'] == 'ticks'
                                               else "") + f", plus delay_s = {t['delay_s']:g} s",
                   "IMU samples taken as averages over the interval ending at their stamp (vehnav's convention)",
                   f"IMU noise: {s['imu']['source']}"]
    if fixes is not None:
        assumptions.append(f"antenna lever arm: {s['gnss']['lever_source'] if lever else 'unknown, 0 assumed'}")
    return ImportedDrive(fmt, src, tables, assumptions, report, imu=(imu.t_gps_s, imu.gyro_b, imu.acc_b),
                         fixes=fixes, schema=SCHEMA, settings=s)
