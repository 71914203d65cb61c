"""Plausibility of a drive against its own GNSS observations, before estimating.

`vehnav.api.solve` calls `check_gnss` after `vehnav.io.plausibility` (the stream checks at
load) and before the estimator. Each problem is a one-line error naming the file (or the
drive.toml key and line) and the number that triggered it, or a `logging` warning where the
data may still be right. The checks use only code and Doppler (no ambiguities, no
estimator), in a few seconds on a 20-min drive:

1. **Base position** (`check_base`): single-point positions (SPP, `vehnav.gnss.spp`) of the
   base's own observations, at most `MAX_BASE_EPOCHS` spread over the file.
   - The base must not move: the spread of its SPP positions (the largest distance of a
     `_SEGMENTS`-segment median from the overall median) above `BASE_MOVING_M` is an error;
     when the rover's positions stay within it, the message says the files look swapped.
   - ``[gnss] base_ecef_m`` within `BASE_ERROR_M` (100 m) of the median SPP position (an
     error naming the distance; `BASE_WARN_M` (30 m) a warning): SPP without atmosphere
     models is good to metres, a base position wrong by more moves every rover position
     by as much.
2. **The rover's motion** from Doppler (`rover_velocity`): per epoch the least-squares
   receiver velocity and clock drift from the L1 Doppler range rates (at least 5 satellites
   above 10 deg), in local east-north-up; speed, azimuth rate (clockwise from north, central
   differences over two epochs, only where the speed exceeds `MOVING_MPS`) and along-track
   acceleration.
3. **Time offset** of imu.csv (the gyro's Z rate against the GNSS azimuth rate) and of
   wheels.csv (the rear wheels' mean against the GNSS speed), each the lag in
   +-`MAX_LAG_S` (0.05-s steps) that minimizes the misfit after a fitted scale; a lag of
   `LAG_ERROR_S` (1 s) or more is an error with the number, the misfit there and at 0,
   and what to add to ``t_gps_s`` (18 s: "UTC instead of GPS time?"), from `LAG_WARN_S`
   (0.3 s) a warning with the same numbers. vehnav refuses such
   a drive rather than shift the streams itself: the size of a lag is found, its cause
   (one logger's clock, a time system, a wrong file) is the user's to fix.
   Needs `MIN_TURN_EPOCHS` epochs of turning (`TURN_RADPS`) or `MIN_MOVING_EPOCHS` epochs
   of motion; otherwise skipped (logged at info level).
4. **Gyro and accelerometer against the GNSS motion** (at the stamped time): the gyro's Z
   rate against minus the GNSS azimuth rate must have a fitted scale in `SCALE_BAND`
   (0.7-1.4): -1 is a sign (axis) error, 57 deg/s, ~0 an axis mix-up; the forward
   accelerometer (Y) against the along-track GNSS acceleration likewise (with an
   intercept for the road grade).
5. **Wheel speeds against the GNSS speed** (epochs faster than `MOVING_MPS`): every wheel
   reading below `WHEEL_DEAD_REL` (5 %) of the GNSS speed is an error ("all wheels read 0
   while moving"); the rear wheels' mean / GNSS speed outside `SCALE_BAND` is an error
   naming the ratio (3.6: km/h); one wheel alone below 5 % is a warning (dead sensor;
   a dead rear wheel disagrees with its front wheel and `vehnav.io.wheel_screen` replaces it;
   a dead front wheel is read only by ``nhc+wheels`` with ``wheels = "front"`` or ``"all"``).

Lever arms beyond a road vehicle's size are refused when drive.toml is read
(`vehnav.config`); a lever arm wrong by a plausible amount is not detected here.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vehnav import frames
from vehnav.io.csvtable import DriveFormatError

log = logging.getLogger(__name__)

MAX_BASE_EPOCHS = 200        # SPP on at most 200 base epochs: the median is good to a metre
_SEGMENTS = 8                # the base's motion: medians of 8 consecutive segments
BASE_MOVING_M = 50.0         # SPP noise (no atmosphere) is metres; a segment median 50 m off is motion
BASE_ERROR_M = 100.0         # base_ecef_m this far from its own code solution: an error
BASE_WARN_M = 30.0           # ... and a warning from here (SPP's vertical error reaches ~10-20 m)
MOVING_MPS = 3.0             # GNSS speed above which the course, turns and wheel ratios are used
TURN_RADPS = 0.05            # |azimuth rate| above 3 deg/s: a turn
MIN_TURN_EPOCHS = 8          # turning epochs needed to compare the gyro with the GNSS
MIN_MOVING_EPOCHS = 15       # moving epochs needed to compare the wheels with the GNSS
MAX_LAG_S = 30.0             # time offsets searched: +-30 s (covers the 18 leap seconds)
LAG_STEP_S = 0.05
LAG_WARN_S = 0.3             # a stream this late or early moves positions by speed x lag: a warning
LAG_ERROR_S = 1.0            # ... refused from 1 s (clean simulated drives: |lag| <= 0.1 s)
SCALE_BAND = (0.7, 1.4)      # sensor / GNSS slope accepted (cornering, slip, tyre scale, mounting)
WHEEL_DEAD_REL = 0.05        # a wheel below 5 % of the GNSS speed while moving reads nothing
MIN_DOPPLER_SATS = 5         # one redundant satellite in the Doppler velocity


@dataclass(frozen=True)
class GnssMotion:
    """The rover's motion from Doppler at its epochs (NaN where unknown)."""

    t_gps_s: np.ndarray          # (n,)
    r_e: np.ndarray              # (n, 3) SPP positions [m]
    v_enu_mps: np.ndarray        # (n, 3)
    speed_mps: np.ndarray        # (n,) horizontal
    azimuth_rate_radps: np.ndarray   # (n,) clockwise from north, NaN below MOVING_MPS
    accel_mps2: np.ndarray       # (n,) along-track (horizontal speed rate)


