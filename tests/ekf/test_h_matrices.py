"""Every H equals the numerical derivative of its measurement model, evaluated at the true
state ``retract(x_hat, dx)``, with respect to the error state dx (central differences).

Convention (`vehnav.ekf.state`): ``z = y - h(x_hat) = H dx``; for the residual-form models
(eqs (21), (24): ``r(x) = 0`` at the truth) ``h = -r``.
"""

import numpy as np
import pytest

from vehnav import frames

from vehnav.sim import car_drive as cd
from vehnav.config import paper_config
from vehnav.ekf import state as S
from vehnav.ekf.dd_updates import dd_range_model, dd_rate_model
from vehnav.ekf.filter import ErrorStateEKF
from vehnav.ins.strapdown import NavState
from vehnav.ekf.updates import VehicleUpdater
from vehnav.models import glyrs as G

# steps per state block: position 1e-2 m... (ranges are 2e7 m: round-off needs large steps)
STEP = np.r_[np.full(3, 1e-2), np.full(3, 1e-3), np.full(3, 1e-6), np.full(3, 1e-4), np.full(3, 1e-6),
             1e-5, np.full(3, 1e-6), 1e-6, np.full(2, 1e-5), np.full(3, 1e-6)]

# ranges of 2e7 m: larger steps for the range models (round-off ~ 1e-8 m)
STEP_RANGE = np.r_[np.full(3, 1.0), np.full(3, 0.1), np.full(3, 1e-3), np.full(3, 1e-3), np.full(3, 1e-3)]


def _estimate(rng, strategy=4):
    R, v, r, _, _ = cd.truth(cd.Profile(), np.array([45.0]), paper_config().wheels.rear_axle_lever_b_m)
    est = S.Estimate(NavState(cd.T_GPS0 + 45.0, R[0], v[0] + rng.normal(0, 0.3, 3), r[0]))
    est.acc_bias_mps2 = rng.normal(0, 0.01, 3)
    est.gyro_bias_radps = rng.normal(0, 1e-4, 3)
    if strategy > 1:
        est.wss_scale = 1.0 + rng.normal(0, 0.02)
        est.bv_rad = rng.normal(0, 0.03, 3)
        est.yrs_bias_radps = rng.normal(0, 0.003)
        est.gl_bias_mps2 = rng.normal(0, 0.05, 2)
        est.bgy_rad = rng.normal(0, 0.03, 3)
    return est


def _numerical(h, est, nb, n, steps=STEP):
    cols = []
    for j in range(n):
        d = np.zeros(n)
        step = steps[j] if j < nb else 1e-3
        d[j] = step
        hp = h(S.retract(est, d, nb))
        d[j] = -step
        hm = h(S.retract(est, d, nb))
        cols.append((hp - hm) / (2 * step))
    return np.column_stack(cols)


def _check(H, Hn, rel=1e-5, abs_=1e-9):
    err = np.abs(H - Hn)
    scale = np.max(np.abs(Hn), axis=0, keepdims=True)
    assert np.all(err <= rel * scale + abs_), (np.max(err / (scale + 1e-30)), np.argmax(np.max(err / (scale + 1e-30), axis=0)))


@pytest.fixture(scope="module")
def epoch():
    _, gnss, _ = cd.make_drive(seed=4, duration_s=50.0)
    return gnss.epochs[44], gnss.base_r_e


def test_dd_range_and_phase_H(epoch):
    ep, base = epoch
    rng = np.random.default_rng(0)
    est = _estimate(rng, 1)
    n_amb = ep.all_sats.size
    est.amb_cyc = rng.normal(0, 100, n_amb)
    nb, n = 15, 15 + n_amb
    lever = np.array([0.1, 0.4, 1.2])
    lam = ep.wavelength_m["L1"]
    A = np.zeros((ep.D.shape[0], n))
    A[:, nb:] = ep.D

    def h(e):
        rho, _ = dd_range_model(e, ep, lever, base, n, dt_s=0.02)
        return rho + lam * A[:, nb:] @ e.amb_cyc

    _, Hpos = dd_range_model(est, ep, lever, base, n, dt_s=0.02)
    H = Hpos - lam * A
    Hn = _numerical(h, est, nb, n, STEP_RANGE)
    _check(H, Hn, rel=1e-5, abs_=1e-7)
    assert np.max(np.abs(H[:, S.EPS])) > 0.1          # lever-arm term present


