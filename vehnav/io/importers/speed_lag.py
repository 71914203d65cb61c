"""The lag of a vehicle speed (CAN wheel speeds) against the GNSS fixes of the same drive.

CAN wheel speeds reach a logger late: the ABS unit averages its tooth counts over a window
and sends them on a bus cycle, so a sample stamped ``t`` holds the speed of about
``t - lag`` (tens of ms up to ~0.15 s). The estimators take every wheel sample as the mean
over the interval ending at its stamp, on the fixes' clock (the solution's). A lag that
is not removed turns every acceleration ``a`` into a speed error ``a * lag`` -- 0.06 m/s
at 0.6 m/s^2 and 0.1 s -- which the wheel-speed constraint integrates into along-track
drift in a GNSS outage, and which biases the estimated WSS scale where the drive
accelerates. `fit_speed_lag` measures it from the fixes so that the importer can write
``[wheels] time_offset_s = -lag`` (`vehnav.config.WheelSpec`).

The fit uses the fixes' positions alone (not a receiver's Doppler speed, whose own time
convention is another unknown, nor a reference): the horizontal speed from consecutive
fixes, ``|r_k+1 - r_k| / dt``, the mean speed over ``[t_k, t_k+1]``, against ``s`` times
the mean of the vehicle speed over the same interval shifted by ``lag`` (from the speed's
trapezoidal integral: the mean over the ~9 wheel samples of a 0.1-s interval, not one
interpolated noisy sample), with a free scale ``s`` (tyre radius). ``lag`` minimizes the mean squared residual on a 5-ms
grid, refined by a parabola through the three best points; fixes where the vehicle is
slower than `MOVING_MPS` are left out. The lag is determined by the accelerations: a
drive at constant speed leaves it undetermined, hence "not measured" below
`MIN_SPEED_SPREAD_MPS`. What else follows the acceleration is absorbed in the lag: tyre
slip proportional to it reads as a lag of ``-k v`` (a simulated drive with slip and 20-Hz
interval-averaged wheels fits -5 ms with the wheels on time, tests/e2e/test_wheel_lag.py). ``sigma_s`` is the least-squares formal sigma (white residuals
assumed; the spread of the lag over parts of a drive is the better guide, see
docs/importers.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vehnav import frames

MOVING_MPS = 3.0            # fixes' speed above which a pair of fixes is used
MIN_PAIRS = 50              # ... at least this many pairs
MIN_SPEED_SPREAD_MPS = 0.5  # the speed's standard deviation over those pairs: below it, not measured
GRID_STEP_S = 0.005
SEARCH_S = 1.0              # lags searched: [-SEARCH_S, +SEARCH_S]
CURV_S = 0.05               # the cost's curvature from a parabola over +-CURV_S about its minimum


@dataclass(frozen=True)
class SpeedLagFit:
    """``lag_s``: the speed at its stamp ``t + lag_s`` is the fixes' speed at ``t`` (a
    positive lag: the speed arrives late; None: not measured, ``why`` says why);
    ``sigma_s`` its formal sigma; ``scale`` the fixes' speed per unit of the speed; RMS of
    the speed residual at lag 0 and at ``lag_s`` [m/s]; pairs of fixes used."""

    lag_s: float | None
    sigma_s: float
    scale: float
    rms_before_mps: float
    rms_after_mps: float
    n_pairs: int
    why: str = ""


def fix_speeds(t_fix, r_fix_e) -> tuple[np.ndarray, np.ndarray]:
    """``(t_mid, speed)``: the horizontal speed [m/s] between consecutive fixes (ECEF
    positions ``r_fix_e`` [m] at stamps ``t_fix`` [s]), stamped at their midpoints."""
    t_fix, r_fix_e = np.asarray(t_fix, float), np.asarray(r_fix_e, float)
    llh = frames.ecef_to_llh(r_fix_e[0])
    R_e_n = frames.R_e_n(llh[0], llh[1])
    d_n = np.diff(r_fix_e, axis=0) @ R_e_n          # rows: (R_e_n^T d)^T, ENU
    dt = np.diff(t_fix)
    return 0.5 * (t_fix[1:] + t_fix[:-1]), np.hypot(d_n[:, 0], d_n[:, 1]) / dt


def _mean_speeds(t_a, t_b, t_v, dist_v, lag):
    """The speed's mean over each ``[t_a + lag, t_b + lag]`` from its integral ``dist_v``."""
    return (np.interp(t_b + lag, t_v, dist_v) - np.interp(t_a + lag, t_v, dist_v)) / (t_b - t_a)