def _fail(path, msg: str):
    return DriveFormatError(path, None, msg)


# --- SPP and Doppler ------------------------------------------------------------------------------
def _subsample(obs, max_epochs: int):
    """``obs`` with at most ``max_epochs`` epochs evenly spread."""
    n = obs.n_epochs
    if n <= max_epochs:
        return obs
    rows = np.unique(np.linspace(0, n - 1, max_epochs).round().astype(int))
    return dataclasses.replace(obs, t_gps_s=obs.t_gps_s[rows], obs={k: v[rows] for k, v in obs.obs.items()},
                               lli1=obs.lli1[rows], lli2=obs.lli2[rows])


def _spread_m(r_e: np.ndarray) -> tuple[float, np.ndarray]:
    """(largest distance of a segment median from the overall median, the overall median)."""
    r = r_e[np.all(np.isfinite(r_e), axis=1)]
    if r.shape[0] < _SEGMENTS:
        return 0.0, (np.median(r, axis=0) if r.size else np.full(3, np.nan))
    med = np.median(r, axis=0)
    seg = np.array([np.median(s, axis=0) for s in np.array_split(r, _SEGMENTS)])
    return float(np.max(np.linalg.norm(seg - med, axis=1))), med


def rover_velocity(rover, eph, r_rx_e: np.ndarray) -> np.ndarray:
    """(n, 3) ECEF receiver velocity [m/s] per epoch from L1 Doppler (NaN where fewer than
    `MIN_DOPPLER_SATS` satellites above 10 deg); ``r_rx_e`` (n, 3): SPP positions.
    Range rate ``-lambda D = u . (v_sat - v_rx) + c ddt_r - c ddt_sat``."""
    from vehnav.gnss.ephemeris import transmit_time_and_position
    from vehnav.gnss.spp import elevation_rad
    from vehnav.models.signals import LAMBDA_L1_M

    n, s = rover.n_epochs, rover.sats.size
    p = np.where(np.isfinite(rover.c1_m), rover.c1_m, rover.p1_m)
    d = rover.d1_hz
    sat = np.broadcast_to(rover.sats.astype(str), (n, s))
    t = np.broadcast_to(rover.t_gps_s[:, None], (n, s))
    ok = np.isfinite(p) & np.isfinite(d) & np.all(np.isfinite(r_rx_e), axis=1)[:, None]
    ok[ok] = eph.available(sat[ok], t[ok])
    out = np.full((n, 3), np.nan)
    if not ok.any():
        return out
    r_rx = np.broadcast_to(r_rx_e[:, None, :], (n, s, 3))
    sol = transmit_time_and_position(eph, sat[ok], t[ok], r_rx[ok], pseudorange_m=p[ok])
    los = np.zeros((n, s, 3))
    u = sol.r_sat_e_rx - r_rx[ok]
    los[ok] = u / np.linalg.norm(u, axis=1, keepdims=True)
    vs = np.zeros((n, s, 3))
    vs[ok] = sol.v_sat_e_rx
    y = np.zeros((n, s))
    y[ok] = -LAMBDA_L1_M * d[ok] - np.sum(los[ok] * vs[ok], axis=1) + frames.C_MPS * sol.state.clock_drift_sps
    el = np.full((n, s), -1.0)
    el[ok] = elevation_rad(sol.r_sat_e_rx, r_rx[ok])
    w = (ok & (el > math.radians(10.0))).astype(float)
    H = np.concatenate([-los, np.ones((n, s, 1))], axis=2)
    good = w.sum(axis=1) >= MIN_DOPPLER_SATS
    Hw = H[good] * w[good, :, None]
    N = np.matmul(H[good].transpose(0, 2, 1), Hw)
    b = np.matmul(Hw.transpose(0, 2, 1), y[good][..., None])[..., 0]
    out[good] = np.linalg.solve(N, b[..., None])[:, :3, 0]
    return out