def test_dd_rate_H(epoch):
    ep, base = epoch
    rng = np.random.default_rng(1)
    est = _estimate(rng, 1)
    nb = n = 15
    lever = np.array([0.1, 0.4, 1.2])
    w_raw = np.array([0.05, -0.1, 0.3])
    h = lambda e: dd_rate_model(e, ep, lever, base, w_raw, n)[0]
    H = dd_rate_model(est, ep, lever, base, w_raw, n)[1]
    Hn = _numerical(h, est, nb, n, STEP_RANGE)
    _check(H, Hn, rel=1e-5, abs_=1e-9)
    assert np.max(np.abs(H[:, S.R_])) > 1e-5          # line-of-sight change
    assert np.max(np.abs(H[:, S.BG])) > 0.1 and np.max(np.abs(H[:, S.EPS])) > 0.05


def _updater(est, strategy, **vehicle_options):
    from vehnav.options import VehicleOptions

    cfg = paper_config()
    kf = ErrorStateEKF(cfg, strategy, est, np.full(25, 1e-4))
    return kf, VehicleUpdater(kf, cfg, strategy, VehicleOptions(**vehicle_options))


@pytest.mark.parametrize("case_strategy", [2, 4])
def test_wss_H_eq24(case_strategy):
    rng = np.random.default_rng(2)
    est = _estimate(rng)
    kf, vu = _updater(est, case_strategy)
    w_raw = np.array([0.02, -0.05, 0.4])
    V_WSS = np.array([0.3, 11.0, 0.0])
    h = lambda e: -vu.wss_residual(e, V_WSS, w_raw)[0]
    z, J = vu.wss_residual(est, V_WSS, w_raw)
    H = np.zeros((3, 25))
    H[:, S.S_] = J["S"]
    H[:, S.V_] = J["v_e"]
    H[:, S.EPS] = J["eps_e"]
    H[:, S.BV] = J["angles_bv"]
    H[:, S.BG] = J["omega_eb_b"]
    H[:, S.EPS] -= J["omega_eb_b"] @ est.nav.R_e_b.T @ frames.skew(frames.earth_rate_e())
    Hn = _numerical(h, est, 25, 25)
    _check(H, Hn, rel=1e-5, abs_=1e-7)
    # the design the updater actually uses is this one
    kf.last_gyro_raw_radps = w_raw
    assert np.abs(H[:, S.S_]).max() > 10 and np.abs(H[:, S.BV]).max() > 5


def _tied_V0(vu, est, h):
    """``h`` with eq (16)'s V0 carrying the error of the state it is evaluated at
    (`vehnav.options.VehicleOptions.v0_mode` "tied": V0's error is the error state's own): V0_b moves
    with the state as the velocity of the GL/YRS point does."""
    V0_hat = vu.V0_b.copy()
    V0_fun = lambda e: G.predicted_velocity_gy(np.zeros(3), e.nav.R_e_b, e.nav.v_e,
                                               vu._w_eb(e, vu.kf.last_gyro_raw_radps), vu.lever_gy_b)
    ref = V0_fun(est)

    def h_tied(e):
        vu.V0_b = V0_hat + (V0_fun(e) - ref)
        try:
            return h(e)
        finally:
            vu.V0_b = V0_hat
    return h_tied


