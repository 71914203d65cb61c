"""The `Drive`: a drive's configuration and its typed, validated sensor streams.

Every stream is stamped in GPS seconds (``t_gps_s``, strictly increasing) and holds
float64 arrays of n rows. A stream is constructed from arrays and validated at once
(shapes, finiteness, time order); readers in `vehnav.io` add file and line numbers to
their errors. The GNSS observation and navigation files stay RINEX on disk: the `Drive`
holds their paths and `vehnav.gnss` reads them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from vehnav import frames
from vehnav.config import DriveConfig


def _as_rows(name: str, a, n: int, width: int | None) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    want = (n,) if width is None else (n, width)
    if a.shape != want:
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    if not np.isfinite(a).all():
        k = int(np.nonzero(~np.isfinite(a.reshape(n, -1)).all(axis=1))[0][0])
        raise ValueError(f"{name}: non-finite value in row {k}")
    return a


def _check_time(name: str, t) -> np.ndarray:
    t = np.ascontiguousarray(t, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"{name}.t_gps_s: expected a non-empty 1-D array, got shape {t.shape}")
    if not np.isfinite(t).all():
        raise ValueError(f"{name}.t_gps_s: non-finite time stamp")
    bad = np.nonzero(~(np.diff(t) > 0))[0]
    if bad.size:
        raise ValueError(f"{name}.t_gps_s: not strictly increasing at row {int(bad[0]) + 1} "
                         f"({float(t[bad[0] + 1])!r} after {float(t[bad[0]])!r})")
    return t


@dataclass(frozen=True, eq=False)
class ImuStream:
    """IMU samples in b: angular rate [rad/s] and specific force [m/s^2], each the average
    over the interval ending at ``t_gps_s`` (increment / dt)."""

    t_gps_s: np.ndarray
    gyro_radps: np.ndarray   # (n, 3)
    acc_mps2: np.ndarray     # (n, 3)

    def __post_init__(self):
        t = _check_time("imu", self.t_gps_s)
        object.__setattr__(self, "t_gps_s", t)
        object.__setattr__(self, "gyro_radps", _as_rows("imu.gyro_radps", self.gyro_radps, t.size, 3))
        object.__setattr__(self, "acc_mps2", _as_rows("imu.acc_mps2", self.acc_mps2, t.size, 3))


@dataclass(frozen=True, eq=False)
class WheelStream:
    """Wheel speeds [m/s], columns front-left, front-right, rear-left, rear-right; like every
    sensor stream, each sample is the average over the interval ending at ``t_gps_s``."""

    t_gps_s: np.ndarray
    speed_mps: np.ndarray    # (n, 4): fl, fr, rl, rr

    def __post_init__(self):
        t = _check_time("wheels", self.t_gps_s)
        object.__setattr__(self, "t_gps_s", t)
        object.__setattr__(self, "speed_mps", _as_rows("wheels.speed_mps", self.speed_mps, t.size, 4))


@dataclass(frozen=True, eq=False)
class GlyrsStream:
    """G-sensor specific forces GL1, GL2 [m/s^2] (45 deg to the GY axes, eq (4)) and the
    yaw rate, each the average over the interval ending at ``t_gps_s``. The
    yaw-rate-sensor rate [rad/s] is right-handed about GY z (Z up), i.e. positive when the
    vehicle turns left (counter-clockwise seen from above). The paper's ``gamma`` is
    clockwise positive: ``vehnav.models.glyrs.paper_gamma`` converts."""

    t_gps_s: np.ndarray
    gl1_mps2: np.ndarray
    gl2_mps2: np.ndarray
    yaw_rate_radps: np.ndarray

    def __post_init__(self):
        t = _check_time("glyrs", self.t_gps_s)
        object.__setattr__(self, "t_gps_s", t)
        for name in ("gl1_mps2", "gl2_mps2", "yaw_rate_radps"):
            object.__setattr__(self, name, _as_rows(f"glyrs.{name}", getattr(self, name), t.size, None))


FIX_QUALITY = {1: "fixed", 2: "float", 3: "sbas", 4: "dgps", 5: "single", 6: "ppp"}
"""RTKLIB's solution quality flag ``Q`` (the optional ``quality`` column of gnss_fix.csv)."""


