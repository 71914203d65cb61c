"""The lag of a vehicle speed against the fixes (`vehnav.io.importers.speed_lag`) on
simulated tracks with a known lag."""

from __future__ import annotations

import numpy as np
import pytest

from vehnav import frames
from vehnav.io.importers.speed_lag import fit_speed_lag, fix_speeds

LLH0 = np.array([np.radians(37.72), np.radians(-122.47), 30.0])
T0 = 1.2e9


def _track(speed_of_t, t):
    """ECEF positions along a track turning slowly at ``speed_of_t`` (m/s), sampled at ``t``."""
    heading = 0.02 * (t - t[0])
    sp = speed_of_t(t)
    v_enu = np.column_stack([sp * np.sin(heading), sp * np.cos(heading), np.zeros_like(t)])
    enu = np.cumsum(v_enu * np.diff(t, prepend=t[0])[:, None], axis=0)
    return frames.enu_to_ecef(enu, LLH0)


def _drive(lag_s, speed, seed=4, wheel_scale=0.99):
    """10-Hz fixes with 1-cm noise (a receiver's smoothed solution: segment 40's
    position-differenced speed scatters 0.1 m/s about the wheels') and ~89-Hz wheel speeds that arrive ``lag_s`` late, read
    ``wheel_scale`` x the true speed, with 0.05 m/s noise and a 0.01-km/h quantum."""
    rng = np.random.default_rng(seed)
    t_fine = T0 + np.arange(0.0, 62.0, 0.001)
    r_fine = _track(speed, t_fine)
    t_fix = T0 + 1.0 + np.arange(0.0, 60.0, 0.1) + 0.0007
    r_fix = np.column_stack([np.interp(t_fix, t_fine, r_fine[:, j]) for j in range(3)])
    R = frames.R_e_n(LLH0[0], LLH0[1])
    r_fix = r_fix + (rng.normal(0.0, 0.01, (t_fix.size, 3)) * [1, 1, 0]) @ R.T
    t_w = T0 + np.cumsum(rng.uniform(0.003, 0.02, 6000))
    t_w = t_w[t_w < T0 + 62.0]
    v_w = wheel_scale * speed(t_w - lag_s) + rng.normal(0.0, 0.05, t_w.size)
    return t_w, np.round(v_w * 360.0) / 360.0, t_fix, r_fix


def accelerating(t):
    """14 +- 5 m/s with a 20-s period: up to 1.6 m/s^2."""
    return 14.0 + 5.0 * np.sin(2 * np.pi * (t - T0) / 20.0)


@pytest.mark.parametrize("lag_s", [0.11, -0.05, 0.0])
def test_lag_recovered_from_noisy_quantized_speeds(lag_s):
    """The lag within 10 ms, the scale within 0.2 %, the residual down to the noise once
    shifted, and the formal sigma a few ms."""
    t_w, v_w, t_fix, r_fix = _drive(lag_s, accelerating)
    fit = fit_speed_lag(t_w, v_w, t_fix, r_fix)
    assert fit.lag_s == pytest.approx(lag_s, abs=0.010)
    assert 1.0 / fit.scale == pytest.approx(0.99, rel=0.002)
    assert 0.0 < fit.sigma_s < 0.01
    if lag_s:
        assert fit.rms_after_mps < fit.rms_before_mps
    assert fit.n_pairs > 500


def test_fix_speeds_are_the_track_speed_at_the_midpoints():
    """On a straight track with a known distance s(t), the speed between consecutive fixes
    is the speed at their midpoint (to s'(t) dt^2 / 24, 2e-4 m/s here)."""
    t = T0 + np.arange(0.0, 20.0, 0.1)
    w = 2 * np.pi / 20.0
    dist = 14.0 * (t - T0) - 5.0 / w * np.cos(w * (t - T0))          # the integral of accelerating
    r_e = frames.enu_to_ecef(np.column_stack([np.zeros_like(t), dist, np.zeros_like(t)]), LLH0)
    t_mid, sp = fix_speeds(t, r_e)
    np.testing.assert_allclose(t_mid, t[:-1] + 0.05, rtol=0, atol=1e-6)
    np.testing.assert_allclose(sp, accelerating(t_mid), rtol=0, atol=5e-4)


def test_not_measured_at_a_steady_speed_or_standing():
    """A lag shows in accelerations only: at a constant speed, and on a standing vehicle,
    it is "not measured" and says why."""
    t_w, v_w, t_fix, r_fix = _drive(0.1, lambda t: np.full_like(t, 15.0))
    fit = fit_speed_lag(t_w, v_w, t_fix, r_fix)
    assert fit.lag_s is None and "a lag is seen in accelerations" in fit.why
    t_w, v_w, t_fix, r_fix = _drive(0.1, lambda t: np.full_like(t, 0.5))
    fit = fit_speed_lag(t_w, v_w, t_fix, r_fix)
    assert fit.lag_s is None and "faster than 3 m/s" in fit.why