@pytest.mark.parametrize("v0_mode", ["paper", "tied"])
def test_glyrs_H_eq21(v0_mode):
    rng = np.random.default_rng(3)
    est = _estimate(rng)
    kf, vu = _updater(est, 3, v0_mode=v0_mode)
    vu.start_interval()
    vu.V0_b = vu.V0_b + np.array([0.4, -0.8, 0.0])     # V0 (in b) from an earlier state
    f_gy = G.specific_force_gy(rng.normal(0, 1, 20), rng.normal(0, 1, 20))
    gamma = 0.2 + rng.normal(0, 0.05, 20)
    kf.last_gyro_raw_radps = np.array([0.05, -0.08, 0.3])
    assert vu.lever_gy_b is not None                  # the GL/YRS lever arm is in the model
    z, H, R = vu.glyrs_design(f_gy, gamma, 1.0)
    h = lambda e: -vu.glyrs_residual(e, f_gy, gamma, 1.0, kf.last_gyro_raw_radps)[0]
    if v0_mode == "tied":
        h = _tied_V0(vu, est, h)
    Hn = _numerical(h, est, 25, 25)
    _check(H, Hn, rel=1e-5, abs_=1e-8)
    assert np.abs(H[:, S.BGL]).max() > 0.5 and np.abs(H[:, S.DYAW]).max() > 1.0
    # lever-arm rate term (tied: V0's lever term shares the gyro bias error, part cancels)
    assert np.abs(H[:, S.BG]).max() > (0.3 if v0_mode == "paper" else 0.1)
    if v0_mode == "tied":   # the velocity error cancels between V0 and eq (17) up to w dt
        assert np.abs(H[:2, S.V_]).max() < 0.3
    else:
        assert np.abs(H[:2, S.V_]).max() > 0.9
    assert np.all(np.linalg.eigvalsh(R) > 0)


def test_glyrs_H_eq21_misalignment_enters_V0_and_eq17():
    """The b-GY misalignment is one random constant: V0 of eq (16) (rotated into GY with
    it) and eq (17) share its error. With V0 held fixed instead, the eq (21) design matrix
    has the -V^GY eps^{b-GY} term of eq (20) alone: the b-GY heading column is ~|V| when the
    residual does not depend on it to first order (numbers at 12 m/s)."""
    rng = np.random.default_rng(4)
    est = _estimate(rng)
    kf, vu = _updater(est, 2)
    vu.start_interval()                                  # V0 from this very state
    f_gy = G.specific_force_gy(np.zeros(20), np.zeros(20))
    gamma = np.zeros(20)
    kf.last_gyro_raw_radps = np.zeros(3)
    z, H, R = vu.glyrs_design(f_gy, gamma, 1.0)
    h = _tied_V0(vu, est, lambda e: -vu.glyrs_residual(e, f_gy, gamma, 1.0, kf.last_gyro_raw_radps)[0])
    Hn = _numerical(h, est, 25, 25)
    _check(H[:, S.BGY], Hn[:, S.BGY], rel=1e-5, abs_=1e-8)
    # the heading misalignment is seen only through gravity and the (here zero) inputs
    assert np.abs(H[:2, S.BGY][:, 2]).max() < 0.05 * np.linalg.norm(est.nav.v_e)


def _with_glyrs_interval(strategy, rng):
    est = _estimate(rng)
    kf, vu = _updater(est, strategy)
    kf.last_gyro_raw_radps = np.array([0.01, -0.02, 0.25])
    vu.start_interval()
    vu.V0_b = vu.V0_b + np.array([0.3, -0.5, 0.0])
    f_gy = G.specific_force_gy(rng.normal(0, 1, 20), rng.normal(0, 1, 20))
    gamma = 0.15 + rng.normal(0, 0.05, 20)
    vu.last = {"f_gy": f_gy, "gamma_samples": gamma, "dt_s": 1.0, "cov_V_GY": 0.01 * np.eye(3),
               "cov_V_GY_sensor": 0.005 * np.eye(3), "gamma_meas": float(gamma[-1])}
    return est, kf, vu


