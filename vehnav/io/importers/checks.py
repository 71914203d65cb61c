"""Units and axes of an imported IMU checked against the data (and the GNSS fixes).

Each check returns a one-line result for the import report, or raises `ImportInputError`
naming the source file, the check, the number found and the setting to change:

1. `check_gravity` -- the specific force at rest (or the drive's mean) has the magnitude of
   gravity (the accelerometer unit) and points along b's +Z (the up axis).
2. `check_yaw_rate` -- the gyro Z of b against the heading rate of the GNSS track:
   correlation (the sign of the up axis for the gyro), slope (the gyro unit) and lag.
3. `check_forward` -- the accelerometer Y of b against the GNSS speed change (the forward
   axis and its sign).
4. `check_wheel_speed` -- wheel speeds against the GNSS speed (m/s, not km/h).

`suggest_axes` turns what the data say (which sensor axis carries gravity, which one the
along-track acceleration) into the axis code to use; the errors quote it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehnav import frames
from vehnav.io.importers import axes as axes_mod
from vehnav.io.importers.errors import ImportInputError

REST_WINDOW_S = 1.0             # rest is judged over 1-s blocks (enough samples to average the noise)
REST_ACC_REL_STD = 0.02         # each accelerometer axis steadier than 2 % of g at rest
REST_GYRO_STD_RADPS = 0.02      # each gyro axis steadier than 0.02 rad/s at rest
REST_GYRO_MAX_RADPS = 0.05      # the mean rate at rest below 0.05 rad/s (Earth rate plus a MEMS bias)
GRAVITY_REST_BAND_MPS2 = (9.0, 10.6)   # normal gravity 9.78-9.83 plus bias and slope
GRAVITY_MEAN_BAND_MPS2 = (8.5, 11.0)   # the whole drive's mean: accelerations average out, not exactly
UP_MAX_ANGLE_DEG = 30.0         # mean specific force within 30 deg of +Z (slopes and mounting are < 15 deg)
MOVING_MPS = 3.0                # GNSS heading is used where the speed exceeds 3 m/s (noise / speed small)
MIN_YAW_RATE_STD_RADPS = 0.03   # the drive must turn (std of the gyro's 1-s yaw rates > 1.7 deg/s) for the yaw check
BASELINE_S = 1.0                # heading and speed from fixes >= 1 s apart (position noise over 0.1 s is large)
MIN_ALONG_ACC_STD_MPS2 = 0.2    # the speed must change (std of dv/dt > 0.2 m/s^2) for the forward check
MIN_CORRELATION = 0.5           # below this correlation an axis is not the one named
YAW_SLOPE_BAND = (0.7, 1.4)     # gyro / GNSS yaw rate: a wrong unit is a factor 57 away
SLOPE_MIN_CORRELATION = 0.9     # the slope is judged only when noise does not bias it (it shrinks by ~corr^2)
MAX_LAG_S = 1.0                 # lag search range of the gyro against the GNSS yaw rate
WHEEL_SPEED_RATIO_BAND = (0.8, 1.25)   # wheel / GNSS speed: tyre radius and slip are a few %; km/h is 3.6
MIN_INTERVALS = 20              # at least 20 intervals of usable GNSS for a check


@dataclass(frozen=True)
class Track:
    """GNSS track in a local ENU frame: times [GPS s], positions (n, 3) [m], optional
    velocities (n, 3) [m/s] (None: from position differences)."""

    t_gps_s: np.ndarray
    enu_m: np.ndarray
    vel_enu_mps: np.ndarray | None = None

    @classmethod
    def from_llh_deg(cls, t, lat_deg, lon_deg, h_m, vel_enu_mps=None) -> "Track":
        llh = np.column_stack([np.radians(lat_deg), np.radians(lon_deg), h_m])
        r_e = frames.llh_to_ecef(llh)
        return cls(np.asarray(t, float), frames.ecef_to_enu(r_e, llh[0]), vel_enu_mps)

    def velocity(self, baseline_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(times, ENU velocities): the file's, else differences of positions (every k-th
        fix, k spanning at least ``baseline_s``) at their mid-times."""
        if self.vel_enu_mps is not None:
            return self.t_gps_s, self.vel_enu_mps
        k = max(1, int(math.ceil(baseline_s / float(np.median(np.diff(self.t_gps_s))) - 1e-9)))
        t, p = self.t_gps_s[::k], self.enu_m[::k]
        return 0.5 * (t[1:] + t[:-1]), np.diff(p, axis=0) / np.diff(t)[:, None]


