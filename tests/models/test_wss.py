"""WSS models, eqs (9)-(14), (22)-(24): hand values and Jacobians vs central differences."""

import numpy as np
import pytest

from tests.helpers import numdiff as nd
from vehnav import frames
from vehnav.models import misalignment, wss

SEEDS = [0, 1, 2, 3, 4]


def _point(seed):
    rng = np.random.default_rng(seed)
    return dict(
        angles=rng.normal(scale=0.05, size=3),
        R_e_b=nd.random_rotation(rng),
        v_e=rng.normal(scale=10.0, size=3),
        w=rng.normal(scale=0.3, size=3),
        lever=rng.normal(scale=1.5, size=3),
        S=1.0 + rng.normal(scale=0.03),
        V=rng.normal(scale=5.0, size=3),
    )


def test_eq9_rear_wheel_average_hand_value():
    assert wss.rear_wheel_average(10.0, 10.4) == pytest.approx(10.2)
    np.testing.assert_allclose(wss.rear_wheel_average([1.0, 3.0], [2.0, 5.0]), [1.5, 4.0])


def test_eq11_side_slip_hand_value_and_lever_arm_meaning():
    V = np.array([0.5, 10.0, 0.0])
    beta = wss.rear_side_slip(V, 0.1, 2.0)
    assert beta == pytest.approx(np.arctan(0.03), abs=1e-15)
    assert beta == pytest.approx(0.029991004856, abs=1e-11)
    # eq (11)'s "- L_r gamma" is the rigid-body lateral velocity of a point L_r behind the
    # GL/YRS when gamma is the clockwise yaw rate (omega_z = -gamma): the lever version agrees
    v_rear = wss.predicted_velocity_v(np.zeros(3), np.eye(3), V, np.array([0.0, 0.0, -0.1]),
                                      np.array([0.0, -2.0, 0.0]))
    assert np.arctan(v_rear[0] / v_rear[1]) == pytest.approx(beta, abs=1e-15)
    # vectorized, and its partials are the derivatives
    Vs = np.array([[0.5, 10.0, 0.0], [-1.0, 4.0, 0.2]])
    assert wss.rear_side_slip(Vs, np.array([0.1, -0.2]), 2.0).shape == (2,)
    p = wss.rear_side_slip_partials(Vs[1], -0.2, 2.0)
    num = nd.jac(lambda x: wss.rear_side_slip(np.array([x[0], x[1], 0.2]), x[2], 2.0),
                 np.array([-1.0, 4.0, -0.2]))
    np.testing.assert_allclose(p, num, rtol=1e-8)


def test_eq12_13_14_vectors_hand_values():
    np.testing.assert_array_equal(wss.wss_vector(1, 10.0), [0.0, 10.0, 0.0])
    np.testing.assert_array_equal(wss.wss_vector(2, 10.0, lateral_mps=-0.3), [-0.3, 10.0, 0.0])
    np.testing.assert_allclose(wss.wss_vector(3, 10.0, beta_r_rad=0.1),
                               [0.9983341664682815, 9.950041652780258, 0.0], rtol=1e-15)
    assert wss.wss_vector(3, np.ones(4), beta_r_rad=np.zeros(4)).shape == (4, 3)
    with pytest.raises(ValueError):
        wss.wss_vector(4, 1.0)
    J = wss.wss_vector_case3_jacobians(7.0, 0.2)
    np.testing.assert_allclose(J["v_wss"], nd.jac(lambda x: wss.wss_vector_case3(x[0], 0.2), [7.0])[:, 0], rtol=1e-9)
    np.testing.assert_allclose(J["beta_r"], nd.jac(lambda x: wss.wss_vector_case3(7.0, x[0]), [0.2])[:, 0], rtol=1e-8)


def test_eq10_identity_and_equal_misalignments_reduce_to_the_obvious():
    V = np.array([0.3, 12.0, -0.1])
    np.testing.assert_allclose(wss.gy_velocity_in_v(V, np.zeros(3), np.zeros(3)), V, atol=0)
    a = np.array([0.01, -0.02, 0.03])
    np.testing.assert_allclose(wss.gy_velocity_in_v(V, a, a), V, atol=1e-14)
    # with only a GY yaw misalignment the velocity is rotated back by it
    out = wss.gy_velocity_in_v(np.array([0.0, 10.0, 0.0]), np.zeros(3), np.array([0.0, 0.0, 0.01]))
    np.testing.assert_allclose(out, [-10.0 * np.sin(0.01), 10.0 * np.cos(0.01), 0.0], atol=1e-14)


