"""A drive split at its IMU gaps and the parts' solutions joined (`vehnav.segments`)."""

import dataclasses

import numpy as np

from vehnav import segments
from vehnav.drive import Drive, ImuStream, WheelStream
from vehnav.solution import Solution


def _drive_with_gap():
    t = np.r_[np.arange(0.0, 10.0, 0.01), np.arange(12.0, 20.0, 0.01)] + 1e9
    imu = ImuStream(t, np.zeros((t.size, 3)), np.tile([0.0, 0.0, 9.8], (t.size, 1)))
    tw = np.arange(0.05, 20.0, 0.05) + 1e9
    wheels = WheelStream(tw, np.ones((tw.size, 4)))
    return Drive(config=None, imu=imu, wheels=wheels)


def test_gaps_found_and_the_drive_split_at_them():
    d = _drive_with_gap()
    gaps = segments.imu_gaps(d)
    assert len(gaps) == 1 and abs(gaps[0][1] - gaps[0][0] - 2.01) < 1e-6
    a, b = segments.split(d, gaps)
    assert a.imu.t_gps_s[-1] == gaps[0][0] and b.imu.t_gps_s[0] == gaps[0][1]
    assert a.imu.t_gps_s.size + b.imu.t_gps_s.size == d.imu.t_gps_s.size
    # the other streams cut to each part's span: no wheel sample inside the gap kept
    assert a.wheels.t_gps_s[-1] <= gaps[0][0] and b.wheels.t_gps_s[0] >= gaps[0][1]
    assert segments.imu_gaps(a) == [] and segments.imu_gaps(b) == []


def test_join_keeps_every_row_and_numbers_the_parts():
    def sol(t0, n):
        t = t0 + np.arange(n, dtype=float)
        return Solution(t, np.ones((n, 3)) * t0, np.zeros((n, 3)), np.tile([1.0, 0, 0, 0], (n, 1)),
                        np.ones((n, 3)), np.ones((n, 3)), np.ones((n, 3)), {"wss_scale": np.full(n, t0)},
                        {"wss_scale": np.ones(n)}, {"fix": np.full(n, 2.0)})
    j = segments.join([sol(0.0, 3), sol(10.0, 2)])
    assert j.t_gps_s.tolist() == [0.0, 1.0, 2.0, 10.0, 11.0]
    assert j.status["part"].tolist() == [1, 1, 1, 2, 2]
    assert j.calibration["wss_scale"].tolist() == [0, 0, 0, 10, 10]
    assert j.r_e[3, 0] == 10.0 and dataclasses.is_dataclass(j)


def test_join_keeps_a_column_one_part_lacks_as_nan(caplog):
    """A calibration column estimated in one part only is kept, NaN in the other, and named."""
    from vehnav import segments
    from vehnav.solution import Solution

    def sol(t0, cal):
        n = 3
        t = t0 + np.arange(n, dtype=float)
        z = np.zeros((n, 3))
        q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        return Solution(t, z, z, q, z + 1, z + 1, z + 1, {k: np.full(n, v) for k, v in cal.items()},
                        {k: np.full(n, 0.1) for k in cal}, {"fix": np.ones(n)}, label="ekf-s1")

    with caplog.at_level("WARNING"):
        j = segments.join([sol(0.0, {"wss_scale": 1.0}), sol(10.0, {})])
    np.testing.assert_array_equal(j.calibration["wss_scale"][:3], 1.0)
    assert np.isnan(j.calibration["wss_scale"][3:]).all()
    assert "wss_scale" in caplog.text and "part(s) 2" in caplog.text
    np.testing.assert_array_equal(j.status["part"], [1, 1, 1, 2, 2, 2])