@dataclass(frozen=True, eq=False)
class GnssFixStream:
    """Loose GNSS solutions of the antenna, as written in the file: WGS84 latitude and
    longitude [deg], ellipsoidal height [m] and their 1-sigma in east, north, up [m].

    Optional (None when the file has no such column): ``quality`` (int, RTKLIB's Q,
    `FIX_QUALITY`), ``n_sat`` (satellites used), and the antenna velocity in east, north,
    up [m/s] with its 1-sigma (``vel_enu_mps`` and ``sigma_vel_enu_mps`` both or neither),
    or east and north only ((n, 2): a receiver that gives speed and course, no vertical
    velocity; `horizontal_velocity_only`).
    """

    t_gps_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    h_m: np.ndarray
    sigma_enu_m: np.ndarray  # (n, 3)
    quality: np.ndarray | None = None            # (n,) int, RTKLIB Q
    n_sat: np.ndarray | None = None              # (n,) int
    vel_enu_mps: np.ndarray | None = None        # (n, 3), or (n, 2): east, north only
    sigma_vel_enu_mps: np.ndarray | None = None  # the same shape

    def __post_init__(self):
        t = _check_time("gnss_fix", self.t_gps_s)
        n = t.size
        object.__setattr__(self, "t_gps_s", t)
        for name in ("lat_deg", "lon_deg", "h_m"):
            object.__setattr__(self, name, _as_rows(f"gnss_fix.{name}", getattr(self, name), n, None))
        object.__setattr__(self, "sigma_enu_m", _as_rows("gnss_fix.sigma_enu_m", self.sigma_enu_m, n, 3))
        for name in ("quality", "n_sat"):
            a = getattr(self, name)
            if a is not None:
                a = _as_rows(f"gnss_fix.{name}", a, n, None)
                bad = np.nonzero(a != np.round(a))[0]
                if bad.size:
                    raise ValueError(f"gnss_fix.{name}: not an integer in row {int(bad[0])} ({a[bad[0]]!r})")
                object.__setattr__(self, name, a.astype(np.int64))
        if (self.vel_enu_mps is None) != (self.sigma_vel_enu_mps is None):
            raise ValueError("gnss_fix: velocity and its sigma come together (vel_enu_mps and sigma_vel_enu_mps)")
        if self.vel_enu_mps is not None:
            shape = np.shape(self.vel_enu_mps)
            width = 2 if len(shape) == 2 and shape[1] == 2 else 3      # east/north only, or all three
            object.__setattr__(self, "vel_enu_mps", _as_rows("gnss_fix.vel_enu_mps", self.vel_enu_mps, n, width))
            object.__setattr__(self, "sigma_vel_enu_mps",
                               _as_rows("gnss_fix.sigma_vel_enu_mps", self.sigma_vel_enu_mps, n, width))

    @property
    def horizontal_velocity_only(self) -> bool:
        """The file's velocity is east and north only (no vertical velocity)."""
        return self.vel_enu_mps is not None and self.vel_enu_mps.shape[1] == 2

    @property
    def llh(self) -> np.ndarray:
        """(n, 3) geodetic positions (lat [rad], lon [rad], h [m])."""
        return np.column_stack([np.radians(self.lat_deg), np.radians(self.lon_deg), self.h_m])

    @property
    def r_e(self) -> np.ndarray:
        return frames.llh_to_ecef(self.llh)

    def select(self, keep) -> "GnssFixStream":
        """The rows where the boolean mask (or index array) ``keep`` selects."""
        def sub(a):
            return None if a is None else a[keep]
        return GnssFixStream(self.t_gps_s[keep], self.lat_deg[keep], self.lon_deg[keep], self.h_m[keep],
                             self.sigma_enu_m[keep], sub(self.quality), sub(self.n_sat), sub(self.vel_enu_mps),
                             sub(self.sigma_vel_enu_mps))


