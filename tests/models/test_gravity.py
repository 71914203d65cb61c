"""Gravity gradient N^e: against a point-mass + centrifugal model and the free-air gradient."""

import numpy as np
import pytest

from vehnav import frames
from vehnav.models.gravity import gravity_gradient_e


def test_gradient_matches_point_mass_plus_centrifugal_and_free_air():
    llh = np.array([[np.radians(51.08), np.radians(-114.13), 1100.0],
                    [0.2, 2.0, 0.0], [-1.2, -0.5, 3000.0]])
    r = frames.llh_to_ecef(llh)
    N = gravity_gradient_e(r)
    assert N.shape == (3, 3, 3)
    w2 = frames.OMEGA_IE_RADPS**2
    for Ni, ri, p in zip(N, r, llh):
        rn = np.linalg.norm(ri)
        u = ri / rn
        N_pm = -frames.GM_M3PS2 / rn**3 * (np.eye(3) - 3.0 * np.outer(u, u)) + np.diag([w2, w2, 0.0])
        # J2 and the ellipsoidal normal-gravity formula differ from a point mass by ~0.3 %
        assert np.max(np.abs(Ni - N_pm)) < 0.01 * np.max(np.abs(N_pm))
        up = frames.R_e_n(p[0], p[1])[:, 2]
        # the up component of gravity (-|g|) increases upward by the free-air gradient
        assert up @ Ni @ up == pytest.approx(3.086e-6, rel=5e-3)
        # nearly symmetric (a gradient of a potential; normal gravity is one)
        assert np.max(np.abs(Ni - Ni.T)) < 2e-9
    # step independence: the numerical derivative is converged
    np.testing.assert_allclose(gravity_gradient_e(r[0], 10.0), N[0], atol=1e-13)
    # first-order prediction of a 50 m displacement
    d = np.array([30.0, -20.0, 35.0])
    np.testing.assert_allclose(frames.normal_gravity_e(r[0] + d) - frames.normal_gravity_e(r[0]), N[0] @ d,
                               atol=1e-9)
