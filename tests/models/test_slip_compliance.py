"""The slip-compliance model of strategy 5 (`vehnav.models.slip_compliance`): its
Jacobians against central differences, and eq (24) of case I when the compliances are 0."""

import numpy as np

from tests.helpers.numdiff import jac as jacobian
from vehnav import frames
from vehnav.models import slip_compliance as SC
from vehnav.models import wss as W
from vehnav.ins.strapdown import so3_exp

LEVER = np.array([0.05, -1.3, -1.5])


def _point(seed):
    rng = np.random.default_rng(seed)
    R = frames.R_e_b_from_rpa(0.9, -2.0, *rng.normal(0, 0.05, 2), rng.uniform(0, 6))
    return (R, R @ np.array([0.4, 11.0, 0.1]), rng.normal(0, 0.02, 3), 1.01, np.array([-0.004, 0.01, 0.005]),
            np.array([2.0, -1.2 if seed % 2 else 1.3, 9.6]), rng.normal(0, 0.2, 3))


def test_zero_compliances_is_case_one():
    R, v_e, ang, S, _, f_b, w = _point(1)
    z, J = SC.compliant_residual(S, 10.5, np.zeros(3), f_b, ang, R, v_e, w, LEVER)
    z1, J1 = W.wss_residual(S, W.wss_vector_case1(10.5), ang, R, v_e, w, LEVER, "paper",
                            lateral_from_wheels=False, vertical_from_wheels=False)
    np.testing.assert_allclose(z, z1, atol=1e-12)
    for key in ("v_e", "eps_e", "angles_bv", "omega_eb_b"):
        np.testing.assert_allclose(J[key], J1[key], atol=1e-12)


def test_jacobians_against_central_differences():
    for seed in (2, 3):
        R, v_e, ang, S, k, f_b, w = _point(seed)

        def z_of(**kw):
            a = dict(S=S, k=k, ang=ang, R=R, v_e=v_e, w=w)
            a.update(kw)
            return SC.compliant_residual(a["S"], 10.5, a["k"], f_b, a["ang"], a["R"], a["v_e"], a["w"], LEVER,
                                         0.15)[0]

        _, J = SC.compliant_residual(S, 10.5, k, f_b, ang, R, v_e, w, LEVER, 0.15)
        np.testing.assert_allclose(J["v_e"], jacobian(lambda x: z_of(v_e=x), v_e), atol=1e-6)
        np.testing.assert_allclose(J["k"], jacobian(lambda x: z_of(k=x), k), atol=1e-6)
        np.testing.assert_allclose(J["angles_bv"], jacobian(lambda x: z_of(ang=x), ang), atol=1e-6)
        np.testing.assert_allclose(J["S"], jacobian(lambda x: z_of(S=x[0]), np.array([S]))[:, 0], atol=1e-6)
        np.testing.assert_allclose(J["eps_e"], jacobian(lambda e: z_of(R=so3_exp(e) @ R), np.zeros(3)), atol=1e-5)
        np.testing.assert_allclose(J["omega_eb_b"], jacobian(lambda x: z_of(w=x), w), atol=1e-6)


def test_the_road_load_moves_the_traction_braking_switch():
    """A light deceleration (f_y = -0.1 m/s^2) is still traction at the driven wheels when
    the road load is 0.15 m/s^2; without it, it counts as braking."""
    np.testing.assert_allclose(SC.regressors([0.3, -0.1, 9.8], 0.15), [[0.3, 0, 0], [0, 0.05, 0]], atol=1e-15)
    np.testing.assert_allclose(SC.regressors([0.3, -0.1, 9.8]), [[0.3, 0, 0], [0, 0, -0.1]], atol=1e-15)
    np.testing.assert_allclose(SC.regressors([0.3, -1.0, 9.8], 0.15), [[0.3, 0, 0], [0, 0, -0.85]], atol=1e-15)


def test_row_variances_grow_with_the_force_that_makes_the_slip():
    var = SC.row_variances(0.02, 0.1, 0.05**2 / 2, [2.0, -3.0, 9.8], 10.0, (0.003, 0.006))
    np.testing.assert_allclose(var, [0.02**2 + (0.003 * 2 * 10) ** 2, 0.05**2 / 2 + (0.006 * 3 * 10) ** 2, 0.1**2])
    # straight at constant speed: the noise alone
    np.testing.assert_allclose(SC.row_variances(0.02, 0.1, 1e-3, [0, 0, 9.8], 20.0, (0.003, 0.006)), [4e-4, 1e-3, 1e-2])


def test_a_roll_error_reads_as_a_heading_error_through_the_side_slip():
    """Level and straight at 15 m/s: a b-v roll error d_beta puts g d_beta into f_x^v, so the
    lateral row moves by -k_lat g v d_beta, as a heading error -k_lat g d_beta would
    (-v d_gamma); with k_lat = 0 the roll is not seen at all."""
    R = frames.R_e_b_from_rpa(0.0, 0.0, 0.0, 0.0, 1.0)
    v_e, f_b, g = R @ np.array([0.0, 15.0, 0.0]), np.array([0.0, 0.0, 9.8]), 9.8
    for k_lat in (-0.0045, 0.0):
        _, J = SC.compliant_residual(1.0, 15.0, np.array([k_lat, 0.01, 0.005]), f_b, np.zeros(3), R, v_e,
                                     np.zeros(3), np.zeros(3))
        np.testing.assert_allclose(J["angles_bv"][0, 1:], [-k_lat * g * 15.0, -15.0], rtol=1e-9, atol=1e-12)