def gnss_motion(rover, eph) -> GnssMotion:
    """`GnssMotion` of a rover file (SPP positions, then Doppler velocities)."""
    from vehnav.gnss.dd import rover_positions_spp

    r = rover_positions_spp(rover, eph)
    v_e = rover_velocity(rover, eph, r)
    ok = np.all(np.isfinite(r), axis=1)
    r_ref = np.median(r[ok], axis=0) if ok.any() else np.asarray(frames.llh_to_ecef(np.zeros(3)), float)
    llh = frames.ecef_to_llh(np.where(ok[:, None], r, r_ref))
    R_e_n = frames.R_e_n(llh[:, 0], llh[:, 1])
    v_n = np.einsum("nji,nj->ni", R_e_n, v_e)
    t = np.asarray(rover.t_gps_s, float)
    speed = np.hypot(v_n[:, 0], v_n[:, 1])
    az = np.unwrap(np.where(np.isfinite(speed), np.arctan2(v_n[:, 0], v_n[:, 1]), 0.0))
    rate = np.full(t.size, np.nan)
    acc = np.full(t.size, np.nan)
    if t.size >= 3:
        dt = t[2:] - t[:-2]
        rate[1:-1] = (az[2:] - az[:-2]) / dt
        acc[1:-1] = (speed[2:] - speed[:-2]) / dt
        slow = ~(np.minimum(speed[2:], speed[:-2]) > MOVING_MPS) | (dt > 2.5 * np.median(dt))
        rate[1:-1][slow] = np.nan
        acc[1:-1][dt > 2.5 * np.median(dt)] = np.nan
    return GnssMotion(t, r, v_n, speed, rate, acc)


# --- sensor signals at the GNSS epochs ------------------------------------------------------------
def window_mean(t_s: np.ndarray, x: np.ndarray, t_query: np.ndarray, half_s: float) -> np.ndarray:
    """Mean of interval-average samples ``x`` (stamped at the end of their interval) over
    ``(t - half_s, t + half_s]`` at each ``t_query`` (any shape); NaN outside the stream."""
    dt = np.diff(t_s, prepend=t_s[0] - (t_s[1] - t_s[0] if t_s.size > 1 else 0.0))
    t_start = t_s[0] - dt[0]
    C = np.r_[0.0, np.cumsum(x * dt)]
    tc = np.r_[t_start, t_s]
    a, b = t_query - half_s, t_query + half_s
    out = (np.interp(b, tc, C) - np.interp(a, tc, C)) / (2.0 * half_s)
    return np.where((a >= t_start) & (b <= t_s[-1]), out, np.nan)


@dataclass(frozen=True)
class LagFit:
    lag_s: float         # the sensor's time at the GNSS event minus the GNSS time
    scale: float         # sensor = scale x GNSS at that lag
    misfit: float        # 1 - correlation^2 at that lag
    misfit_at_0: float
    scale_at_0: float
    n: int               # epochs compared