def interval_means(t: np.ndarray, x: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Mean of samples x(t) over each interval [edges[i], edges[i+1]] (trapezoidal integral)."""
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t))])
    F = np.interp(edges, t, cum)
    return np.diff(F) / np.diff(edges)


def _blocks_at_rest(t, acc_b, gyro_b):
    dt = float(np.median(np.diff(t)))
    n = max(2, int(round(REST_WINDOW_S / dt)))
    nb = t.size // n
    if nb == 0:
        return n, np.zeros(0, int), np.zeros((0, 3))
    a = acc_b[:nb * n].reshape(nb, n, 3)
    g = gyro_b[:nb * n].reshape(nb, n, 3)
    f = np.linalg.norm(a.mean(axis=1), axis=1)
    rest = (np.all(a.std(axis=1) < REST_ACC_REL_STD * f[:, None], axis=1)
            & np.all(g.std(axis=1) < REST_GYRO_STD_RADPS, axis=1)
            & (np.linalg.norm(g.mean(axis=1), axis=1) < REST_GYRO_MAX_RADPS))
    return n, np.nonzero(rest)[0], a.mean(axis=1)


def suggest_axes(R_b_s: np.ndarray, up_b: np.ndarray, forward_b: np.ndarray | None) -> str:
    """The axis code the data point to: the sensor axis nearest ``up_b`` is U, the one
    nearest ``forward_b`` (when known) F, the third completes a right-handed set. Vectors in
    b as the data were converted with ``R_b_s``; returns e.g. ``'BRU'``, or a phrase."""
    up_s = R_b_s.T @ up_b
    ku = int(np.argmax(np.abs(up_s)))
    letters = [""] * 3
    letters[ku] = "U" if up_s[ku] > 0 else "D"
    if forward_b is None:
        return f"one with sensor {'-' if up_s[ku] < 0 else '+'}{'xyz'[ku]} up"
    fw_s = R_b_s.T @ forward_b
    fw_s[ku] = 0.0
    kf = int(np.argmax(np.abs(fw_s)))
    letters[kf] = "F" if fw_s[kf] > 0 else "B"
    kr = 3 - ku - kf
    for c in "RL":
        letters[kr] = c
        if axes_mod.axes_problem("".join(letters)) is None:
            break
    return "".join(letters)


_CANONICAL_ACC = ("m/s^2", "g", "mg")
_CANONICAL_GYRO = ("rad/s", "deg/s")


def check_gravity(path, t, acc_b, gyro_b, acc_factor: float, axes_text: str, unit_key: str,
                  R_b_s: np.ndarray, track: "Track | None" = None) -> tuple[str, np.ndarray]:
    """Check 1: magnitude (unit) and direction (up axis) of the specific force at rest, or
    of the drive's mean without a rest. ``acc_factor`` is the SI factor applied (file unit
    -> m/s^2); ``unit_key`` / ``axes_text`` name the settings for the messages. Returns
    (result line, the unit vector of the specific force in b)."""
    _, rest, means = _blocks_at_rest(t, acc_b, gyro_b)
    if rest.size:
        f_vec, where, band = means[rest].mean(axis=0), f"{rest.size} 1-s block(s) at rest", GRAVITY_REST_BAND_MPS2
    else:
        f_vec, where, band = acc_b.mean(axis=0), "the whole drive (mean; no rest found)", GRAVITY_MEAN_BAND_MPS2
    g = float(np.linalg.norm(f_vec))
    if not band[0] <= g <= band[1]:
        raw = g / acc_factor
        fits = [u for u in _CANONICAL_ACC if band[0] <= raw * axes_mod.ACC_UNITS[u] <= band[1]]
        hint = f": the file's values fit {unit_key} = \"{fits[0]}\"" if fits else ""
        raise ImportInputError(path, None, f"gravity check: the specific force over {where} is {g:.6g} m/s^2 after "
                               f"the unit conversion ({raw:.6g} in the file's unit), expected {band[0]:g}-{band[1]:g} "
                               f"m/s^2{hint}")
    up = f_vec / g
    angle = math.degrees(math.acos(max(-1.0, min(1.0, float(up[2])))))
    if angle > UP_MAX_ANGLE_DEG:
        k = int(np.argmax(np.abs(up)))
        raise ImportInputError(path, None, f"gravity check: with axes = {axes_text} the specific force over {where} "
                               f"points {angle:.0f} deg away from b's +Z (up), along b's {'-' if up[k] < 0 else '+'}"
                               f"{'XYZ'[k]}: the up axis is wrong, the data fit axes = "
                               f"{_quoted(suggest_axes(R_b_s, up, forward_axis_b(t, acc_b, track, up)))}")
    return f"gravity: {g:.4f} m/s^2 over {where}, {angle:.1f} deg from +Z", up


def _track_yaw_rate(track: Track):
    """(interval edges, GNSS yaw rate counter-clockwise [rad/s], moving mask) between the
    track's velocity samples."""
    tv, v = track.velocity(BASELINE_S)
    speed = np.hypot(v[:, 0], v[:, 1])
    heading = np.arctan2(v[:, 0], v[:, 1])                    # clockwise from north
    dpsi = np.angle(np.exp(1j * np.diff(heading)))
    rate_ccw = -dpsi / np.diff(tv)
    moving = (speed[1:] > MOVING_MPS) & (speed[:-1] > MOVING_MPS)
    return tv, rate_ccw, moving