@pytest.mark.parametrize("strategy", [3, 4])
def test_wss_H_eq24_cases_II_III_V_WSS_follows_the_misalignments(strategy):
    """Cases II and III compute V_WSS from the estimated misalignments (eqs (10)(11)):
    the b-v and b-GY columns of eq (24)'s design matrix are the derivatives of
    ``S V_WSS(x) - R_v_b R_b_e v`` with V_WSS recomputed at the perturbed state."""
    rng = np.random.default_rng(5)
    est, kf, vu = _with_glyrs_interval(strategy, rng)
    v_wss = 12.0
    V_WSS, _, _, dV = vu.wss_vector(v_wss, est)

    h = _tied_V0(vu, est, lambda e: -vu.wss_residual(e, vu.wss_vector(v_wss, e)[0], kf.last_gyro_raw_radps)[0])
    Hn = _numerical(h, est, 25, 25)
    z, J = vu.wss_residual(est, V_WSS, kf.last_gyro_raw_radps)
    H_bv = J["angles_bv"] + J["V_WSS"] @ dV[:, :3]
    H_bgy = J["V_WSS"] @ dV[:, 3:6]
    _check(H_bv, Hn[:, S.BV], rel=1e-5, abs_=1e-7)
    _check(H_bgy, Hn[:, S.BGY], rel=1e-5, abs_=1e-7)
    # and the whole design matrix the update uses (V_WSS through V0 in the INS columns)
    H = np.zeros((3, 25))
    H[:, S.S_] = J["S"]
    H[:, S.V_] = J["v_e"]
    H[:, S.EPS] = J["eps_e"] - J["omega_eb_b"] @ est.nav.R_e_b.T @ frames.skew(frames.earth_rate_e())
    H[:, S.BG] = J["omega_eb_b"]
    H[:, :15] += J["V_WSS"] @ dV[:, 6:21]
    H[:, S.BV], H[:, S.BGY] = H_bv, H_bgy
    # eq (16)'s GL/YRS biases enter V_WSS (and beta through gamma = gamma_meas - d_yaw)
    H[:, S.BGL] = J["V_WSS"] @ dV[:, 21:23]
    H[:, S.DYAW] = J["V_WSS"] @ dV[:, 23]
    cols = np.r_[0:15, S.S_, S.DYAW, S.BGL]
    _check(H[:, cols], Hn[:, cols], rel=1e-5, abs_=1e-7)
    assert np.abs(H[:, [S.DYAW, S.BGL.start]]).max() > 1e-3        # the columns are not empty
    # the lateral row hardly depends on the b-v heading (it cancels between eq (10) and
    # eq (22)); eq (24) with V_WSS fixed gives ~|V| there
    assert abs(H_bv[0, 2]) < 0.1 * abs(J["angles_bv"][0, 2])


def test_V0_follows_feedback_inside_the_interval():
    """``v0_mode`` "tied": a correction applied between the start of the eq (16) interval and
    the GL/YRS update (the GNSS update at the same epoch) corrects V0 as well, so V0 stays
    the integrated system's best velocity of the GL/YRS point at the interval start."""
    rng = np.random.default_rng(6)
    est = _estimate(rng)
    kf, vu = _updater(est, 3, v0_mode="tied")
    kf.last_gyro_raw_radps = np.array([0.01, -0.02, 0.25])
    vu.start_interval()
    V0_before = vu.V0_b.copy()
    dx = np.zeros(25)
    dx[S.V_] = [0.2, -0.1, 0.05]
    kf.feedback(dx)
    # the GL/YRS point's velocity in b at the corrected estimate
    V0_now = G.predicted_velocity_gy(np.zeros(3), kf.est.nav.R_e_b, kf.est.nav.v_e,
                                     vu._w_eb(kf.est, kf.last_gyro_raw_radps), vu.lever_gy_b)
    np.testing.assert_allclose(vu.V0_b, V0_now, atol=1e-12)
    assert np.linalg.norm(vu.V0_b - V0_before) > 0.2


@pytest.mark.parametrize("strategy", [3, 4])
def test_cases_2_and_3_hold_the_unobservable_bv_heading(strategy):
    """Strategies 3 and 4 (cases II, III): the WSS update leaves the b-v heading
    misalignment and its variance alone (`vehnav.options.VehicleOptions`
    ``case2_hold_bv_heading``, ``case3_hold_bv_heading``); the other b-v angles and the scale are updated."""
    rng = np.random.default_rng(8)
    est, kf, vu = _with_glyrs_interval(strategy, rng)
    kf.P = np.diag(np.r_[np.full(15, 1e-4), 1e-4, np.full(3, 3e-3), np.full(6, 1e-4)])
    g0, P0 = float(kf.est.bv_rad[2]), kf.P[S.BV.start + 2, S.BV.start + 2]
    a0 = kf.est.bv_rad[:2].copy()
    vu.wss_update(12.3, 12.5)
    assert kf.est.bv_rad[2] == g0 and kf.P[S.BV.start + 2, S.BV.start + 2] == P0
    assert np.abs(kf.est.bv_rad[:2] - a0).max() > 1e-6