def fit_lag(t_s, x, t_g, y_g, half_s: float, max_lag_s: float = MAX_LAG_S) -> LagFit | None:
    """The lag in +-``max_lag_s`` that best matches the sensor's window means with ``y_g``
    (NaN: unused) after a fitted positive scale; None with fewer than 10 epochs to compare."""
    span = float(t_s[-1] - t_s[0])
    max_lag_s = min(max_lag_s, span / 4.0)
    lags = np.arange(-max_lag_s, max_lag_s + 1e-9, LAG_STEP_S)
    lags = np.r_[lags[np.abs(lags) > 1e-9], 0.0]
    use = np.isfinite(y_g)
    tg, yg = t_g[use], y_g[use]
    ys = window_mean(t_s, x, tg[None, :] + lags[:, None], half_s)        # (lags, epochs)
    ok = np.isfinite(ys)
    n = ok.sum(axis=1)
    yg2 = np.where(ok, yg[None, :], 0.0)
    ys0 = np.where(ok, ys, 0.0)
    sgy, sgg, syy = (yg2 * ys0).sum(1), (yg2 ** 2).sum(1), (ys0 ** 2).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        misfit = 1.0 - sgy ** 2 / (sgg * syy)
        scale = sgy / sgg
    need = max(10, int(0.5 * n[-1]))
    misfit = np.where((n >= need) & np.isfinite(misfit), misfit, np.inf)
    if n[-1] < 10 or not np.isfinite(misfit[-1]):
        return None
    # the lag is the best match with a positive scale: a sign error is the scale check's, and
    # a left turn must not match a right turn elsewhere in the drive
    i = int(np.argmin(np.where(scale > 0, misfit, np.inf)))
    if not np.isfinite(misfit[i]) or scale[i] <= 0:
        i = lags.size - 1
    lag = float(lags[i])
    grid = lags[:-1]                                  # ascending, without the appended 0
    j = int(np.searchsorted(grid, lag)) if lag != 0.0 else None
    if j is not None and 0 < j < grid.size - 1 and np.all(np.isfinite(misfit[j - 1:j + 2])):
        a, b, c = misfit[j - 1], misfit[j], misfit[j + 1]     # the parabola's vertex: sub-step lag
        den = a - 2.0 * b + c
        if den > 0:
            lag += 0.5 * LAG_STEP_S * (a - c) / den
    return LagFit(lag, float(scale[i]), float(misfit[i]), float(misfit[-1]), float(scale[-1]), int(n[-1]))


def _lag_problem(path: Path, what: str, fit: LagFit) -> DriveFormatError | None:
    """The error for a lag from `LAG_ERROR_S`; a lag from `LAG_WARN_S` is logged as a warning.
    A stream that matches as stamped with a negative scale is left to the scale check."""
    if fit.scale_at_0 < 0 and fit.misfit_at_0 < 0.5:
        return None
    if abs(fit.lag_s) < LAG_WARN_S or not (fit.misfit < 0.5 * fit.misfit_at_0 and fit.misfit < 0.5):
        return None
    shift = -fit.lag_s
    hint = " (18 s: stamped in UTC instead of GPS time?)" if abs(abs(shift) - 18.0) < 0.5 else ""
    err = _fail(path, f"{what} matches the GNSS (Doppler) motion best {abs(fit.lag_s):.2f} s "
                       f"{'later' if fit.lag_s > 0 else 'earlier'} than stamped (misfit {fit.misfit:.3f} there, "
                       f"{fit.misfit_at_0:.3f} as stamped, {fit.n} epochs): the stream is {abs(shift):.2f} s "
                       f"{'early' if shift > 0 else 'late'} against the RINEX; add {shift:+.2f} s to its t_gps_s"
                       f"{hint}")
    if abs(fit.lag_s) < LAG_ERROR_S:
        log.warning("%s (a warning below %g s)", err, LAG_ERROR_S)
        return None
    return err


def _scale_problem(path: Path, what: str, scale: float, hint: str) -> DriveFormatError | None:
    lo, hi = SCALE_BAND
    if lo <= scale <= hi:
        return None
    if scale < 0:
        why = "the wrong sign (an axis pointing the other way?)"
    elif abs(math.log(scale / math.degrees(1.0))) < 0.15:
        why = "about 57.3: degrees instead of radians?"
    elif abs(math.log(scale / 3.6)) < 0.1:
        why = "about 3.6: km/h instead of m/s?"
    elif scale < 0.2:
        why = hint
    else:
        why = "a wrong unit or scale"
    return _fail(path, f"{what} is {scale:.4g} times the GNSS (Doppler) motion, expected "
                       f"{lo:g}-{hi:g}: {why}")


