import math

import pytest

from vehnav import config as c


def test_example_round_trips_and_converts_units():
    cfg = c.parse_config(c.example_toml())
    assert cfg == c.paper_config()
    assert cfg.imu.gyro_bias_sigma_radps == pytest.approx(math.radians(1.0) / 3600.0, rel=1e-15)
    assert cfg.imu.gyro_arw_rad_per_sqrt_s == pytest.approx(math.radians(0.125) / 60.0, rel=1e-15)
    assert cfg.imu.acc_bias_sigma_mps2 == pytest.approx(9.80665e-3, rel=1e-15)
    assert cfg.glyrs.yrs_sigma_radps == pytest.approx(math.radians(0.408), rel=1e-15)
    assert c.parse_config(c.dump_config(cfg)) == cfg


@pytest.mark.parametrize("edit, fragment", [
    (lambda t: t.replace("gyro_bias_tau_s", "gyro_bias_tau"), "[imu] unknown key 'gyro_bias_tau' (did you mean 'gyro_bias_tau_s'?)"),
    (lambda t: t.replace("acc_bias_tau_s = 3600.0\n", ""), "[imu] missing key 'acc_bias_tau_s' (expected float, s)"),
    (lambda t: t.replace("[glyrs]", "[glyr]"), "unknown table [glyr] (did you mean [glyrs]?)"),
    (lambda t: t.replace("rate_hz = 100.0", "rate_hz = true"), "key 'rate_hz' must be a number (Hz), got bool True"),
    (lambda t: t.replace("rate_hz = 100.0", "rate_hz = -1.0"), "key 'rate_hz' must be > 0"),
    (lambda t: t.replace("imu = true", "imu = 1"), "[sensors] key 'imu' must be true or false"),
    (lambda t: t + "\n[[outage]]\nstart_gps_s = 10.0\nend_gps_s = 5.0\n", "[outage] #1 end_gps_s (5.0) must be after"),
    (lambda t: t.replace("[wheels]", "[ignored]"), "unknown table [ignored]"),
])
def test_errors_name_key_and_expectation(edit, fragment):
    with pytest.raises(c.ConfigError) as ei:
        c.parse_config(edit(c.example_toml()), "x/drive.toml")
    assert fragment in str(ei.value)
    assert str(ei.value).startswith("x/drive.toml")


def test_declared_sensor_needs_its_table():
    t = c.example_toml()
    start = t.index("[wheels]")
    end = t.index("[gnss]")
    with pytest.raises(c.ConfigError, match=r"\[sensors\] wheels = true but the table \[wheels\] is missing"):
        c.parse_config(t[:start] + t[end:])


def test_line_number_of_bad_key():
    t = c.example_toml().replace("sigma_mps = 0.05", "sigma_mps = [1, 2]")
    line = next(i for i, l in enumerate(t.split("\n"), 1) if l.startswith("sigma_mps"))
    with pytest.raises(c.ConfigError, match=f"line {line}: \\[wheels\\] key 'sigma_mps'"):
        c.parse_config(t)