def test_eq22_with_identity_misalignment_is_body_velocity():
    p = _point(7)
    np.testing.assert_allclose(wss.predicted_velocity_v(np.zeros(3), p["R_e_b"], p["v_e"]),
                               p["R_e_b"].T @ p["v_e"], atol=1e-13)


@pytest.mark.parametrize("seed", SEEDS)
def test_misalignment_dcm_jacobian(seed):
    a = _point(seed)["angles"] * 10.0  # not small
    num = nd.jac(lambda x: misalignment.dcm(x), a)
    np.testing.assert_allclose(misalignment.dcm_jacobian(a), num, atol=1e-9)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("with_lever", [False, True])
def test_eq22_jacobians(seed, with_lever):
    p = _point(seed)
    w, lev = (p["w"], p["lever"]) if with_lever else (None, None)
    J = wss.predicted_velocity_v_jacobians(p["angles"], p["R_e_b"], p["v_e"], w, lev)
    f = lambda a=p["angles"], R=p["R_e_b"], v=p["v_e"], w=w, lev=lev: wss.predicted_velocity_v(a, R, v, w, lev)
    tol = dict(atol=1e-7)
    np.testing.assert_allclose(J["v_e"], nd.jac(lambda x: f(v=x), p["v_e"]), **tol)
    np.testing.assert_allclose(J["eps_e"], nd.jac_left_rot(lambda R: f(R=R), p["R_e_b"]), **tol)
    np.testing.assert_allclose(J["angles_bv"], nd.jac(lambda x: f(a=x), p["angles"]), **tol)
    if with_lever:
        np.testing.assert_allclose(J["omega_eb_b"], nd.jac(lambda x: f(w=x), w), **tol)
        np.testing.assert_allclose(J["lever_b"], nd.jac(lambda x: f(lev=x), lev), **tol)
        # the lever really changes the prediction
        assert np.linalg.norm(f() - f(w=None, lev=None)) > 0.05


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("form", ["paper", "divided"])
@pytest.mark.parametrize("lateral_from_wheels,vertical_from_wheels", [(True, True), (False, True), (False, False)])
def test_eq24_residual_jacobians(seed, form, lateral_from_wheels, vertical_from_wheels):
    p = _point(seed)
    args = dict(S=p["S"], V_WSS=p["V"], angles_bv_rad=p["angles"], R_e_b=p["R_e_b"], v_e=p["v_e"],
                omega_eb_b_radps=p["w"], lever_b_m=p["lever"], form=form, lateral_from_wheels=lateral_from_wheels,
                vertical_from_wheels=vertical_from_wheels)

    def f(**kw):
        return wss.wss_residual(**{**args, **kw})[0]

    _, J = wss.wss_residual(**args)
    tol = dict(atol=1e-7)
    np.testing.assert_allclose(J["S"], nd.jac(lambda x: f(S=x[0]), [p["S"]])[:, 0], **tol)
    np.testing.assert_allclose(J["V_WSS"], nd.jac(lambda x: f(V_WSS=x), p["V"]), **tol)
    np.testing.assert_allclose(J["v_e"], nd.jac(lambda x: f(v_e=x), p["v_e"]), **tol)
    np.testing.assert_allclose(J["eps_e"], nd.jac_left_rot(lambda R: f(R_e_b=R), p["R_e_b"]), **tol)
    np.testing.assert_allclose(J["angles_bv"], nd.jac(lambda x: f(angles_bv_rad=x), p["angles"]), **tol)
    np.testing.assert_allclose(J["omega_eb_b"], nd.jac(lambda x: f(omega_eb_b_radps=x), p["w"]), **tol)


