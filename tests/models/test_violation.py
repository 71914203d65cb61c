"""The violation test of strategy 5 and its counts (`vehnav.models.violation`)."""

from types import SimpleNamespace

import numpy as np

from vehnav.models.violation import Rejections, rows_that_hold, standstill_holds


def test_a_row_beyond_the_gate_of_its_innovation_sigma_is_violated():
    J = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    C = np.diag([0.09, 0.04])                   # innovation variances 0.09 + 0.01, 0.16 + 0.01, 0.13 + 0.01
    R = np.array([0.01, 0.01, 0.01])
    sd = np.sqrt(np.array([0.10, 0.17, 0.14]))
    z = np.array([4.9, 5.1, -4.0]) * sd
    assert rows_that_hold(z, J, C, R, 5.0).tolist() == [True, False, True]
    assert rows_that_hold(z, J, C, R, 3.0).tolist() == [False, False, False]
    # the full covariance counts: a correlation that cancels the two states' errors
    C_corr = np.array([[0.09, -0.06], [-0.06, 0.04]])
    var3 = np.array([1.0, 1.0]) @ C_corr @ np.array([1.0, 1.0]) + 0.01
    assert rows_that_hold(np.array([0.0, 0.0, 5.01 * np.sqrt(var3)]), J, C_corr, R, 5.0)[2] == False  # noqa: E712


def test_rejections_counted_over_the_drive_and_per_outage():
    outages = [SimpleNamespace(start_gps_s=10.0, end_gps_s=20.0), SimpleNamespace(start_gps_s=30.0, end_gps_s=40.0)]
    r = Rejections(outages)
    for t, rej in ((5.0, (True, False, False)), (10.0, (True, True, False)), (19.5, (False, False, True)),
                   (20.0, (True, False, False)), (35.0, (False, False, False))):
        r.add(t, rej)
    s = r.summary()
    assert s["epochs"] == 5
    assert s["rejected"] == {"lateral": 3, "forward": 1, "vertical": 1}
    assert s["outages"][0] == {"epochs": 2, "rejected": {"lateral": 1, "forward": 1, "vertical": 1},
                               "standstill_refused": 0}
    assert s["outages"][1] == {"epochs": 1, "rejected": {"lateral": 0, "forward": 0, "vertical": 0},
                               "standstill_refused": 0}
    assert s["standstill_refused"] == 0


def test_refused_standstills_counted_apart_over_the_drive_and_per_outage():
    outages = [SimpleNamespace(start_gps_s=10.0, end_gps_s=20.0)]
    r = Rejections(outages)
    for t in (5.0, 12.0, 13.0, 20.0):
        r.refuse_standstill(t)
    s = r.summary()
    assert s["standstill_refused"] == 4 and s["outages"][0]["standstill_refused"] == 2
    assert s["epochs"] == 0 and s["rejected"] == {"lateral": 0, "forward": 0, "vertical": 0}


def test_a_standstill_holds_only_when_every_zero_velocity_row_does():
    """At rest the prediction's rear-axle velocity is ~0: a standstill. Moving at 12 m/s
    with the wheels at 0 (a lock), the forward row fails: not a standstill; a lateral row
    alone beyond its gate is enough too."""
    J = np.eye(3)
    C = np.diag([0.01, 0.01, 0.01]) ** 2            # the prediction: 1 cm/s per axis
    R = np.array([0.1, 0.02, 0.1]) ** 2
    assert standstill_holds(np.array([0.003, -0.01, 0.002]), J, C, R, 5.0)
    assert not standstill_holds(np.array([0.0, -12.0, 0.0]), J, C, R, 5.0)
    assert not standstill_holds(np.array([0.6, 0.0, 0.0]), J, C, R, 5.0)          # 6.0 sigma
    assert standstill_holds(np.array([0.49, 0.0, 0.0]), J, C, R, 5.0)             # 4.9 sigma
    # an uncertain prediction (long outage, 1 m/s) cannot tell 0.3 m/s from rest
    assert standstill_holds(np.array([0.0, -0.3, 0.0]), J, np.eye(3), R, 5.0)