@pytest.mark.parametrize("strategy", [2, 3, 4])
def test_wss_update_at_standstill_is_a_zero_velocity_update(strategy):
    """Both rear wheels read 0: eq (24) updates the INS states only (the graph's
    `zupt_factor`); S, the misalignments and the GL/YRS biases do not move, and in case III
    the lateral variance (eq (29): 0 at v = beta = 0) is floored at the wheel-speed variance."""
    rng = np.random.default_rng(8)
    est, kf, vu = _with_glyrs_interval(strategy, rng)
    kf.est.nav.v_e = kf.est.nav.R_e_b @ np.array([0.003, -0.002, 0.001])   # ~at rest, not exactly
    seen = {}
    upd = kf.update

    def spy(z, H, R):
        seen.update(z=z, H=H, R=R)
        return upd(z, H, R)

    kf.update = spy
    cal = np.r_[S.S_, S.BV.start:S.BV.stop, S.DYAW, S.BGL.start:S.BGL.stop, S.BGY.start:S.BGY.stop]
    before = kf.est.wss_scale, kf.est.bv_rad.copy(), kf.est.bgy_rad.copy()
    vu.wss_update(0.0, 0.0)
    assert np.all(seen["H"][:, cal] == 0.0)
    assert np.abs(seen["H"][:, S.V_]).max() > 0.5                # velocity observed
    assert kf.est.wss_scale == before[0]
    np.testing.assert_array_equal(kf.est.bv_rad, before[1])
    np.testing.assert_array_equal(kf.est.bgy_rad, before[2])
    if strategy == 4:
        assert seen["R"][0, 0] >= vu.var_wss


def test_first_float_epoch_uses_the_code_once(epoch):
    """One DD epoch from a prior with new (float) ambiguities: at a single epoch the phase
    with free ambiguities carries no position information, so the position after the code
    and phase updates equals that after the code update alone. The new ambiguity states
    start diffuse (`AmbiguityOptions.new_amb_sigma_cyc`); a code-minus-phase prior (the epoch's code again,
    without its DD correlation) moved it by decimetres to metres."""
    from vehnav.ekf.dd_updates import DDProcessor, dd_range_model
    from vehnav.gnss.dd import stacked_covariance

    ep, base = epoch
    cfg = paper_config()
    R, v, r, _, _ = cd.truth(cd.Profile(), np.array([ep.t_gps_s - cd.T_GPS0]), cfg.wheels.rear_axle_lever_b_m)

    def filt():
        est = S.Estimate(NavState(ep.t_gps_s, R[0], v[0], r[0] + np.array([2.0, -1.5, 1.0])))
        P0 = np.r_[np.full(3, 10.0**2), np.full(3, 0.1**2), np.full(3, 1e-3**2), np.full(3, 1e-3**2),
                   np.full(3, 1e-5**2)]
        kf = ErrorStateEKF(cfg, 1, est, P0)
        kf.last_gyro_raw_radps = np.zeros(3)
        return kf, DDProcessor(kf, cfg.gnss.antenna_lever_b_m, base, use_doppler=False)

    kf, ddp = filt()
    ddp.process(ep, fix=False)
    r_both = kf.est.nav.r_e.copy()
    kf2, ddp2 = filt()
    freqs = [f for f in ddp2.freqs if f in ep.dd_phase_m]
    rho, Hpos = dd_range_model(kf2.est, ep, ddp2.lever_b, base, kf2.n, 0.0)
    kf2.update(np.concatenate([ep.dd_code_m[f] - rho for f in freqs]), np.vstack([Hpos] * len(freqs)),
               stacked_covariance(ep, "code", freqs))
    r_code = kf2.est.nav.r_e
    d = np.linalg.norm(r_both - r_code)
    print(f"code+phase vs code-only position after one float epoch: {d * 1000:.2f} mm "
          f"(moved {np.linalg.norm(r_code - r[0] - [2.0, -1.5, 1.0]):.2f} m by the code)")
    assert d < 0.01


