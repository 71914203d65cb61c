"""The reference's clock against the fixes (`vehnav.io.importers.reference_clock`) on
simulated tracks with a known offset."""

from __future__ import annotations

import numpy as np
import pytest

from vehnav import frames
from vehnav.io.importers.reference_clock import fit_clock_offset

LLH0 = np.array([np.radians(37.72), np.radians(-122.47), 30.0])


def _track(speed_of_t, t):
    """A reference track (ECEF position and velocity at ``t``) turning slowly at ``speed_of_t``."""
    heading = 0.02 * (t - t[0])
    sp = speed_of_t(t)
    v_enu = np.column_stack([sp * np.sin(heading), sp * np.cos(heading), np.zeros_like(t)])
    dt = np.diff(t, prepend=t[0])
    enu = np.cumsum(v_enu * dt[:, None], axis=0)
    R = frames.R_e_n(LLH0[0], LLH0[1])
    return frames.enu_to_ecef(enu, LLH0), v_enu @ R.T


@pytest.mark.parametrize("delta_s", [0.12, -0.05, 0.0])
def test_offset_recovered_from_fixes_with_noise_and_a_bias(delta_s):
    """fixes(t) = ref(t + delta) + 0.3 m white noise + a 0.2-m constant east bias: delta
    within 15 ms, and the fixes' RMS against the reference falls to the noise once shifted."""
    speed = lambda t: 14.0 + 5.0 * np.sin(2 * np.pi * (t - 1.2e9) / 40.0)
    t_fine = 1.2e9 + np.arange(0.0, 60.0, 0.001)
    r_fine, v_fine = _track(speed, t_fine)
    t_ref, r_ref, v_ref = t_fine[::50], r_fine[::50], v_fine[::50]      # a 20-Hz reference
    t_fix = t_ref[20:-20:2] + 0.001                                     # 10-Hz fixes
    r_fix = np.column_stack([np.interp(t_fix + delta_s, t_fine, r_fine[:, j]) for j in range(3)])
    rng = np.random.default_rng(3)
    R = frames.R_e_n(LLH0[0], LLH0[1])
    r_fix = r_fix + (rng.normal(0.0, 0.3, (t_fix.size, 3)) * [1, 1, 0] + [0.2, 0.0, 0.0]) @ R.T
    fit = fit_clock_offset(t_fix, r_fix, t_ref, r_ref, v_ref)
    assert fit.delta_s == pytest.approx(delta_s, abs=0.015)
    assert fit.rms_after_m < 0.6
    if delta_s:
        assert fit.rms_before_m > 0.7 and fit.rms_after_m < fit.rms_before_m
    assert fit.n_fixes == t_fix.size


def test_not_measured_on_a_standing_vehicle():
    t_ref = 1.2e9 + np.arange(0.0, 30.0, 0.05)
    r_ref, v_ref = _track(lambda t: np.full_like(t, 0.5), t_ref)
    fit = fit_clock_offset(t_ref[10:-10:2], r_ref[10:-10:2], t_ref, r_ref, v_ref)
    assert fit.delta_s is None and "faster than 3 m/s" in fit.why
