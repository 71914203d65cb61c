"""`vehnav.graph.vehicle`: which wheel speed and which cases get a WSS factor."""

from types import SimpleNamespace

import numpy as np

from vehnav.graph.vehicle import VehicleFactors


def _factors(t_wheel, speed_rear, strategy=2, options=None):
    n = t_wheel.size
    sp = np.zeros((n, 4))
    sp[:, 2] = sp[:, 3] = speed_rear
    wheels = SimpleNamespace(t_gps_s=t_wheel, speed_mps=sp)
    cfg = SimpleNamespace(wheels=SimpleNamespace(rear_axle_lever_b_m=(0.0, -1.3, -1.5), mount_rad=(0.0, 0.0, 0.02)),
                          glyrs=SimpleNamespace(lever_b_m=(0.0, 0.3, -1.3)))
    builder = SimpleNamespace(opt=SimpleNamespace(strategy=strategy), imu=SimpleNamespace(t=t_wheel, gyro=np.zeros((n, 3))))
    return VehicleFactors(builder, SimpleNamespace(config=cfg, wheels=wheels, glyrs=None), options)


def test_wheel_speed_is_the_value_at_the_node_time():
    """Wheel samples average (t - dt, t]: under constant acceleration the sample stamped t
    is the speed at t - dt/2; the factor's speed is the one at t (as the filter's)."""
    dt, a = 0.05, 2.0
    t = 100.0 + dt * np.arange(1, 200)
    samples = 5.0 + a * (t - 0.5 * dt - 100.0)         # exact averages of v(t) = 5 + a (t - 100)
    vf = _factors(t, samples)
    for t_node in (101.0, 105.0, 107.35):
        assert abs(vf._v_wss(t_node) - (5.0 + a * (t_node - 100.0))) < 1e-9
    # the old choice (the sample stamped t) was a * dt / 2 = 5 cm/s low here
    i = int(np.argmin(abs(t - 105.0)))
    assert abs(samples[i] - (5.0 + a * 5.0)) > 0.04
    assert vf._v_wss(t[-1] + 1.0) is None


def test_cases_2_and_3_hold_the_bv_heading_at_its_prior_and_case_1_does_not():
    t = 100.0 + 0.05 * np.arange(1, 50)
    assert _factors(t, np.ones(t.size), strategy=3)._held_bv_heading() == 0.02
    assert _factors(t, np.ones(t.size), strategy=4)._held_bv_heading() == 0.02
    assert _factors(t, np.ones(t.size), strategy=2)._held_bv_heading() is None
    # the options estimate it (the batch smoother's case II)
    from vehnav.graph.vehicle import VehicleOptions
    for s, opt in ((3, VehicleOptions(case2_hold_bv_heading=False)), (4, VehicleOptions(case3_hold_bv_heading=False))):
        assert _factors(t, np.ones(t.size), strategy=s, options=opt)._held_bv_heading() is None


def test_vehicle_options_refuse_unknown_choices():
    """A mistyped option is an error naming the option, not silently the other choice."""
    import pytest

    from vehnav.graph.vehicle import VehicleOptions

    with pytest.raises(ValueError, match="glyrs_noise"):
        VehicleOptions(glyrs_noise="whit")
    with pytest.raises(ValueError, match="wss_yaw_rate"):
        VehicleOptions(wss_yaw_rate="mean")
    assert VehicleOptions(glyrs_noise="per_sample", wss_yaw_rate="interval").glyrs_noise == "per_sample"
