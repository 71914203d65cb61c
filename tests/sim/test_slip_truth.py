"""The slip compliances the tyre model implies (vehnav.sim.slip_truth): the closed form
against a regression of the simulator's own truth on a short scripted drive."""

import dataclasses

import numpy as np
import pytest

from vehnav.sim import slip_truth as st
from vehnav.sim.dynamics import VehicleParams
from vehnav.sim.scenario import Phase, Scenario, build

# steady turns both ways at 12 m/s, then accelerations and brakings of ~1-2 m/s^2, dry road
P = Phase
DRIVE = Scenario(name="slip-check", azimuth_deg=0.0, mu=0.9, phases=[
    P(3.0), P(16.0, speed_mps=12.0),
    P(14.0, turn_deg=120.0, turn_constant_rate=True), P(4.0), P(14.0, turn_deg=-150.0, turn_constant_rate=True),
    P(4.0), P(10.0, speed_mps=4.0), P(8.0, speed_mps=14.0), P(16.0, speed_mps=4.0), P(16.0, speed_mps=14.0),
    P(12.0, speed_mps=0.0), P(3.0)])
# the estimator's regressors are exact for a car without rolling resistance and drag (the
# traction/braking kink then lies at f_y = 0) and without load transfer (cg at axle height)
IDEAL = dataclasses.replace(VehicleParams(), drag_coeff_kgpm=0.0, rolling_resistance=0.0, cg_height_m=0.0)


def _fit(params):
    b = build(DRIVE, params=params)
    t = np.arange(1, int(b.dyn.t_s[-1] * 20.0)) / 20.0          # the wheel epochs, 20 Hz
    return st.drive_fit(params, **st.truth_samples(b, t))


def test_closed_form_of_the_default_car():
    """The docs' numbers: m l_f / (L C_r) = 1600 * 1.2 / (2.8 * 1.4e5) = 4.898e-3 rad per m/s^2,
    reduced by the body roll 1 + g k_phi = 1.1027; L / (K g l_f) = 2.8 / (20 * 9.80665 * 1.2)
    = 1.1897e-2, by the pitch 1 + g k_theta = 1.0599; braking with the rear's 35 %."""
    k = st.closed_form(VehicleParams())
    assert k.lat_rad_per_mps2 == pytest.approx(-4.898e-3 / 1.1027, rel=1e-4)
    assert k.drive_per_mps2 == pytest.approx(1.1897e-2 / 1.0599, rel=1e-4)
    assert k.brake_per_mps2 == pytest.approx(0.35 * k.drive_per_mps2, rel=1e-12)
    off = st.closed_form(VehicleParams(), longitudinal_slip=False)
    assert (off.lat_rad_per_mps2, off.drive_per_mps2, off.brake_per_mps2) == (k.lat_rad_per_mps2, 0.0, 0.0)


def test_closed_form_matches_the_regression_where_the_regressors_hold():
    """On a car whose tyres obey the estimator's regressors, the fit of the simulated truth
    (rear-axle tan(beta_r), kappa_rear on the IMU's f^v, linear range) is the closed form
    within 3 % (measured: 1.6 %, 1.5 %, 0.3 %). Leaving out the body roll would be 10 % off,
    the suspension pitch 6 %, the brake balance a factor 2."""
    fit, cf = _fit(IDEAL), st.closed_form(IDEAL)
    assert fit.lat_rad_per_mps2 == pytest.approx(cf.lat_rad_per_mps2, rel=0.03)
    assert fit.drive_per_mps2 == pytest.approx(cf.drive_per_mps2, rel=0.03)
    assert fit.brake_per_mps2 == pytest.approx(cf.brake_per_mps2, rel=0.03)


def test_resistance_moves_the_braking_kink_off_the_regressors_zero():
    """The default car: rolling resistance and drag put the tyres' traction/braking kink at
    f_y ~ -0.2 m/s^2, so light braking (still traction at the rear) raises the fitted
    k_brake well above the braking tyre's compliance; k_lat and k_drive stay within 5 %."""
    fit, cf = _fit(VehicleParams()), st.closed_form(VehicleParams())
    assert fit.lat_rad_per_mps2 == pytest.approx(cf.lat_rad_per_mps2, rel=0.05)
    assert fit.drive_per_mps2 == pytest.approx(cf.drive_per_mps2, rel=0.05)
    assert fit.brake_per_mps2 > 1.15 * cf.brake_per_mps2


def test_rear_tyre_use_and_the_linear_range():
    p = VehicleParams()
    g = st.G_MPS2
    f = np.array([[0.3 * g, 0.0, g], [0.0, 0.3 * g, g], [0.0, -0.3 * g, g]])
    use = st.rear_tyre_use(p, f, np.full(3, 1.0))
    L = p.wheelbase_m
    assert use == pytest.approx([0.3, 0.3 * L / p.cg_to_front_m, 0.35 * 0.3 * L / p.cg_to_front_m])
    n = 50
    f = np.column_stack([np.zeros(n), np.linspace(0.1, 1.0, n), np.full(n, g)])      # traction only
    args = dict(tan_beta_rear=np.zeros(n), kappa_rear=0.01 * f[:, 1], v_fwd_mps=np.full(n, 10.0), mu=np.ones(n),
                demand_use=np.zeros(n))
    with pytest.raises(ValueError, match="fewer than 10 traction or braking samples"):
        st.drive_fit(p, f + [0.1, 0.0, 0.0], **args)
    k = st.drive_fit(p, f + [0.1, 0.0, 0.0], **args, longitudinal_slip=False)
    assert (k.lat_rad_per_mps2, k.drive_per_mps2, k.brake_per_mps2) == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="fewer than 10 samples with a lateral force"):   # straight (or at rest)
        st.drive_fit(p, f, **args, longitudinal_slip=False)
