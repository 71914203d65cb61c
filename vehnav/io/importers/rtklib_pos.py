"""``vehnav import rtklib-pos FILE.pos OUT``: an RTKLIB solution file -> gnss_fix.csv.

Reads RTKLIB's ``.pos`` output (rtkpost / rnx2rtkp / rtknavi, incl. the demo5 fork) in
its geodetic forms (latitude/longitude in degrees or deg-min-sec, ellipsoidal height) and
its ECEF form (x/y/z-ecef), with time as ``yyyy/mm/dd hh:mm:ss.sss`` or GPS week + seconds,
in GPST, UTC or JST (UTC + 9 h) as the column header says. Columns: Q (1 fixed, 2 float,
3 sbas, 4 dgps, 5 single, 6 ppp), ns, the position sigmas with the signed square roots of
the covariances (ECEF ones are rotated to ENU), age, ratio, and when present the velocity
with its sigmas.

Every line is checked: a wrong number of fields or a field that is not a number is an
`ImportInputError` naming the file and line; rows with NaN are dropped, counted and listed
in the report; a zero or negative sigma is an error unless ``[rtklib_pos] min_sigma_m``
sets a floor; times must increase.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vehnav import frames
from vehnav.gpstime import t_gps_s_from_datetime, t_gps_s_from_week_tow
from vehnav.io.importers.errors import ImportInputError
from vehnav.io.importers.fixes import Fixes, estimator_rows
from vehnav.io.importers.settings import Setting
from vehnav.io.importers.timebase import gpst_from_utc_datetime

SCHEMA = {"rtklib_pos": {
    "min_sigma_m": Setting("float", 0.0, "floor of the position sigmas [m]; 0: a zero sigma in the file is an error",
                           lambda v: None if v >= 0 else "must be >= 0"),
    "min_sigma_vel_mps": Setting("float", 0.0, "floor of the velocity sigmas [m/s]; 0: a zero sigma is an error",
                                 lambda v: None if v >= 0 else "must be >= 0"),
    "velocity": Setting("bool", True, "write the velocity columns when the file has them"),
}}

_TIME_SYSTEMS = ("GPST", "UTC", "JST")


@dataclass
class PosFile:
    """A parsed .pos file: the fixes and what the import report says about them."""

    fixes: Fixes
    time_system: str
    form: str                                   # "llh-deg", "llh-dms" or "xyz"
    dropped_nan_lines: list[int] = field(default_factory=list)
    floored_lines: list[int] = field(default_factory=list)
    header: list[str] = field(default_factory=list)


def _find_header(path: Path, lines: list[str]) -> tuple[int, list[str]]:
    """(index of the first data line, column-header tokens after '%')."""
    first = next((i for i, s in enumerate(lines) if s.strip() and not s.lstrip().startswith("%")), None)
    if first is None:
        raise ImportInputError(path, None, "no solution lines (only '%' header lines or nothing): not an RTKLIB .pos file?")
    for i in range(first - 1, -1, -1):
        toks = lines[i].lstrip("% ").split()
        if toks and toks[0] in _TIME_SYSTEMS:
            return first, toks
    raise ImportInputError(path, first + 1, "no column header before the first solution line (expected a line "
                           "'%  GPST  latitude(deg) longitude(deg) height(m) Q ns sdn(m) ...', or UTC/JST)")


def _form(path: Path, toks: list[str], line: int) -> str:
    if "latitude(deg)" in toks:
        return "llh-deg"
    if any(t.startswith("latitude(d") for t in toks):
        return "llh-dms"
    if "x-ecef(m)" in toks:
        return "xyz"
    raise ImportInputError(path, line, f"unsupported solution format '{' '.join(toks[:4])} ...': expected "
                           "latitude/longitude/height or x/y/z-ecef (an ENU or NMEA output is not a position fix)")


def _time(path: Path, ln: int, toks: list[str], system: str) -> float:
    a, b = toks[0], toks[1]
    try:
        if "/" in a:
            t = _dt.datetime.strptime(f"{a} {b[:15]}", "%Y/%m/%d %H:%M:%S.%f" if "." in b else "%Y/%m/%d %H:%M:%S")
            if system == "GPST":
                return t_gps_s_from_datetime(t)
            return gpst_from_utc_datetime(t - _dt.timedelta(hours=9) if system == "JST" else t)
        week, tow = int(a), float(b)
    except ValueError:
        raise ImportInputError(path, ln, f"time '{a} {b}' is neither 'yyyy/mm/dd hh:mm:ss.sss' nor "
                               "'week seconds'") from None
    if system != "GPST":
        raise ImportInputError(path, ln, f"GPS week and seconds with a {system} header: not an RTKLIB time format")
    return float(t_gps_s_from_week_tow(week, tow))


def _dms(d: str, m: str, s: str) -> float:
    neg = d.strip().startswith("-")
    v = abs(float(d)) + float(m) / 60.0 + float(s) / 3600.0
    return -v if neg else v


def _numbers(path: Path, ln: int, toks: list[str], names: list[str]) -> list[float]:
    out = []
    for tok, name in zip(toks, names):
        try:
            out.append(float(tok))
        except ValueError:
            raise ImportInputError(path, ln, f"{name} '{tok}' is not a number") from None
    return out


def _cov(sd: np.ndarray) -> np.ndarray:
    """(n, 3, 3) covariances from RTKLIB's sigmas (s1 s2 s3 s12 s23 s31, the off-diagonal
    ones signed square roots of the covariance)."""
    c = np.zeros((sd.shape[0], 3, 3))
    for k in range(3):
        c[:, k, k] = sd[:, k] ** 2
    for (i, j), col in (((0, 1), 3), ((1, 2), 4), ((2, 0), 5)):
        v = np.sign(sd[:, col]) * sd[:, col] ** 2
        c[:, i, j] = c[:, j, i] = v
    return c


def read_pos(path: str | Path, settings: dict | None = None) -> PosFile:
    """Parse an RTKLIB .pos file (module docstring); ``settings`` is the ``[rtklib_pos]`` table."""
    path = Path(path)
    s = {k: v.default for k, v in SCHEMA["rtklib_pos"].items()} | (settings or {})
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except FileNotFoundError:
        raise ImportInputError(path, None, "file not found") from None
    first, head = _find_header(path, lines)
    system, form = head[0], _form(path, head, first)
    pos_n = 7 if form == "llh-dms" else 3
    names = head[1:]
    rows, t_list, nan_lines = [], [], []
    n_min = pos_n + 10
    for i in range(first, len(lines)):
        raw = lines[i]
        if not raw.strip() or raw.lstrip().startswith("%"):
            continue
        ln, toks = i + 1, raw.split()
        nt = len(toks) - 2
        if nt not in (n_min, n_min + 9):
            raise ImportInputError(path, ln, f"expected {n_min + 2} or {n_min + 11} fields (time, position, Q, ns, "
                                   f"6 sigmas, age, ratio[, 9 velocity fields]), found {len(toks)}")
        t = _time(path, ln, toks, system)
        if form == "llh-dms":
            p = toks[2:8]
            _numbers(path, ln, p, ["latitude"] * 3 + ["longitude"] * 3)
            pos = [_dms(*p[:3]), _dms(*p[3:])] + _numbers(path, ln, toks[8:9], ["height"])
            rest = toks[9:]
        else:
            pos = _numbers(path, ln, toks[2:5], names[:3])
            rest = toks[5:]
        vals = _numbers(path, ln, rest, ["Q", "ns", "sd1", "sd2", "sd3", "sd12", "sd23", "sd31", "age", "ratio",
                                         "v1", "v2", "v3", "sdv1", "sdv2", "sdv3", "sdv12", "sdv23", "sdv31"])
        row = pos + vals
        if not np.all(np.isfinite(row)) or not np.isfinite(t):
            nan_lines.append(ln)
            continue
        if not (float(vals[0]).is_integer() and 1 <= vals[0] <= 6):
            raise ImportInputError(path, ln, f"Q = {rest[0]}, expected an integer 1-6 (1 fixed, 2 float, 3 sbas, "
                                   "4 dgps, 5 single, 6 ppp)")
        rows.append((ln, row))
        t_list.append(t)
    if not rows:
        raise ImportInputError(path, None, f"no usable solution line ({len(nan_lines)} with NaN)")
    return _assemble(path, system, form, rows, np.array(t_list), nan_lines, s, head)


def _check_sigmas(path: Path, lns: np.ndarray, sig: np.ndarray, names, floor: float, key: str,
                  floored: list[int]) -> np.ndarray:
    bad = ~(sig > 0)
    if floor > 0:
        low = np.any(sig < floor, axis=1)
        floored += lns[low].tolist()
        return np.maximum(sig, floor)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise ImportInputError(path, int(lns[k]), f"{names[j]} = {float(sig[k, j])!r}: a sigma must be > 0 "
                               f"({int(bad.any(axis=1).sum())} line(s) in all; set [rtklib_pos] {key} to floor them)")
    return sig


def _assemble(path, system, form, rows, t, nan_lines, s, head) -> PosFile:
    lns = np.array([ln for ln, _ in rows])
    a = np.array([r[:16] for _, r in rows])
    d = np.diff(t)
    if np.any(d <= 0):
        k = int(np.nonzero(d <= 0)[0][0]) + 1
        kind = "the same time as" if d[k - 1] == 0 else "earlier than"
        raise ImportInputError(path, int(lns[k]), f"solution time is {kind} line {lns[k - 1]} "
                               f"({int((d <= 0).sum())} such line(s)): times must increase")
    has_vel = all(len(r) == 22 for _, r in rows) and s["velocity"]
    if form == "xyz":
        r_e = a[:, 0:3]
        llh = frames.ecef_to_llh(r_e)
    else:
        llh = np.column_stack([np.radians(a[:, 0]), np.radians(a[:, 1]), a[:, 2]])
    floored: list[int] = []
    sd = a[:, 5:11]
    if form == "xyz":
        R = np.swapaxes(frames.R_e_n(llh[:, 0], llh[:, 1]), -1, -2)      # e -> n (ENU), per row
        cov = np.einsum("kij,kjl,kml->kim", R, _cov(sd), R)
        sig = np.sqrt(np.clip(np.diagonal(cov, axis1=1, axis2=2), 0.0, None))
        names = ("sdx/sdy/sdz east", "north", "up")
    else:
        sig = sd[:, [1, 0, 2]]                                                # sde, sdn, sdu
        names = ("sde(m)", "sdn(m)", "sdu(m)")
    sig = _check_sigmas(path, lns, sig, names, s["min_sigma_m"], "min_sigma_m", floored)
    vel = sig_v = None
    if has_vel:
        v = np.array([r[13:22] for _, r in rows])
        if form == "xyz":
            vel = np.einsum("kij,kj->ki", R, v[:, 0:3])
            cv = np.einsum("kij,kjl,kml->kim", R, _cov(v[:, 3:9]), R)
            sig_v = np.sqrt(np.clip(np.diagonal(cv, axis1=1, axis2=2), 0.0, None))
        else:
            vel = v[:, [1, 0, 2]]                                             # ve, vn, vu
            sig_v = v[:, [4, 3, 5]]
        sig_v = _check_sigmas(path, lns, sig_v, ("sdve", "sdvn", "sdvu"), s["min_sigma_vel_mps"],
                              "min_sigma_vel_mps", floored)
    fixes = Fixes(t, np.degrees(llh[:, 0]), np.degrees(llh[:, 1]), llh[:, 2], sig,
                  quality=a[:, 3].astype(int), n_sat=a[:, 4].astype(int), vel_enu_mps=vel, sigma_vel_enu_mps=sig_v)
    return PosFile(fixes, system, form, nan_lines, sorted(set(floored)), head)


def report_lines(pos: PosFile, path) -> list[str]:
    """Import-report lines about a parsed .pos file (counts by quality, NaN rows, floors)."""
    f = pos.fixes
    q = ", ".join(f"{n} {name}" for name, n in f.quality_counts().items())
    out = [f"{path}: {len(f)} fixes ({q}), {pos.form}, time {pos.time_system}"
           + (", with velocity" if f.vel_enu_mps is not None else ", no velocity")]
    if pos.dropped_nan_lines:
        ls = ", ".join(map(str, pos.dropped_nan_lines[:10])) + (" ..." if len(pos.dropped_nan_lines) > 10 else "")
        out.append(f"{path}: {len(pos.dropped_nan_lines)} line(s) with NaN dropped (lines {ls})")
    if pos.floored_lines:
        out.append(f"{path}: {len(pos.floored_lines)} line(s) with a sigma raised to the floor")
    return out


def run(src: str | Path, settings_path: str | Path | None = None):
    """Import a .pos file alone: a drive directory with gnss_fix.csv (add an IMU with
    ``vehnav import imu-csv ... [gnss] pos_file``)."""
    from vehnav.io.importers.settings import load_settings
    from vehnav.io.importers.write import ImportedDrive

    src = Path(src)
    s = load_settings(SCHEMA, settings_path)
    pos = read_pos(src, s["rtklib_pos"])
    f = pos.fixes
    tables = {"drive": [("name", src.stem, "")],
              "sensors": [("imu", False, "a .pos file alone: no IMU"), ("gnss_fix", True, f"from {src.name}")],
              "estimator": estimator_rows(f)}
    assumptions = [f"times in {pos.time_system}" + (" converted to GPST with the leap seconds" if pos.time_system != "GPST"
                                                    else ""),
                   "positions are the antenna's (RTKLIB's solution point), heights ellipsoidal",
                   "sigmas as RTKLIB computed them (RTKLIB's sigmas are often optimistic for float and single fixes)"]
    return ImportedDrive("rtklib-pos", src, tables, assumptions, report_lines(pos, src), fixes=f, schema=SCHEMA,
                         settings=s)