def test_eq24_paper_structure_at_zero_misalignment():
    """-J equals the paper's eq (24) design matrix for dv, eps^{b-e}, dS (delta = true - computed);
    for eps^{b-v} the paper's printed sign is that of delta = computed - true."""
    p = _point(11)
    z, J = wss.wss_residual(p["S"], p["V"], np.zeros(3), p["R_e_b"], p["v_e"])
    R_b_e = p["R_e_b"].T
    np.testing.assert_allclose(-J["v_e"], R_b_e, atol=1e-15)
    np.testing.assert_allclose(-J["eps_e"], R_b_e @ frames.skew(p["v_e"]), atol=1e-13)
    np.testing.assert_allclose(-J["S"], -p["V"], atol=0)
    V_v = frames.skew(R_b_e @ p["v_e"])
    np.testing.assert_allclose(J["angles_bv"], -V_v, atol=1e-13)
    np.testing.assert_allclose(z, p["S"] * p["V"] - R_b_e @ p["v_e"], atol=1e-13)


def test_residual_is_zero_at_truth_and_divided_form_estimates_scale_without_bias():
    rng = np.random.default_rng(5)
    R_e_b = nd.random_rotation(rng)
    S_true, speed = 1.02, 3.0
    v_b = np.array([0.0, speed, 0.0])
    v_e = R_e_b @ v_b
    V_meas = wss.wss_vector(1, speed / S_true)
    for form in ("paper", "divided"):
        z, _ = wss.wss_residual(S_true, V_meas, np.zeros(3), R_e_b, v_e, form=form)
        np.testing.assert_allclose(z, 0.0, atol=1e-13)
    # many scattered samples (one vectorized call), S by Gauss-Newton with a fixed noise model
    w = speed / S_true + rng.normal(scale=0.6, size=4000)
    V = wss.wss_vector(1, w)
    est = {}
    for form in ("paper", "divided"):
        S = 1.0
        for _ in range(20):
            z, J = wss.wss_residual(S, V, np.zeros(3), R_e_b, v_e, form=form)
            S -= np.dot(J["S"][:, 1], z[:, 1]) / np.dot(J["S"][:, 1], J["S"][:, 1])
        est[form] = S
    # paper form: S -> S_true w^2 / (w^2 + sigma^2) = 0.979; divided: unbiased (sd 0.003 here)
    assert est["paper"] < 0.99
    assert abs(est["divided"] - S_true) < 0.012


def test_case2_lateral_from_glyrs_is_not_scaled_by_S():
    """Case II (eq (13)): the lateral component is the GL/YRS velocity, the WSS scale only
    applies to the wheel speed. At the truth, with S != 1 and a sliding rear axle, the
    residual vanishes in both forms; eq (22) applied to the whole vector leaves (S-1) V_x."""
    rng = np.random.default_rng(7)
    R_e_b = nd.random_rotation(rng)
    S_true = 0.985
    v_b = np.array([2.5, 12.0, 0.0])                 # rear axle sliding at 2.5 m/s
    v_e = R_e_b @ v_b
    V_meas = wss.wss_vector(2, v_b[1] / S_true, lateral_mps=v_b[0])
    for form in ("paper", "divided"):
        z, J = wss.wss_residual(S_true, V_meas, np.zeros(3), R_e_b, v_e, form=form, lateral_from_wheels=False)
        np.testing.assert_allclose(z, 0.0, atol=1e-12)
        assert J["S"][0] == 0.0
        z_all, _ = wss.wss_residual(S_true, V_meas, np.zeros(3), R_e_b, v_e, form=form)
        assert abs(z_all[0]) > 0.03                  # |S - 1| V_x (paper) or |1 - 1/S| V_x


@pytest.mark.parametrize("seed", SEEDS)
def test_eq10_jacobians(seed):
    p = _point(seed)
    a_v, a_gy = p["angles"], -0.7 * p["angles"][::-1]
    J = wss.gy_velocity_in_v_jacobians(p["V"], a_v, a_gy)
    tol = dict(atol=1e-8)
    np.testing.assert_allclose(J["V_GY"], nd.jac(lambda x: wss.gy_velocity_in_v(x, a_v, a_gy), p["V"]), **tol)
    np.testing.assert_allclose(J["angles_bv"], nd.jac(lambda x: wss.gy_velocity_in_v(p["V"], x, a_gy), a_v), **tol)
    np.testing.assert_allclose(J["angles_bGY"], nd.jac(lambda x: wss.gy_velocity_in_v(p["V"], a_v, x), a_gy), **tol)


