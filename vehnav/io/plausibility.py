"""Plausibility checks of a drive's sensor streams against its drive.toml, at load time.

`read_drive` calls `check_drive` after the files are read and their format is checked.
These are input checks, not estimator options: each problem is a one-line
`DriveFormatError` naming the file, the line (where one row is at fault) and the number
that triggered it, or a `logging` warning where the data may still be right. They need no
estimator and no GNSS processing; the thresholds are the constants below.

Checks, in this order (an error stops at the first):

1. **Declared rates** (imu.csv, wheels.csv, glyrs.csv): the median sample interval against
   ``1 / rate_hz`` of the stream's drive.toml table; more than `RATE_TOLERANCE` (10 %) apart
   is an error naming both numbers.
2. **IMU gaps**: an interval longer than `MAX_IMU_GAP_INTERVALS` (5) median intervals inside
   imu.csv is an error naming the line after the gap and its length (the estimators
   integrate the IMU from sample to sample and need a continuous stream), unless the
   caller allows it: `vehnav.api.solve` splits the drive at its gaps (`vehnav.segments`).
3. **IMU units at rest**: over the first `REST_WINDOW_S` (1 s) block at rest -- every
   accelerometer axis steadier than `ACC_REST_REL_STD` of the mean magnitude, every gyro axis
   steadier than `GYRO_REST_STD_RADPS`, the mean gyro below `GYRO_REST_MAX_RADPS` and,
   when the drive has wheel speeds, every wheel's mean below `WHEEL_REST_MPS` -- the mean
   specific force must be within `GRAVITY_BAND_MPS2` (9.0-10.6 m/s^2); otherwise an error
   that says which unit the number looks like (g, mg, cm/s^2, ...). The gyro at rest: over the
   first block where the wheels (means below `WHEEL_REST_MPS`) and the IMU spread show rest,
   the mean angular rate must be below `GYRO_REST_MAX_RADPS` (0.05 rad/s; a larger value
   suggests deg/s or a gross bias). Without a rest block (or without wheels, for the gyro)
   the check is skipped: no false alarms on drives that start moving.
4. **IMU units anywhere** (moving or not): the 1-s mean specific force within
   `ACC_SUSTAINED_BAND_MPS2` (5-30 m/s^2) and the 1-s mean angular rate below
   `GYRO_MAX_SUSTAINED_RADPS` (3 rad/s): a road vehicle neither falls nor spins at 172 deg/s
   for a second; outside, the accelerometer is in g or mg, the gyro in deg/s.
5. **Wheel speeds**: a value below `WHEEL_MIN_MPS` (-1 m/s) or above `WHEEL_MAX_MPS`
   (100 m/s) is an error naming the line and the column.
6. **A wheel that disagrees** (warning): over the rows where the median of the four wheels
   exceeds `WHEEL_MOVING_MPS`, a wheel whose median differs from the median of the other
   three wheels' medians by more than `WHEEL_DISAGREE_REL` (20 %).
7. **Outage windows** (warning): an ``[[outage]]`` that does not overlap the drive's sensor
   streams drops no GNSS epoch -- harmless to the solution, so not an error, but almost
   always a time-system slip (seconds of the GPS week for GPS seconds).

The drive.toml values themselves (sigmas > 0, lever arms, mounting angles, the base
position) are checked when drive.toml is parsed (`vehnav.config.Key`'s bounds).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from vehnav import frames
from vehnav.io.csvtable import DriveFormatError

log = logging.getLogger(__name__)

RATE_TOLERANCE = 0.10           # a rate_hz 10 % off the data is a wrong declaration, not clock drift (ppm)
MAX_IMU_GAP_INTERVALS = 5.0     # up to 5 lost samples are bridged by the integration; more is a gap in the data
REST_WINDOW_S = 1.0             # one second: long enough to average the noise, short enough to find a stop
ACC_REST_REL_STD = 0.02         # at rest each accelerometer axis varies < 2 % of g (noise, engine vibration)
GYRO_REST_STD_RADPS = 0.02      # at rest each gyro axis varies < 0.02 rad/s (MEMS noise at 100 Hz is < 2e-3)
GYRO_REST_MAX_RADPS = 0.05      # at rest the gyro reads Earth rate plus bias: < 0.05 rad/s even for MEMS (10 deg/h = 5e-5)
WHEEL_REST_MPS = 0.05           # every wheel's 1-s mean below 5 cm/s: standing (the speed quantum is about 1 cm/s)
GRAVITY_BAND_MPS2 = (9.0, 10.6)  # normal gravity is 9.78-9.83 m/s^2; the band leaves room for a bias and a slope
ACC_SUSTAINED_BAND_MPS2 = (5.0, 30.0)  # a 1-s mean specific force outside 0.5-3 g: falling or a crash, or not m/s^2
GYRO_MAX_SUSTAINED_RADPS = 3.0  # a road vehicle does not rotate at 172 deg/s for a whole second: deg/s?
WHEEL_MIN_MPS = -1.0            # the wheel model is forward driving; a speed below -1 m/s is a sign error
WHEEL_MAX_MPS = 100.0           # 360 km/h is beyond road vehicles: km/h written as m/s (x 3.6)?
WHEEL_MOVING_MPS = 2.0          # rows where the median wheel is above 2 m/s count as moving
WHEEL_DISAGREE_REL = 0.20       # cornering makes inner and outer wheels differ by track/radius: < 20 % on roads

_G = frames.G0_MPS2
_ACC_UNITS = (("g", 1.0 / _G), ("mg", 1000.0 / _G), ("cm/s^2", 100.0), ("mm/s^2", 1000.0), ("ft/s^2", 1.0 / 0.3048))


def _line(k: int) -> int:
    """File line of data row k (line 1 is the header)."""
    return int(k) + 2


def _acc_unit_hint(value_mps2: float) -> str:
    """The unit an accelerometer magnitude looks like: the closest common one, if within 10 %."""
    if value_mps2 > 0:
        off, name, g_in_unit = min((abs(math.log(value_mps2 / (_G * k))), name, _G * k) for name, k in _ACC_UNITS)
        if off < math.log(1.1):
            return f": it looks like the accelerometer is in {name} (1 g = {g_in_unit:.6g} {name})"
    if value_mps2 < 0.5:
        return ": is the accelerometer column empty (zeros) or gravity removed?"
    return ""


def check_rate(path: Path, t: np.ndarray, rate_hz: float, table: str) -> float:
    """Check 1: the median sample interval against drive.toml's ``rate_hz``; returns the median interval."""
    if t.size < 2:
        return 1.0 / rate_hz
    dt = float(np.median(np.diff(t)))
    declared = 1.0 / rate_hz
    if abs(dt - declared) > RATE_TOLERANCE * declared:
        raise DriveFormatError(path, None, f"the median sample interval is {dt * 1e3:.6g} ms ({1.0 / dt:.6g} Hz), "
                               f"but drive.toml [{table}] rate_hz = {rate_hz:g} Hz ({declared * 1e3:.6g} ms): "
                               f"more than {RATE_TOLERANCE:.0%} apart (a wrong rate_hz, or time stamps not in seconds?)")
    return dt


