"""The checks against the drive's own GNSS (`vehnav.io.gnss_plausibility`): no false alarm
(no error, no warning) on clean simulated drives of held-out seeds (straight, turning, parked,
the paper's start), the lag fit on a known delay, and each check on a bad copy (the fault
table, `tests/faults`, runs them through ``vehnav solve``)."""

import logging
import shutil

import numpy as np
import pytest

from tests.faults import catalogue as C
from vehnav.config import ConfigError
from vehnav.io import gnss_plausibility as G
from vehnav.io.csvtable import DriveFormatError
from vehnav.io.drive_dir import read_drive
from vehnav.sim.scenario import Phase, Scenario
from vehnav.sim.simulate import simulate

LOGGER = "vehnav.io.gnss_plausibility"


def _quiet(root, caplog):
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        G.check_gnss(read_drive(root, with_truth=False))
    assert not [r for r in caplog.records if r.name == LOGGER], caplog.text


@pytest.mark.parametrize("scenario, seed, duration", [("straight", 11, None), ("circle", 12, None),
                                                      ("figure_eight", 13, None), ("stop_and_go", 14, None),
                                                      ("paper", 15, 240.0)])
def test_no_false_alarm_on_clean_drives(tmp_path, caplog, scenario, seed, duration):
    _quiet(simulate(tmp_path / "d", scenario, seed=seed, duration_s=duration).out_dir, caplog)


def test_no_false_alarm_on_a_parked_drive(tmp_path, caplog):
    sc = Scenario(name="parked", phases=[Phase(90.0, label="parked")])
    _quiet(simulate(tmp_path / "d", sc, seed=16).out_dir, caplog)


def test_fit_lag_finds_a_known_delay():
    t = np.arange(0.0, 200.0, 0.01) + 0.01
    x = np.sin(0.3 * t) + 0.5 * np.sin(1.1 * t)             # a sensor rate, interval averages ~ point values
    tg = np.arange(5.0, 195.0, 1.0)
    yg = np.sin(0.3 * (tg - 2.5)) + 0.5 * np.sin(1.1 * (tg - 2.5))   # the GNSS sees it 2.5 s later
    fit = G.fit_lag(t, 3.0 * x, tg, yg, half_s=0.05)
    assert abs(fit.lag_s - (-2.5)) < 0.03 and abs(fit.scale - 3.0) < 0.05 and fit.misfit < 1e-3
    assert fit.misfit_at_0 > 0.1


def test_window_mean_of_interval_averages():
    t = np.arange(1, 101) * 0.01                             # samples over (0, 1]
    x = np.arange(1, 101, dtype=float)
    m = G.window_mean(t, x, np.array([0.5, 5.0]), 0.25)      # (0.25, 0.75]: samples 26..75
    assert m[0] == pytest.approx(np.mean(np.arange(26, 76))) and np.isnan(m[1])


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    from tests.faults.harness import clean_drive

    return clean_drive(tmp_path_factory.mktemp("gp") / "d", seed=17)


def _copy(clean, tmp_path):
    return shutil.copytree(clean, tmp_path / "d")


def test_base_a_few_tens_of_metres_off_is_a_warning_with_the_number(clean, tmp_path, caplog):
    root = _copy(clean, tmp_path)
    b = C.toml_vector(root / "drive.toml", "base_ecef_m")
    C.set_toml_vector(root / "drive.toml", "base_ecef_m", b + [40.0, 0.0, 0.0])
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        G.check_gnss(read_drive(root, with_truth=False))
    msgs = [r.getMessage() for r in caplog.records if r.name == LOGGER]
    assert len(msgs) == 1 and "base_ecef_m" in msgs[0] and " m from the code (SPP) solution" in msgs[0]


def test_base_km_off_is_an_error_naming_the_key_and_line(clean, tmp_path):
    root = _copy(clean, tmp_path)
    C.base_km(root)
    with pytest.raises(ConfigError, match=r"drive.toml, line \d+: \[gnss\] key 'base_ecef_m' is 2000\.\d m"):
        G.check_gnss(read_drive(root, with_truth=False))


@pytest.mark.parametrize("fault, pattern", [
    ("swap_rinex", r"base moves.*swapped"),
    ("csv_in_utc", r"1[78]\.\d\d s early.*UTC"),
    ("imu_offset_2s", r"[12]\.\d\d s late"),
    ("gyro_x_sign", r"wrong sign"),
    ("wheels_all_zero", r"every wheel reads below 5 %"),
    ("wheels_kmh", r"km/h"),
])
def test_each_check_fires_on_its_fault(clean, tmp_path, fault, pattern):
    root = _copy(clean, tmp_path)
    C.FAULTS[fault](root)
    with pytest.raises(DriveFormatError, match=pattern):
        G.check_gnss(read_drive(root, with_truth=False))


def test_a_sub_second_offset_is_a_warning(clean, tmp_path, caplog):
    root = _copy(clean, tmp_path)
    for name in ("imu.csv", "wheels.csv", "glyrs.csv"):
        C.edit_csv(root / name, lambda tab: tab.__setitem__("t_gps_s", tab["t_gps_s"] + 0.6))
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        G.check_gnss(read_drive(root, with_truth=False))
    msgs = [r.getMessage() for r in caplog.records if r.name == LOGGER]
    assert msgs and all("late against the RINEX" in m for m in msgs), msgs