def test_body_tangent_jacobian_is_J_eps_times_R():
    """The documented conversion to GTSAM's right (body) perturbation R Exp(theta)."""
    p = _point(3)
    f = lambda R: wss.predicted_velocity_v(p["angles"], R, p["v_e"], p["w"], p["lever"])
    J_eps = wss.predicted_velocity_v_jacobians(p["angles"], p["R_e_b"], p["v_e"], p["w"], p["lever"])["eps_e"]
    J_theta = nd.jac(lambda th: f(p["R_e_b"] @ nd.so3_exp(th)), np.zeros(3))
    np.testing.assert_allclose(J_eps @ p["R_e_b"], J_theta, atol=1e-7)


def test_omega_eb_b_removes_earth_rate():
    R = frames.R_e_b_from_rpa(0.9, -2.0, 0.1, -0.05, 2.0)
    gyro_at_rest = R.T @ frames.earth_rate_e()
    np.testing.assert_allclose(wss.omega_eb_b(gyro_at_rest, R), 0.0, atol=1e-20)
    np.testing.assert_allclose(wss.omega_eb_b(gyro_at_rest + [0, 0, 0.2], R), [0, 0, 0.2], atol=1e-18)


@pytest.mark.parametrize("form", ["paper", "divided"])
def test_constraint_rows_do_not_depend_on_the_scale(form):
    """Case I's lateral and vertical rows are non-holonomic constraints (``V_WSS`` 0 there):
    flagged as such they are ``0 - pred_i`` in both forms and independent of ``S``; the
    wheel row keeps the form's scale. Unflagged, the divided form's ``- pred_i / S`` would
    depend on ``S`` (what made least squares raise it at standstill)."""
    p = _point(3)
    V = np.array([0.0, 12.0, 0.0])
    args = dict(V_WSS=V, angles_bv_rad=p["angles"], R_e_b=p["R_e_b"], v_e=p["v_e"], omega_eb_b_radps=p["w"],
                lever_b_m=p["lever"], form=form)
    pred = wss.predicted_velocity_v(p["angles"], p["R_e_b"], p["v_e"], p["w"], p["lever"])
    z1, J = wss.wss_residual(S=0.98, lateral_from_wheels=False, vertical_from_wheels=False, **args)
    z2, _ = wss.wss_residual(S=1.03, lateral_from_wheels=False, vertical_from_wheels=False, **args)
    np.testing.assert_allclose(z1[[0, 2]], -pred[[0, 2]], atol=1e-12)
    np.testing.assert_allclose(z1[[0, 2]], z2[[0, 2]], atol=1e-12)
    assert J["S"][0] == 0.0 and J["S"][2] == 0.0 and abs(J["S"][1]) > 1.0
    if form == "divided":
        zu, _ = wss.wss_residual(S=0.98, **args)
        assert abs(zu[0] - z1[0]) > 1e-4


def test_interpolated_wheel_speed_variance_by_monte_carlo():
    """The variance of the interpolation between two noisy wheel samples: w^2 + (1 - w)^2
    of the sample's (1/2 midway, where the 1-Hz nodes fall between 20-Hz mid-interval
    times), against the scatter of 200000 draws; 1 at a sample and outside the stream."""
    rng = np.random.default_rng(3)
    t_mid = np.arange(40) * 0.05 + 0.025
    for t, w in ((1.0, 0.5), (1.035, 0.2), (1.075, 0.0)):
        f = wss.interpolation_variance_factor(t, t_mid)
        np.testing.assert_allclose(f, w * w + (1 - w) ** 2, atol=1e-12)
        y = rng.normal(0.0, 0.05, (200000, t_mid.size))
        i = int(np.searchsorted(t_mid, t, side="right"))
        draws = y[:, i - 1] + (t - t_mid[i - 1]) / 0.05 * (y[:, i] - y[:, i - 1])
        np.testing.assert_allclose(np.var(draws) / 0.05**2, f, rtol=0.02)
    assert wss.interpolation_variance_factor(-1.0, t_mid) == 1.0
    assert wss.interpolation_variance_factor(10.0, t_mid) == 1.0
