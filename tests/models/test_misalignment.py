"""The explicit single-triple misalignment DCM and derivatives equal the vectorized ones."""

import numpy as np
import pytest

from vehnav.models import misalignment


@pytest.mark.parametrize("seed", range(5))
def test_dcm_and_jacobian_single_equals_dcm_and_dcm_jacobian(seed):
    ang = np.random.default_rng(seed).normal(0, 0.5, 3)
    R, dR = misalignment.dcm_and_jacobian_single(ang)
    np.testing.assert_allclose(R, misalignment.dcm(ang), rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.moveaxis(dR, 0, -1), misalignment.dcm_jacobian(ang), rtol=0, atol=1e-15)
    x = np.array([0.3, 11.0, -0.2])
    np.testing.assert_allclose((dR @ x).T, misalignment.rotate_jacobian(ang, x), rtol=0, atol=1e-14)