def test_adaptive_H_slip_compliant_case_one():
    """Strategy 5 (`vehnav.ekf.adaptive`): H of the three slip-compliant rows, including the
    compliance columns and the b-v angles' rotation of f^b, in traction and in braking."""
    from vehnav.ekf.adaptive import AdaptiveVehicleUpdater

    for f_y in (1.4, -2.1):
        rng = np.random.default_rng(5)
        est = _estimate(rng)
        est.slip_k = np.array([-0.005, 0.012, 0.005]) + rng.normal(0, 0.002, 3)
        cfg = paper_config()
        kf = ErrorStateEKF(cfg, 5, est, np.full(28, 1e-4))
        vu = AdaptiveVehicleUpdater(kf, cfg)
        w_raw, f_b = np.array([0.02, -0.05, 0.4]), np.array([2.5, f_y, 9.8])
        kf.last_gyro_raw_radps, kf.last_f_b_mps2 = w_raw, f_b
        z, H, R = vu.design(11.0)
        h = lambda e: -vu.residual(e, 11.0, w_raw, f_b)[0]
        steps = np.r_[STEP, np.full(3, 1e-5)]
        Hn = _numerical(h, est, 28, 28, steps)
        # every column, the b-v angles' through f^v = R_v_b f^b included (a roll error moves f_x^v by g)
        _check(H, Hn, rel=1e-5, abs_=1e-7)
        assert np.abs(H[:, S.SLIP]).max() > 5            # the compliances are observed through v f
        assert abs(H[0, S.BV.start + 1]) > 0.1            # the roll through k_lat g v (0.5 here)


def test_adaptive_road_load_grows_with_the_wheel_speed():
    """Strategy 5's road load is rolling resistance plus drag, ``c0 + c2 v^2`` with ``v`` the
    wheel speed (`vehnav.models.slip_compliance.road_load_mps2`): at f_y = -0.2 m/s^2 the
    driven wheels still pull at 25 m/s (0.12 + 3e-4 * 625 = 0.31 > 0.2) and brake at 5 m/s
    (0.1275 < 0.2), in the filter and in the graph's factor alike."""
    from vehnav.ekf.adaptive import AdaptiveVehicleUpdater
    from vehnav.factors import slip_wss as fslip
    from vehnav.models import slip_compliance as SC

    rng = np.random.default_rng(7)
    est = _estimate(rng)
    est.slip_k = np.array([-0.005, 0.012, 0.004])
    est.bv_rad = np.zeros(3)                            # f^v = f^b
    cfg = paper_config()
    vu = AdaptiveVehicleUpdater(ErrorStateEKF(cfg, 5, est, np.full(28, 1e-4)), cfg)
    o = vu.opt
    assert (o.slip_road_load_mps2, o.slip_road_drag_per_m) == (0.12, 3e-4)
    w_raw, f_b = np.array([0.0, 0.0, 0.1]), np.array([0.0, -0.2, 9.8])
    f_v = SC.specific_force_v(f_b, est.bv_rad)
    w_eb = vu._w_eb(est, w_raw)
    for v, traction in ((25.0, True), (5.0, False)):
        c = SC.road_load_mps2(o.slip_road_load_mps2, o.slip_road_drag_per_m, v)
        assert (f_v[1] + c > 0) == traction
        z = vu.residual(est, v, w_raw, f_b)[0]
        ref = SC.compliant_residual(est.wss_scale, v, est.slip_k, f_b, est.bv_rad, est.nav.R_e_b, est.nav.v_e, w_eb,
                                    vu.lever_rear_b, c)[0]
        np.testing.assert_allclose(z, ref, rtol=0, atol=1e-12)
        const = SC.compliant_residual(est.wss_scale, v, est.slip_k, f_b, est.bv_rad, est.nav.R_e_b, est.nav.v_e,
                                      w_eb, vu.lever_rear_b, o.slip_road_load_mps2)[0]
        assert abs(z[1] - const[1]) > 1e-4                 # the drag term moved the forward row
        R = est.nav.R_e_b
        zg, _ = fslip.slip_wss_linearized(R, est.nav.v_e, est.wss_scale, est.bv_rad, est.slip_k, v, f_b,
                                          vu.lever_rear_b, w_raw - est.gyro_bias_radps, c, None)
        # the graph's rows with the same load (its forward row is the filter's over S)
        np.testing.assert_allclose(np.abs(zg * [1.0, est.wss_scale, 1.0]), np.abs(ref), rtol=1e-9, atol=1e-12)
