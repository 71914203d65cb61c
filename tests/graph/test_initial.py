"""Initial values: the vectorized gyro integration equals GTSAM's sample-by-sample one."""

import numpy as np

from vehnav.graph.initial import _body_rotation, body_rotations


def test_body_rotations_equal_sequential_rot3_composition():
    rng = np.random.default_rng(11)
    n = 700
    gyro = rng.normal(0.0, 0.5, (n, 3))          # up to ~1.5 rad/s: not small-angle
    gyro[100:160] = rng.normal(0.0, 1e-9, (60, 3))  # and a near-zero stretch (series branch)
    h = np.full(n, 0.01) + rng.uniform(-1e-4, 1e-4, n)
    i0 = np.array([0, 99, 100, 150, 300, 301, 500])
    i1 = np.array([99, 100, 160, 250, 301, 400, 699])   # lengths 99, 1, 60, 100, 1, 99, 199
    got = body_rotations(gyro, h, i0, i1)
    for m, (a, b) in enumerate(zip(i0, i1)):
        ref = _body_rotation(gyro[a + 1:b + 1], h[a + 1:b + 1])
        np.testing.assert_allclose(got[m], ref, rtol=0, atol=1e-12)
    # a wrong sample window would not match (the test can fail)
    shifted = _body_rotation(gyro[0:99], h[0:99])       # samples 0..98 instead of 1..99
    assert np.max(np.abs(got[0] - shifted)) > 1e-3