def check_imu_gaps(path: Path, t: np.ndarray, dt: float) -> None:
    """Check 2: no interval longer than `MAX_IMU_GAP_INTERVALS` median intervals."""
    d = np.diff(t)
    bad = np.nonzero(d > MAX_IMU_GAP_INTERVALS * dt)[0]
    if bad.size == 0:
        return
    k = int(bad[0]) + 1
    line = _line(k)
    more = f" ({bad.size - 1} more gap(s) after it)" if bad.size > 1 else ""
    raise DriveFormatError(path, line, f"{d[k - 1]:.6g}-s gap in the IMU stream before this row "
                           f"(t_gps_s {float(t[k - 1])!r} on line {line - 1}, then {float(t[k])!r}: {d[k - 1] / dt:.0f} sample "
                           f"intervals of {dt * 1e3:.4g} ms, at most {MAX_IMU_GAP_INTERVALS:g} accepted){more}; "
                           f"vehnav needs a continuous IMU stream: split the drive at line {line}")


def _blocks(a: np.ndarray, n: int) -> np.ndarray:
    nb = a.shape[0] // n
    return a[:nb * n].reshape(nb, n, *a.shape[1:])


def _wheel_state(imu_t: np.ndarray, n: int, wheels) -> tuple[np.ndarray, np.ndarray]:
    """Per IMU block: (wheel samples in it and every wheel's mean below `WHEEL_REST_MPS`,
    some wheel's mean at or above it). Means, not samples: a sensor's noise about 0 is rest."""
    nb = imu_t.size // n
    if wheels is None or nb == 0:
        return np.zeros(nb, bool), np.zeros(nb, bool)
    edges = np.r_[imu_t[0] - 1e-9, imu_t[n - 1:nb * n:n]]         # block b: (edges[b], edges[b + 1]]
    idx = np.searchsorted(wheels.t_gps_s, edges, side="right")
    cum = np.vstack([np.zeros((1, wheels.speed_mps.shape[1])), np.cumsum(wheels.speed_mps, axis=0)])
    count = idx[1:] - idx[:-1]
    mean = (cum[idx[1:]] - cum[idx[:-1]]) / np.maximum(count, 1)[:, None]
    fast = np.any(np.abs(mean) >= WHEEL_REST_MPS, axis=1) & (count > 0)
    return (count > 0) & ~fast, fast


