"""The violation test of strategy 5 and its counts (`vehnav.models.violation`)."""

from types import SimpleNamespace

import numpy as np

from vehnav.models.violation import Rejections, rows_that_hold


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
    assert s["outages"][0] == {"epochs": 2, "rejected": {"lateral": 1, "forward": 1, "vertical": 1}}
    assert s["outages"][1] == {"epochs": 1, "rejected": {"lateral": 0, "forward": 0, "vertical": 0}}
