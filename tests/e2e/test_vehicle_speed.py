"""One vehicle speed in place of the wheels (``"nhc+speed"``, speed.csv): the simulated
paper drive cut to imu.csv, gnss_fix.csv and speed.csv (the mean of the rear wheels, as a
CAN vehicle speed), its [wheels] table the speed's spec. The speed cuts the filter's
drift through outage 1 (40 s, a launch with rear side slip) below the IMU-only NHC's --
measured (seed 4): filter 1.10 -> 0.25 m, incremental 1.01 -> 0.23 m, batch maximum
0.14 m -- the WSS scale is estimated, and a drive without speed.csv gets the error that
names it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import vehnav
from tests.helpers.loose_sim import cut_drive
from vehnav.config import load_config
from vehnav.eval.metrics import summarize
from vehnav.io.csvtable import write_table
from vehnav.io.drive_dir import SPEED_COLUMNS, read_drive, read_truth, read_wheels


@pytest.fixture(scope="module")
def speed_drive(tmp_path_factory):
    from vehnav.sim.simulate import simulate_paper

    root = tmp_path_factory.mktemp("sim") / "speed"
    simulate_paper(root, seed=4, duration_s=360.0)
    cfg = load_config(root / "drive.toml")
    w = read_wheels(root / cfg.files.wheels)
    write_table(root / cfg.files.speed, SPEED_COLUMNS, [w.t_gps_s, w.speed_mps[:, 2:].mean(axis=1)])
    cut_drive(root, ("wheels", "glyrs"), add=("speed",), glyrs=None)
    return read_drive(root, with_truth=False), read_truth(root / "truth.csv")


def _outage1(drive, truth, mode, strategy):
    res = vehnav.solve(drive, mode, strategy)
    return res, summarize(res.solution, truth, drive.config.outages, skip_start_s=60.0)


@pytest.mark.parametrize("mode", ["ekf", "incremental"])
def test_one_vehicle_speed_cuts_the_drift_below_the_imu_only_nhc(speed_drive, mode):
    drive, truth = speed_drive
    assert drive.wheels is None and drive.speed is not None
    np.testing.assert_array_equal(drive.speed.speed_mps[:, 0], drive.speed.speed_mps[:, 3])
    _, s_nhc = _outage1(drive, truth, mode, "nhc")
    res, s = _outage1(drive, truth, mode, "nhc+speed")
    e_nhc, e_speed = s_nhc.outages[0].end_error_m, s.outages[0].end_error_m
    print(f"{mode}: outage 1 end nhc {e_nhc:.2f} m, nhc+speed {e_speed:.2f} m; NEES {s.nees_per_axis}")
    assert e_speed < 0.8 * e_nhc
    assert "wss_scale" in res.solution.calibration
    assert 0.5 < sum(s.nees_per_axis) / 3 < 2.0


def test_batch_with_one_vehicle_speed(speed_drive):
    drive, truth = speed_drive
    _, s_ekf = _outage1(drive, truth, "ekf", "nhc+speed")
    res, s = _outage1(drive, truth, "batch", "nhc+speed")
    print(f"batch nhc+speed: outage 1 max {s.outages[0].max_error_m:.2f} m, filter end {s_ekf.outages[0].end_error_m:.2f} m")
    # measured: 0.14 m against the filter's 0.25 m (the batch's floor here, as with the IMU alone)
    assert s.outages[0].max_error_m < s_ekf.outages[0].end_error_m
    assert "wss_scale" in res.solution.calibration


def test_nhc_speed_without_speed_csv_names_the_file(speed_drive):
    drive, _ = speed_drive
    with pytest.raises(vehnav.api.SolveInputError, match=r"strategy nhc\+speed needs speed.csv with its \[wheels\] table"):
        vehnav.solve(dataclasses.replace(drive, speed=None), "ekf", "nhc+speed")
    with pytest.raises(vehnav.api.SolveInputError, match=r"strategy nhc\+wheels needs wheels.csv with its \[wheels\] table"):
        vehnav.solve(drive, "ekf", "nhc+wheels")