def check_imu_units(path: Path, imu, dt: float, wheels=None) -> None:
    """Checks 3 and 4: specific force and angular rate magnitudes at rest and over any second."""
    n = max(2, int(round(REST_WINDOW_S / dt)))
    if imu.t_gps_s.size < n:
        return
    acc, gyro = _blocks(imu.acc_mps2, n), _blocks(imu.gyro_radps, n)
    f = np.linalg.norm(acc.mean(axis=1), axis=1)
    w = np.linalg.norm(gyro.mean(axis=1), axis=1)
    acc_steady = np.all(acc.std(axis=1) < ACC_REST_REL_STD * f[:, None], axis=1)
    gyro_steady = np.all(gyro.std(axis=1) < GYRO_REST_STD_RADPS, axis=1)
    wheels_rest, wheels_moving = _wheel_state(imu.t_gps_s, n, wheels)
    span = lambda b: (f"over the {n} samples from line {_line(b * n)} "        # noqa: E731
                      f"(t_gps_s {float(imu.t_gps_s[b * n])!r}, {REST_WINDOW_S:g} s)")
    rest = np.nonzero(acc_steady & gyro_steady & (w < GYRO_REST_MAX_RADPS) & ~wheels_moving)[0]
    lo, hi = GRAVITY_BAND_MPS2
    if rest.size and not lo <= f[rest[0]] <= hi:
        b = int(rest[0])
        raise DriveFormatError(path, _line(b * n), f"at rest ({span(b)}) the mean specific force is {f[b]:.6g}, "
                               f"expected gravity, {lo:g}-{hi:g} m/s^2{_acc_unit_hint(f[b])}")
    still = np.nonzero(acc_steady & gyro_steady & wheels_rest)[0]
    if still.size and not w[still[0]] < GYRO_REST_MAX_RADPS:
        b = int(still[0])
        raise DriveFormatError(path, _line(b * n), f"at rest (the wheels at 0 and the IMU steady {span(b)}) the mean "
                               f"angular rate is {w[b]:.6g}, expected below {GYRO_REST_MAX_RADPS:g} rad/s "
                               f"(Earth rate plus bias): is the gyro in deg/s (or the wheels reading 0 while moving)?")
    lo, hi = ACC_SUSTAINED_BAND_MPS2
    bad = np.nonzero((f < lo) | (f > hi))[0]
    if bad.size:
        b = int(bad[0])
        raise DriveFormatError(path, _line(b * n), f"the mean specific force {span(b)} is {f[b]:.6g}, expected "
                               f"{lo:g}-{hi:g} m/s^2 for a road vehicle{_acc_unit_hint(f[b])}")
    bad = np.nonzero(w > GYRO_MAX_SUSTAINED_RADPS)[0]
    if bad.size:
        b = int(bad[0])
        raise DriveFormatError(path, _line(b * n), f"the mean angular rate {span(b)} is {w[b]:.6g}, more than "
                               f"{GYRO_MAX_SUSTAINED_RADPS:g} rad/s ({math.degrees(GYRO_MAX_SUSTAINED_RADPS):.0f} deg/s) "
                               f"that a road vehicle does not sustain: is the gyro in deg/s instead of rad/s?")