def check_imu_motion(path: Path, imu, motion: GnssMotion) -> None:
    """Checks 3-4 for imu.csv: time offset and scale of the gyro's Z rate, scale of the forward accelerometer."""
    turning = np.abs(motion.azimuth_rate_radps) > TURN_RADPS
    if np.count_nonzero(turning) < MIN_TURN_EPOCHS:
        log.info("%s: %d turning epochs (< %d): gyro not compared with the GNSS", path,
                 int(np.count_nonzero(turning)), MIN_TURN_EPOCHS)
    else:
        fit = fit_lag(imu.t_gps_s, imu.gyro_radps[:, 2], motion.t_gps_s, -motion.azimuth_rate_radps, 1.0)
        if fit is not None:
            err = _lag_problem(path, "the gyro's Z rate (gyro_z_radps)", fit) or _scale_problem(
                path, "gyro_z_radps while turning", fit.scale_at_0,
                "the Z gyro hardly sees the turns: are the axes in the b frame (X right, Y forward, Z up)?")
            if err:
                raise err
    moving = motion.speed_mps > MOVING_MPS
    a_g = np.where(moving, motion.accel_mps2, np.nan)
    ok = np.isfinite(a_g)
    if np.count_nonzero(ok) < MIN_MOVING_EPOCHS or np.nanstd(a_g) < 0.3:
        return
    f_y = window_mean(imu.t_gps_s, imu.acc_mps2[:, 1], motion.t_gps_s[ok], 1.0)
    good = np.isfinite(f_y)
    if np.count_nonzero(good) < MIN_MOVING_EPOCHS:
        return
    A = np.c_[a_g[ok][good], np.ones(np.count_nonzero(good))]
    k = float(np.linalg.lstsq(A, f_y[good], rcond=None)[0][0])
    err = _scale_problem(path, "acc_y_mps2 (forward) against the along-track acceleration", k,
                         "the forward accelerometer hardly sees the accelerations: are the axes in the b frame?")
    if err:
        raise err


def check_wheel_motion(path: Path, wheels, motion: GnssMotion, columns) -> None:
    """Checks 3 and 5 for wheels.csv: time offset of the rear wheels, dead wheels, their scale."""
    moving = motion.speed_mps > MOVING_MPS
    if np.count_nonzero(moving) < MIN_MOVING_EPOCHS:
        log.info("%s: %d moving epochs (< %d): wheels not compared with the GNSS", path,
                 int(np.count_nonzero(moving)), MIN_MOVING_EPOCHS)
        return
    t_m, s_m = motion.t_gps_s[moving], motion.speed_mps[moving]
    per_wheel = np.stack([window_mean(wheels.t_gps_s, wheels.speed_mps[:, j], t_m, 0.25)
                          for j in range(wheels.speed_mps.shape[1])], axis=1)
    ok = np.all(np.isfinite(per_wheel), axis=1)
    if np.count_nonzero(ok) < MIN_MOVING_EPOCHS:
        return
    ratio = np.median(per_wheel[ok] / s_m[ok, None], axis=0)
    dead = ratio < WHEEL_DEAD_REL
    names = [columns[j + 1] for j in range(ratio.size)]
    if dead.all():
        raise _fail(path, f"every wheel reads below {100 * WHEEL_DEAD_REL:.0f} % of the GNSS speed while the "
                          f"GNSS (Doppler) moves at {np.median(s_m):.1f} m/s (median of {int(ok.sum())} moving epochs; "
                          f"wheel / GNSS speed {', '.join(f'{r:.3f}' for r in ratio)}): wheel speeds missing or zero")
    for j in np.flatnonzero(dead):
        log.warning("%s: %s reads %.1f %% of the GNSS speed while moving (median of %d epochs at %.1f m/s): a dead "
                    "wheel-speed sensor? (a rear one is replaced by the wheel screen; a front one is read only by "
                    "nhc+wheels with wheels = front or all)", path, names[j], 100 * ratio[j],
                    int(ok.sum()), float(np.median(s_m)))
    rear = [j for j in (2, 3) if j < ratio.size and not dead[j]]
    if not rear:
        raise _fail(path, f"both rear wheels (the paper's WSS model) read below {100 * WHEEL_DEAD_REL:.0f} % of the "
                          f"GNSS speed while moving ({', '.join(f'{names[j]} {ratio[j]:.3f}' for j in (2, 3))})")
    v_rear = np.mean(wheels.speed_mps[:, rear], axis=1)
    fit = fit_lag(wheels.t_gps_s, v_rear, motion.t_gps_s, np.where(moving, motion.speed_mps, np.nan), 0.25)
    if fit is not None:
        err = _lag_problem(path, "the rear wheel speeds", fit)
        if err:
            raise err
    err = _scale_problem(path, "the rear wheels' mean speed", float(np.median(ratio[rear])),
                         "the wheels read far less than the GNSS speed: a unit (mm/s, pulses)?")
    if err:
        raise err