@dataclass(frozen=True, eq=False)
class Truth:
    """Reference trajectory of the IMU point: ECEF position, velocity and ``R_e_b`` as a
    quaternion (w, x, y, z), plus named extra columns (side slip, biases, ...)."""

    t_gps_s: np.ndarray
    r_e: np.ndarray          # (n, 3)
    v_e: np.ndarray          # (n, 3)
    q_e_b: np.ndarray        # (n, 4) w, x, y, z
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self):
        t = _check_time("truth", self.t_gps_s)
        object.__setattr__(self, "t_gps_s", t)
        object.__setattr__(self, "r_e", _as_rows("truth.r_e", self.r_e, t.size, 3))
        object.__setattr__(self, "v_e", _as_rows("truth.v_e", self.v_e, t.size, 3))
        object.__setattr__(self, "q_e_b", _as_rows("truth.q_e_b", self.q_e_b, t.size, 4))
        object.__setattr__(self, "extras", {k: _as_rows(f"truth.{k}", v, t.size, None) for k, v in self.extras.items()})

    @property
    def R_e_b(self) -> np.ndarray:
        return frames.dcm_from_quat(self.q_e_b)


@dataclass(frozen=True, eq=False)
class Drive:
    """A drive: configuration, streams (None where the drive has none) and RINEX paths."""

    config: DriveConfig
    imu: ImuStream | None = None
    wheels: WheelStream | None = None
    glyrs: GlyrsStream | None = None
    gnss_fix: GnssFixStream | None = None
    truth: Truth | None = None
    speed: WheelStream | None = None     # one vehicle speed, in all four columns (speed.csv)
    rover_obs: Path | None = None
    base_obs: Path | None = None
    nav: Path | None = None
    root: Path | None = None

    def with_imu_spec(self, **changes) -> "Drive":
        """The drive with these fields of its ``[imu]`` spec (`vehnav.config.ImuSpec`)
        replaced: the noise and bias calibrations of `vehnav.ins`, the time offset."""
        return replace(self, config=replace(self.config, imu=replace(self.config.imu, **changes)))

    def with_imu_time_offset(self, dt_s: float) -> "Drive":
        """The drive with ``dt_s`` added to the IMU stamps and to ``[imu] time_offset_s`` (so
        `vehnav.io.drive_dir.write_drive` still writes the logged stamps)."""
        spec = self.config.imu
        d = self if spec is None else self.with_imu_spec(time_offset_s=spec.time_offset_s + dt_s)
        return replace(d, imu=replace(self.imu, t_gps_s=self.imu.t_gps_s + dt_s))

    def streams(self) -> dict[str, object]:
        """The sensor streams present, by name."""
        names = ("imu", "wheels", "glyrs", "gnss_fix", "speed", "truth")
        return {n: getattr(self, n) for n in names if getattr(self, n) is not None}

    def time_span_gps_s(self) -> tuple[float, float]:
        """First and last time stamp over all streams present."""
        ts = [s.t_gps_s for s in self.streams().values()]
        if not ts:
            raise ValueError("drive has no streams")
        return min(float(t[0]) for t in ts), max(float(t[-1]) for t in ts)

    def summary(self) -> str:
        """A few human-readable lines: streams, sample counts, rates, time span."""
        lines = [f"drive {self.config.drive.name or '(unnamed)'}" + (f" at {self.root}" if self.root else "")]
        for name, s in self.streams().items():
            t = s.t_gps_s
            rate = (t.size - 1) / (t[-1] - t[0]) if t.size > 1 and t[-1] > t[0] else float("nan")
            lines.append(f"  {name:9s} {t.size:8d} samples  {t[0]:.3f} .. {t[-1]:.3f} GPS s  ({rate:.2f} Hz)")
        for name in ("rover_obs", "base_obs", "nav"):
            p = getattr(self, name)
            if p is not None:
                lines.append(f"  {name:9s} {p}")
        for o in self.config.outages:
            lines.append(f"  {o.label or 'outage'}: {o.start_gps_s:.1f} .. {o.end_gps_s:.1f} GPS s "
                         f"({o.end_gps_s - o.start_gps_s:.0f} s)")
        return "\n".join(lines)