def check_wheels(path: Path, wheels, columns) -> None:
    """Checks 5 and 6: speeds in range (error), one wheel against the others (warning)."""
    v = wheels.speed_mps
    bad = np.nonzero((v < WHEEL_MIN_MPS) | (v > WHEEL_MAX_MPS))
    if bad[0].size:
        k, j = int(bad[0][0]), int(bad[1][0])
        x = v[k, j]
        why = ("a negative speed: a sign error, or reversing, which the wheel-speed model does not cover"
               if x < WHEEL_MIN_MPS else "faster than a road vehicle: km/h instead of m/s?")
        raise DriveFormatError(path, _line(k), f"{columns[j + 1]} = {float(x)!r} m/s, expected {WHEEL_MIN_MPS:g} to "
                               f"{WHEEL_MAX_MPS:g} m/s ({why}; {bad[0].size} value(s) outside in all)")
    moving = np.median(v, axis=1) > WHEEL_MOVING_MPS
    if np.count_nonzero(moving) < 10:
        return
    med = np.median(v[moving], axis=0)
    for j in range(v.shape[1]):
        ref = float(np.median(np.delete(med, j)))
        if ref > 0 and abs(med[j] / ref - 1.0) > WHEEL_DISAGREE_REL:
            log.warning("%s: %s has a median of %.3f m/s while moving (%d rows with the median wheel above %g m/s), "
                        "the other wheels %.3f m/s: %+.0f %%, more than %.0f %% apart (a stuck, slipping or "
                        "mis-scaled wheel?)", path, columns[j + 1], med[j], np.count_nonzero(moving),
                        WHEEL_MOVING_MPS, ref, 100.0 * (med[j] / ref - 1.0), 100 * WHEEL_DISAGREE_REL)


def check_outages(cfg, streams: dict) -> None:
    """Check 7: an outage window that overlaps no sensor stream (warning, naming drive.toml's line)."""
    if not cfg.outages or not streams:
        return
    t0 = min(float(s.t_gps_s[0]) for s in streams.values())
    t1 = max(float(s.t_gps_s[-1]) for s in streams.values())
    for i, o in enumerate(cfg.outages):
        if o.end_gps_s <= t0 or o.start_gps_s >= t1:
            log.warning("%s", _outage_message(cfg, i, f"{o.start_gps_s!r} .. {o.end_gps_s!r} GPS s does not overlap "
                        f"the drive's streams ({t0!r} .. {t1!r} GPS s): it drops no GNSS epoch (seconds of the "
                        f"GPS week instead of GPS seconds?)"))


def _outage_message(cfg, index: int, msg: str) -> str:
    from vehnav.config import TomlContext

    try:
        text = Path(cfg.source).read_text(encoding="utf-8")
    except (OSError, ValueError):
        text = ""
    return str(TomlContext(cfg.source or "drive.toml", text).fail("outage", "start_gps_s", msg, index))


def check_drive(drive, paths: dict[str, Path], imu_gaps: str = "refuse") -> None:
    """Every check above on a `Drive` read from ``paths`` (stream name -> file, for the messages);
    ``imu_gaps="allow"``: IMU gaps are left to the caller (`vehnav.api.solve` splits the drive)."""
    from vehnav.io.drive_dir import WHEEL_COLUMNS

    cfg = drive.config
    dts = {}
    for name in ("imu", "wheels", "glyrs"):
        s, spec = getattr(drive, name), getattr(cfg, name)
        if s is not None and spec is not None:
            dts[name] = check_rate(paths[name], s.t_gps_s, spec.rate_hz, name)
    if drive.imu is not None and drive.imu.t_gps_s.size > 1:
        dt = dts.get("imu", float(np.median(np.diff(drive.imu.t_gps_s))))
        if imu_gaps != "allow":
            check_imu_gaps(paths["imu"], drive.imu.t_gps_s, dt)
        check_imu_units(paths["imu"], drive.imu, dt, drive.wheels)
    if drive.wheels is not None:
        check_wheels(paths["wheels"], drive.wheels, WHEEL_COLUMNS)
    if drive.speed is not None:
        check_wheels(paths["speed"], drive.speed, ("t_gps_s",) + ("speed_mps",) * 4)
    check_outages(cfg, {k: v for k, v in drive.streams().items() if k != "truth"})