def _usable(edges, mask, t_imu):
    return mask & (edges[:-1] >= t_imu[0]) & (edges[1:] <= t_imu[-1])


def check_yaw_rate(path, t, gyro_b, track: Track, gyro_factor: float, axes_text: str, unit_key: str,
                   R_b_s: np.ndarray, acc_b: np.ndarray | None = None, sign_key: str = "[units] gyro_sign") -> str:
    """Check 2: gyro Z of b against the GNSS heading rate (sign of the up axis, gyro unit,
    lag). Skipped (a result line saying so) when the track hardly turns."""
    edges, rate, moving = _track_yaw_rate(track)
    use = _usable(edges, moving & np.isfinite(rate), t)
    means = np.column_stack([interval_means(t, gyro_b[:, j], edges) for j in range(3)])[use]
    if use.sum() < MIN_INTERVALS or np.max(np.std(means, axis=0)) < MIN_YAW_RATE_STD_RADPS:
        return (f"yaw rate: not checked (the drive turns too little while moving: {use.sum()} intervals of "
                f"{BASELINE_S:g} s, gyro std {np.max(np.std(means, axis=0)) if use.any() else 0:.3f} rad/s)")
    r = rate[use]
    corr = np.array([np.corrcoef(means[:, j], r)[0, 1] for j in range(3)])
    k = int(np.argmax(np.abs(corr)))
    if k != 2 or corr[2] < MIN_CORRELATION:
        head = (f"yaw-rate check: with axes = {axes_text} the gyro Z correlates {corr[2]:+.2f} with the GNSS heading "
                f"rate (counter-clockwise; {corr[k]:+.2f} on b's {'XYZ'[k]}) over {use.sum()} intervals: ")
        if k == 2:
            raise ImportInputError(path, None, head + "the gyro's z axis points down while gravity puts the "
                                   "accelerometer's +Z up: the gyro turns the other way (clockwise positive?); set "
                                   f"{sign_key} = -1")
        up_b = np.eye(3)[k] * np.sign(corr[k])
        raise ImportInputError(path, None, head + f"the yaw rate is on b's {'-' if corr[k] < 0 else '+'}{'XYZ'[k]}, "
                               f"not +Z: the data fit axes = "
                               f"{_quoted(suggest_axes(R_b_s, up_b, forward_axis_b(t, acc_b, track, up_b)))}")
    slope = float(np.dot(means[:, 2], r) / np.dot(r, r))
    if corr[2] >= SLOPE_MIN_CORRELATION and not YAW_SLOPE_BAND[0] <= slope <= YAW_SLOPE_BAND[1]:
        raw = slope / gyro_factor
        fits = [u for u in _CANONICAL_GYRO if YAW_SLOPE_BAND[0] <= raw * axes_mod.GYRO_UNITS[u] <= YAW_SLOPE_BAND[1]]
        hint = f": the file's values fit {unit_key} = \"{fits[0]}\"" if fits else ""
        raise ImportInputError(path, None, f"yaw-rate check: the gyro Z is {slope:.4g} x the GNSS heading rate "
                               f"(correlation {corr[2]:+.3f}), expected {YAW_SLOPE_BAND[0]:g}-{YAW_SLOPE_BAND[1]:g}{hint}")
    lag = _best_lag(t, gyro_b[:, 2], edges[:-1][use], edges[1:][use], r)
    return (f"yaw rate: gyro Z vs GNSS heading rate correlation {corr[2]:+.3f}, slope {slope:.3f}, "
            f"best lag {lag:+.2f} s (1-s intervals, and the GNSS course leads the yaw by the side slip: a rough "
            f"estimate; the loose batch smoother estimates the time offset), over {use.sum()} intervals")


def _best_lag(t, w, t0, t1, r) -> float:
    """The shift [s] to add to the IMU time (within +-`MAX_LAG_S`, 10-ms steps) that best
    aligns the gyro with the GNSS rate (least squares of the interval means)."""
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))])
    best, best_lag = np.inf, 0.0
    for lag in np.arange(-MAX_LAG_S, MAX_LAG_S + 1e-9, 0.01):
        a, b = t0 - lag, t1 - lag                   # IMU time of the GNSS interval when shifted by lag
        ok = (a >= t[0]) & (b <= t[-1])
        if ok.sum() < MIN_INTERVALS:
            continue
        m = (np.interp(b[ok], t, cum) - np.interp(a[ok], t, cum)) / (b[ok] - a[ok])
        e = float(np.mean((m - r[ok]) ** 2))
        if e < best:
            best, best_lag = e, float(lag)
    return best_lag


