"""Time bases of imported streams -> GPS seconds (``t_gps_s``, vehnav's one clock).

* UTC -> GPST: GPS time runs ahead of UTC by the leap seconds inserted since 1980-01-06
  (`LEAP_SECONDS`, IERS Bulletin C; 18 s since 2017-01-01).
* Boot time + a constant offset (comma2k19: the offset is measured from the segment's own
  pairs of boot and GPS times, `constant_offset_s`).
* A tick counter mapped through an RTKLIB demo5 TIMETAG file (`read_timetag`,
  `ticks_to_gpst`): the file gives the GPST time of the first tick and the PC ticks [ms]
  at which each chunk of the log arrived; the counter is mapped linearly between the log's
  start and end, as the publisher of the GNSS_IMU data does.
"""

from __future__ import annotations

import datetime as _dt
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vehnav.io.importers.errors import ImportInputError

UNIX_TO_GPS_S = 315964800.0   # 1980-01-06 00:00:00 minus 1970-01-01 00:00:00, seconds (no leap seconds)

# (first UTC day of the new offset, GPS - UTC [s]); the table ends at the last leap second
# announced by the IERS before this table was written (2017-01-01, +18 s).
LEAP_SECONDS: tuple[tuple[_dt.date, int], ...] = (
    (_dt.date(1981, 7, 1), 1), (_dt.date(1982, 7, 1), 2), (_dt.date(1983, 7, 1), 3), (_dt.date(1985, 7, 1), 4),
    (_dt.date(1988, 1, 1), 5), (_dt.date(1990, 1, 1), 6), (_dt.date(1991, 1, 1), 7), (_dt.date(1992, 7, 1), 8),
    (_dt.date(1993, 7, 1), 9), (_dt.date(1994, 7, 1), 10), (_dt.date(1996, 1, 1), 11), (_dt.date(1997, 7, 1), 12),
    (_dt.date(1999, 1, 1), 13), (_dt.date(2006, 1, 1), 14), (_dt.date(2009, 1, 1), 15), (_dt.date(2012, 7, 1), 16),
    (_dt.date(2015, 7, 1), 17), (_dt.date(2017, 1, 1), 18),
)
_LEAP_UNIX_S = np.array([(_dt.datetime.combine(d, _dt.time()) - _dt.datetime(1970, 1, 1)).total_seconds()
                         for d, _ in LEAP_SECONDS])
_LEAP_COUNT = np.array([n for _, n in LEAP_SECONDS], dtype=float)


def leap_seconds_at_unix_utc(t_unix_utc_s) -> np.ndarray:
    """GPS - UTC [s] at UTC instants given as Unix seconds (0 before 1981-07-01)."""
    idx = np.searchsorted(_LEAP_UNIX_S, np.asarray(t_unix_utc_s, dtype=float), side="right")
    return np.where(idx > 0, _LEAP_COUNT[np.maximum(idx - 1, 0)], 0.0)


def gpst_from_unix_utc(t_unix_utc_s) -> np.ndarray:
    """GPS seconds of UTC instants given as Unix seconds (leap seconds applied)."""
    t = np.asarray(t_unix_utc_s, dtype=float)
    return t - UNIX_TO_GPS_S + leap_seconds_at_unix_utc(t)


def gpst_from_utc_datetime(t: _dt.datetime) -> float:
    """GPS seconds of a naive UTC ``datetime``."""
    unix = (t - _dt.datetime(1970, 1, 1)).total_seconds()
    return float(gpst_from_unix_utc(unix))


def constant_offset_s(path: str | Path, t_a_s: np.ndarray, t_b_s: np.ndarray, tolerance_s: float = 1e-3) -> float:
    """The constant ``t_b - t_a`` (e.g. GPS seconds minus boot time), or an `ImportInputError`
    when its spread exceeds ``tolerance_s`` (then the clocks drift and one offset is wrong)."""
    d = np.asarray(t_b_s, dtype=float) - np.asarray(t_a_s, dtype=float)
    spread = float(d.max() - d.min())
    if spread > tolerance_s:
        raise ImportInputError(path, None, f"the offset between the two time bases varies by {spread:.6g} s over the "
                               f"file (more than {tolerance_s:g} s): not a constant offset, cannot map one to the other")
    return float(np.median(d))


