"""Frames and Earth model: each test asserts a number wrong code would break."""

import numpy as np
import pytest

from vehnav import frames as fr


def test_ecef_geodetic_round_trip_grid_including_poles():
    lat_deg = np.concatenate([[-90.0, 90.0], np.linspace(-89.999, 89.999, 37), [-1e-9, 0.0, 1e-9]])
    lon_deg = np.linspace(-180.0, 180.0, 13)
    h_m = np.array([-500.0, 0.0, 1100.0, 5000.0, 20000.0])
    L, O, H = np.meshgrid(np.radians(lat_deg), np.radians(lon_deg), h_m, indexing="ij")
    llh = np.stack([L, O, H], axis=-1).reshape(-1, 3)
    r = fr.llh_to_ecef(llh)
    back = fr.ecef_to_llh(r)
    r2 = fr.llh_to_ecef(back)
    assert np.max(np.linalg.norm(r2 - r, axis=1)) < 1e-6
    assert np.max(np.abs(back[:, 2] - llh[:, 2])) < 1e-6
    # latitude error expressed as metres on the ellipsoid
    assert np.max(np.abs(back[:, 0] - llh[:, 0])) * fr.A_M < 1e-6


def test_ecef_known_points():
    np.testing.assert_allclose(fr.llh_to_ecef([0.0, 0.0, 0.0]), [fr.A_M, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(fr.llh_to_ecef([np.pi / 2, 0.3, 0.0]), [0.0, 0.0, fr.B_M], atol=1e-8)
    llh = fr.ecef_to_llh([0.0, 0.0, -fr.B_M - 100.0])
    assert llh[0] == pytest.approx(-np.pi / 2)
    assert llh[2] == pytest.approx(100.0, abs=1e-9)


def test_enu_round_trip_and_axes():
    ref = np.array([np.radians(51.08), np.radians(-114.13), 1100.0])
    enu = np.array([[100.0, -250.0, 3.0], [0.0, 0.0, 0.0], [-3000.0, 2000.0, -40.0]])
    r = fr.enu_to_ecef(enu, ref)
    np.testing.assert_allclose(fr.ecef_to_enu(r, ref), enu, atol=1e-8)
    # going up by 10 m changes only h
    llh = fr.ecef_to_llh(fr.enu_to_ecef([0.0, 0.0, 10.0], ref))
    assert llh[2] == pytest.approx(1110.0, abs=1e-6)
    Ren = fr.R_e_n(ref[0], ref[1])
    np.testing.assert_allclose(Ren.T @ Ren, np.eye(3), atol=1e-15)
    assert np.linalg.det(Ren) == pytest.approx(1.0)


def test_normal_gravity_equator_and_pole_wgs84():
    assert fr.normal_gravity_magnitude(0.0, 0.0) == pytest.approx(9.7803253359, abs=1e-10)
    assert fr.normal_gravity_magnitude(np.pi / 2, 0.0) == pytest.approx(9.8321849378, abs=1e-10)
    # free-air gradient ~ -3.086e-6 s^-2
    grad = (fr.normal_gravity_magnitude(0.9, 100.0) - fr.normal_gravity_magnitude(0.9, 0.0)) / 100.0
    assert grad == pytest.approx(-3.086e-6, rel=5e-3)


def test_normal_gravity_vector_points_down_along_ellipsoid_normal():
    llh = np.array([np.radians(51.08), np.radians(-114.13), 0.0])
    r = fr.llh_to_ecef(llh)
    g_e = fr.normal_gravity_e(r)
    up = fr.R_e_n(llh[0], llh[1])[:, 2]
    assert np.linalg.norm(g_e) == pytest.approx(fr.normal_gravity_magnitude(llh[0], 0.0), rel=1e-12)
    assert np.dot(g_e, up) / np.linalg.norm(g_e) == pytest.approx(-1.0, abs=1e-12)


def test_centrifugal_magnitude_is_omega2_rperp():
    rng = np.random.default_rng(1)
    llh = np.column_stack([rng.uniform(-1.5, 1.5, 20), rng.uniform(-3, 3, 20), rng.uniform(-500, 2e4, 20)])
    r = fr.llh_to_ecef(llh)
    c = fr.centrifugal_e(r)
    np.testing.assert_allclose(np.linalg.norm(c, axis=1), fr.OMEGA_IE_RADPS**2 * np.hypot(r[:, 0], r[:, 1]), rtol=1e-14)
    # equals -Omega x (Omega x r) and gravity = gravitation + centrifugal
    w = fr.earth_rate_e()
    np.testing.assert_allclose(c, -np.cross(w, np.cross(w, r)), atol=1e-15)
    np.testing.assert_allclose(fr.gravitation_e(r) + c, fr.normal_gravity_e(r), atol=1e-15)
    # gravitation is larger than gravity at the equator by omega^2 a
    g_eq = np.linalg.norm(fr.gravitation_e(fr.llh_to_ecef([0.0, 0.0, 0.0])))
    assert g_eq - 9.7803253359 == pytest.approx(fr.OMEGA_IE_RADPS**2 * fr.A_M, rel=1e-12)


def test_elementary_rotations_hand_worked():
    c, s = np.cos(0.3), np.sin(0.3)
    np.testing.assert_allclose(fr.R1(0.3), [[1, 0, 0], [0, c, s], [0, -s, c]])
    np.testing.assert_allclose(fr.R2(0.3), [[c, 0, -s], [0, 1, 0], [s, 0, c]])
    np.testing.assert_allclose(fr.R3(0.3), [[c, s, 0], [-s, c, 0], [0, 0, 1]])
    # frame rotation by +90 deg about Z: the old X axis appears as -Y in the new frame
    np.testing.assert_allclose(fr.R3(np.pi / 2) @ [1.0, 0, 0], [0, -1, 0], atol=1e-15)


def test_misalignment_dcm_eq1_hand_worked():
    a, b, g = np.radians([90.0, 0.0, 0.0])
    np.testing.assert_allclose(fr.misalignment_dcm(a, b, g), [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-15)
    # R3(90) R1(90) R2(0): worked by hand
    np.testing.assert_allclose(
        fr.misalignment_dcm(np.pi / 2, 0.0, np.pi / 2), [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], atol=1e-15
    )
    # general: order matters, equals the explicit product
    a, b, g = 0.02, -0.035, 0.05
    M = fr.misalignment_dcm(a, b, g)
    np.testing.assert_allclose(M, fr.R3(g) @ fr.R1(a) @ fr.R2(b), atol=0)
    assert not np.allclose(M, fr.R1(a) @ fr.R2(b) @ fr.R3(g), atol=1e-6)
    np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(M) == pytest.approx(1.0, abs=1e-15)
    # small angles: M ~ I - skew([a, b, g])
    np.testing.assert_allclose(fr.misalignment_dcm(1e-6, 2e-6, -3e-6), np.eye(3) - fr.skew([1e-6, 2e-6, -3e-6]), atol=1e-11)
    np.testing.assert_allclose(fr.misalignment_angles(M), [a, b, g], atol=1e-15)


def test_skew():
    a, b = np.array([1.0, -2.0, 0.5]), np.array([0.3, 4.0, -1.0])
    np.testing.assert_allclose(fr.skew(a) @ b, np.cross(a, b))
    np.testing.assert_allclose(fr.skew(a), -fr.skew(a).T)


def test_attitude_conventions_and_round_trip():
    # level, azimuth 0: forward (Y) = north, right (X) = east
    np.testing.assert_allclose(fr.R_n_b_from_rpa(0, 0, 0), np.eye(3), atol=1e-15)
    # azimuth 90 deg: forward points east, right points south
    R = fr.R_n_b_from_rpa(0.0, 0.0, np.pi / 2)
    np.testing.assert_allclose(R @ [0, 1, 0], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, -1, 0], atol=1e-15)
    # pitch +10 deg: nose up
    R = fr.R_n_b_from_rpa(0.0, np.radians(10), 0.0)
    assert (R @ [0, 1, 0])[2] == pytest.approx(np.sin(np.radians(10)))
    # roll +10 deg: right side down
    R = fr.R_n_b_from_rpa(np.radians(10), 0.0, 0.0)
    assert (R @ [1, 0, 0])[2] == pytest.approx(-np.sin(np.radians(10)))
    rng = np.random.default_rng(2)
    rpa = np.column_stack([rng.uniform(-1.2, 1.2, 50), rng.uniform(-1.2, 1.2, 50), rng.uniform(0, 2 * np.pi, 50)])
    np.testing.assert_allclose(fr.rpa_from_R_n_b(fr.R_n_b_from_rpa(*rpa.T)), rpa, atol=1e-12)
    llh = np.array([np.radians(51.08), np.radians(-114.13), 1100.0])
    Reb = fr.R_e_b_from_rpa(llh[0], llh[1], *rpa[0])
    np.testing.assert_allclose(fr.rpa_from_R_e_b(Reb, fr.llh_to_ecef(llh)), rpa[0], atol=1e-12)


def test_quaternion_round_trip():
    rng = np.random.default_rng(3)
    R = fr.R_n_b_from_rpa(rng.uniform(-1, 1, 10), rng.uniform(-1, 1, 10), rng.uniform(0, 6, 10))
    q = fr.quat_from_dcm(R)
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(fr.dcm_from_quat(q), R, atol=1e-14)
    np.testing.assert_allclose(fr.quat_from_dcm(np.eye(3)), [1, 0, 0, 0], atol=1e-15)