def check_forward(path, t, acc_b, track: Track, axes_text: str, R_b_s: np.ndarray, up_b: np.ndarray) -> str:
    """Check 3: accelerometer Y of b against the GNSS speed change (forward axis, sign)."""
    tv, v = track.velocity(BASELINE_S)
    speed = np.linalg.norm(v[:, :2], axis=1)
    dvdt = np.diff(speed) / np.diff(tv)
    moving = (speed[1:] > MOVING_MPS) & (speed[:-1] > MOVING_MPS)
    use = _usable(tv, moving & np.isfinite(dvdt), t)
    if use.sum() < MIN_INTERVALS or np.std(dvdt[use]) < MIN_ALONG_ACC_STD_MPS2:
        return (f"forward axis: not checked (the GNSS speed changes too little while moving: {use.sum()} intervals "
                f"of {BASELINE_S:g} s)")
    means = np.column_stack([interval_means(t, acc_b[:, j], tv) for j in range(3)])[use]
    a = dvdt[use]
    corr = np.array([np.corrcoef(means[:, j], a)[0, 1] for j in (0, 1)])
    k = int(np.argmax(np.abs(corr)))
    if k != 1 or corr[1] < MIN_CORRELATION:
        fw_b = np.eye(3)[k] * np.sign(corr[k])
        what = "the y axis points backwards" if k == 1 else f"the forward axis is b's {'-' if corr[k] < 0 else '+'}X"
        raise ImportInputError(path, None, f"forward-axis check: with axes = {axes_text} the accelerometer Y "
                               f"correlates {corr[1]:+.2f} with the GNSS speed change ({corr[k]:+.2f} on b's "
                               f"{'XY'[k]}) over {use.sum()} intervals: {what}, the data fit axes = "
                               f"{_quoted(suggest_axes(R_b_s, up_b, fw_b))}")
    return f"forward axis: accelerometer Y vs GNSS speed change correlation {corr[1]:+.3f} over {use.sum()} intervals"


def _quoted(code: str) -> str:
    return f"\"{code}\"" if len(code) == 3 else code


def forward_axis_b(t, acc_b, track: "Track | None", up_b: np.ndarray) -> np.ndarray | None:
    """The b direction (a signed axis, not the one nearest ``up_b``) whose accelerometer
    correlates best with the GNSS speed change, or None without a usable track."""
    if track is None or acc_b is None:
        return None
    tv, v = track.velocity(BASELINE_S)
    speed = np.linalg.norm(v[:, :2], axis=1)
    dvdt = np.diff(speed) / np.diff(tv)
    use = _usable(tv, (speed[1:] > MOVING_MPS) & (speed[:-1] > MOVING_MPS), t)
    if use.sum() < MIN_INTERVALS or np.std(dvdt[use]) < MIN_ALONG_ACC_STD_MPS2:
        return None
    means = np.column_stack([interval_means(t, acc_b[:, j], tv) for j in range(3)])[use]
    corr = np.array([np.corrcoef(means[:, j], dvdt[use])[0, 1] for j in range(3)])
    corr[int(np.argmax(np.abs(up_b)))] = 0.0
    k = int(np.argmax(np.abs(corr)))
    return np.eye(3)[k] * np.sign(corr[k]) if abs(corr[k]) >= MIN_CORRELATION else None


def check_wheel_speed(path, t_w, speed_mps: np.ndarray, track: Track) -> str:
    """Check 4: the median wheel speed against the GNSS speed while moving (units)."""
    tv, v = track.velocity()
    gnss = np.linalg.norm(v[:, :2], axis=1)
    inside = (tv >= t_w[0]) & (tv <= t_w[-1]) & (gnss > MOVING_MPS)
    if inside.sum() < MIN_INTERVALS:
        return "wheel speeds: not checked (too little GNSS while moving)"
    w = np.interp(tv[inside], t_w, np.median(speed_mps, axis=1))
    ratio = float(np.median(w / gnss[inside]))
    lo, hi = WHEEL_SPEED_RATIO_BAND
    if not lo <= ratio <= hi:
        hint = " (km/h for m/s is 3.6)" if 3.0 < ratio < 4.3 else ""
        raise ImportInputError(path, None, f"wheel-speed check: the median wheel speed is {ratio:.4g} x the GNSS "
                               f"speed while moving, expected {lo:g}-{hi:g}: not m/s?{hint}")
    return f"wheel speeds: {ratio:.4f} x the GNSS speed while moving (median over {inside.sum()} fixes)"