def _cost(t_a, t_b, y, t_v, dist_v, lag):
    w = _mean_speeds(t_a, t_b, t_v, dist_v, lag)
    s = float(np.dot(w, y) / np.dot(w, w))
    r = y - s * w
    return float(np.mean(r * r)), s


def fit_speed_lag(t_speed, speed_mps, t_fix, r_fix_e) -> SpeedLagFit:
    """The lag of a vehicle speed against the fixes (module docstring).

    ``t_speed`` (m,), ``speed_mps`` (m,): the speed's stamps [s] (increasing, on the
    fixes' time base) and values [m/s], e.g. the mean of the four wheels; ``t_fix`` (n,),
    ``r_fix_e`` (n, 3): fix stamps [s] and ECEF positions [m]. Only pairs of fixes whose
    shifted stamps stay inside the speed's span for every searched lag are used.
    """
    t_v, v = np.asarray(t_speed, float), np.asarray(speed_mps, float)
    dist_v = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t_v))])
    t_fix = np.asarray(t_fix, float)
    t, y = fix_speeds(t_fix, r_fix_e)
    t_a, t_b = t_fix[:-1], t_fix[1:]
    use = (y > MOVING_MPS) & (t_a - SEARCH_S >= t_v[0]) & (t_b + SEARCH_S <= t_v[-1]) & np.isfinite(y)
    t, t_a, t_b, y = t[use], t_a[use], t_b[use], y[use]
    if t.size < MIN_PAIRS:
        return SpeedLagFit(None, float("nan"), float("nan"), float("nan"), float("nan"), int(t.size),
                           f"{t.size} pairs of fixes faster than {MOVING_MPS:g} m/s inside the speed's span "
                           f"(at least {MIN_PAIRS} needed)")
    c0, _ = _cost(t_a, t_b, y, t_v, dist_v, 0.0)
    spread = float(np.std(y))
    if spread < MIN_SPEED_SPREAD_MPS:
        return SpeedLagFit(None, float("nan"), float("nan"), float(np.sqrt(c0)), float(np.sqrt(c0)), int(t.size),
                           f"the speed varies by {spread:.2f} m/s (standard deviation; at least "
                           f"{MIN_SPEED_SPREAD_MPS:g} needed: a lag is seen in accelerations)")
    lags = np.arange(-SEARCH_S, SEARCH_S + 0.5 * GRID_STEP_S, GRID_STEP_S)
    costs = np.array([_cost(t_a, t_b, y, t_v, dist_v, d)[0] for d in lags])
    k = int(np.argmin(costs))
    lag = float(lags[k])
    if 0 < k < lags.size - 1:                      # parabola through the three best points
        c_m, c_0, c_p = costs[k - 1:k + 2]
        den = c_m - 2.0 * c_0 + c_p
        if den > 0:
            lag += 0.5 * GRID_STEP_S * (c_m - c_p) / den
    c, s = _cost(t_a, t_b, y, t_v, dist_v, lag)
    # formal sigma: mean cost ~ c + (d - lag)^2 sum(s v')^2 / n near the minimum, so
    # sigma^2 = c / sum(s v')^2 = 2 c / (n c''); c'' from a parabola over +-CURV_S (a
    # derivative of the sampled speed itself would be its quantization noise)
    near = np.abs(lags - lag) <= CURV_S
    curv = 2.0 * np.polyfit(lags[near] - lag, costs[near], 2)[0]
    sigma = float(np.sqrt(2.0 * c / (t.size * curv))) if curv > 0 else float("inf")
    return SpeedLagFit(lag, sigma, s, float(np.sqrt(c0)), float(np.sqrt(c)), int(t.size))