# --- the base ----------------------------------------------------------------------------------------
def check_base(drive, base, rover_r_e: np.ndarray, eph) -> None:
    """Check 1: the base does not move (else: swapped files?) and sits where drive.toml says."""
    from vehnav.gnss.dd import rover_positions_spp

    sub = _subsample(base, MAX_BASE_EPOCHS)
    r_b = rover_positions_spp(sub, eph)
    n_ok = int(np.count_nonzero(np.all(np.isfinite(r_b), axis=1)))
    if n_ok < 3:
        log.info("%s: %d base epochs with an SPP position: base position not checked", drive.base_obs, n_ok)
        return
    spread_b, med_b = _spread_m(r_b)
    spread_r, _ = _spread_m(rover_r_e)
    if spread_b > BASE_MOVING_M:
        swapped = spread_r < BASE_MOVING_M
        raise _fail(drive.base_obs, f"the base moves: the code (SPP) positions of its observations wander "
                                    f"{spread_b:.0f} m from their median (more than {BASE_MOVING_M:g} m), while the "
                                    f"rover's ({drive.rover_obs}) wander {spread_r:.0f} m"
                                    + (": rover and base files swapped?" if swapped else ": a base must be static"))
    g = drive.config.gnss
    if g is None or g.base_ecef_m is None:
        return
    d = float(np.linalg.norm(np.asarray(g.base_ecef_m, float) - med_b))
    if d > BASE_WARN_M:
        llh = frames.ecef_to_llh(med_b)
        msg = (f"key 'base_ecef_m' is {d:.1f} m from the code (SPP) solution of {Path(drive.base_obs).name}'s own "
               f"observations (median of {n_ok} epochs: {med_b[0]:.1f}, {med_b[1]:.1f}, {med_b[2]:.1f} m, lat "
               f"{math.degrees(llh[0]):.6f} lon {math.degrees(llh[1]):.6f} deg); SPP is good to metres")
        if d > BASE_ERROR_M:
            raise _config_error(drive, f"{msg}: a wrong base position moves every rover position by as much")
        log.warning("%s", str(_config_error(drive, msg + " (a warning from %g m, an error from %g m)"
                                            % (BASE_WARN_M, BASE_ERROR_M))))


def _config_error(drive, msg: str):
    from vehnav.toml_errors import TomlContext

    src = drive.config.source or "drive.toml"
    try:
        text = Path(src).read_text(encoding="utf-8")
    except (OSError, ValueError):
        text = ""
    return TomlContext(src, text).fail("gnss", "base_ecef_m", msg)


def check_gnss(drive) -> None:
    """Every check above on a drive with rover and base RINEX and a navigation file (else nothing)."""
    if drive.rover_obs is None or drive.base_obs is None or drive.nav is None:
        return
    from vehnav.gnss.ephemeris import load_nav
    from vehnav.io.drive_dir import WHEEL_COLUMNS
    from vehnav.io.rinex import read_obs

    rover, base, eph = read_obs(drive.rover_obs), read_obs(drive.base_obs), load_nav(drive.nav)
    motion = gnss_motion(rover, eph)
    if not np.isfinite(motion.speed_mps).any():
        log.info("%s: no epoch with an SPP position and a Doppler velocity: GNSS checks skipped", drive.rover_obs)
        return
    check_base(drive, base, motion.r_e, eph)
    files = drive.config.files
    root = Path(drive.root) if drive.root is not None else Path(".")
    if drive.imu is not None:
        check_imu_motion(root / files.imu, drive.imu, motion)
    if drive.wheels is not None:
        check_wheel_motion(root / files.wheels, drive.wheels, motion, WHEEL_COLUMNS)