@dataclass(frozen=True)
class TimeTag:
    """An RTKLIB demo5 TIMETAG file: the GPST start and the (PC tick [ms], file position) pairs."""

    start_gpst_s: float
    tick_ms: np.ndarray
    file_pos: np.ndarray

    @property
    def end_gpst_s(self) -> float:
        """GPST of the last chunk (start + the last tick)."""
        return self.start_gpst_s + float(self.tick_ms[-1]) / 1000.0


def read_timetag(path: str | Path) -> TimeTag:
    """Read a TIMETAG file: a 60-byte header starting ``TIMETAG RTKLIB``, uint32 start tick,
    uint32 GPST seconds (Unix-epoch form, no leap seconds), float64 fraction, then
    (uint32 tick [ms since the start], uint32 byte position) pairs, little-endian."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ImportInputError(path, None, "TIMETAG file not found") from None
    if not data.startswith(b"TIMETAG RTKLIB") or len(data) < 76:
        raise ImportInputError(path, None, "not an RTKLIB TIMETAG file (expected a 60-byte header starting "
                               "'TIMETAG RTKLIB', then the start time)")
    _tick0, sec, frac = struct.unpack_from("<IId", data, 60)
    body = data[76:]
    if len(body) % 8 or not body:
        raise ImportInputError(path, None, f"{len(body)} bytes after the header: expected (uint32 tick, uint32 "
                               "position) pairs of 8 bytes")
    pairs = np.frombuffer(body, dtype="<u4").reshape(-1, 2).astype(np.int64)
    if not 0.0 <= frac < 1.0:
        raise ImportInputError(path, None, f"start-time fraction {frac!r} is not in [0, 1): not a TIMETAG file?")
    d = np.diff(pairs[:, 0])
    if np.any(d < 0):
        k = int(np.nonzero(d < 0)[0][0]) + 1
        raise ImportInputError(path, None, f"tick of record {k + 1} ({pairs[k, 0]}) is before the previous one "
                               f"({pairs[k - 1, 0]}): the ticks must not decrease")
    return TimeTag(float(sec) - UNIX_TO_GPS_S + float(frac), pairs[:, 0], pairs[:, 1])


def ticks_to_gpst(path: str | Path, ticks: np.ndarray, tag: TimeTag, tick_hz: float,
                  max_rate_error: float = 2e-3) -> np.ndarray:
    """GPST of a device tick counter: the first tick at ``tag.start_gpst_s``, the last at
    ``tag.end_gpst_s``, linear in between (the device clock's rate error absorbed).

    An `ImportInputError` on ``path`` when the counter does not increase, or when its span
    at ``tick_hz`` differs from the TIMETAG span by more than ``max_rate_error`` (2e-3:
    crystal clocks are within 1e-4; more is a wrong tick rate or the wrong .tag file).
    """
    ticks = np.asarray(ticks, dtype=float)
    span_dev = (ticks[-1] - ticks[0]) / tick_hz
    span_tag = tag.end_gpst_s - tag.start_gpst_s
    if not span_dev > 0 or abs(span_tag / span_dev - 1.0) > max_rate_error:
        raise ImportInputError(path, None, f"the tick counter spans {span_dev:.6g} s at tick_hz = {tick_hz:g}, the "
                               f"TIMETAG file {span_tag:.6g} s: more than {max_rate_error:.1%} apart (a wrong tick_hz, or "
                               "the .tag file of another log?)")
    return tag.start_gpst_s + (ticks - ticks[0]) * (span_tag / (ticks[-1] - ticks[0]))
