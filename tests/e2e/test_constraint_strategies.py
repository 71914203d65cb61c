"""Vehicle constraints from the sensors present, end to end: the simulated paper drive cut
to what a car with a MEMS-like sensor set has -- imu.csv and gnss_fix.csv only (no wheels,
no GL/YRS, no RINEX), the rear-axle point in a [vehicle] table -- solved with strategy
"nhc" (NHC + ZUPT/ZARU from the IMU alone) against GPS/INS (1) through outage 1 (40 s,
a launch from standstill with ~20 deg of rear side slip, where the NHC are violated and
gated out). Measured on this drive (seed 4): filter end-of-outage 2.09 m (S1) -> 1.10 m
(nhc); incremental 2.07 -> 1.01; batch maximum inside 0.14 m."""

from __future__ import annotations

import numpy as np
import pytest

import vehnav
from tests.helpers.loose_sim import cut_drive
from vehnav.config import VehicleSpec, load_config
from vehnav.eval.metrics import summarize
from vehnav.io.drive_dir import read_drive, read_truth


@pytest.fixture(scope="module")
def imu_only(tmp_path_factory):
    from vehnav.sim.simulate import simulate_paper

    root = tmp_path_factory.mktemp("sim") / "imu-only"
    simulate_paper(root, seed=4, duration_s=360.0)
    lever = load_config(root / "drive.toml").wheels.rear_axle_lever_b_m
    cut_drive(root, ("wheels", "glyrs"), wheels=None, glyrs=None, vehicle=VehicleSpec(nhc_lever_b_m=lever))
    return read_drive(root, with_truth=False), read_truth(root / "truth.csv")


def _outage(drive, truth, mode, strategy):
    res = vehnav.solve(drive, mode, strategy)
    s = summarize(res.solution, truth, drive.config.outages, skip_start_s=60.0)
    return res, s.outages[0], s


@pytest.mark.parametrize("mode", ["ekf", "incremental"])
def test_nhc_from_the_imu_alone_cuts_the_real_time_outage_drift(imu_only, mode):
    drive, truth = imu_only
    _, o1, _ = _outage(drive, truth, mode, 1)
    res, o_nhc, s = _outage(drive, truth, mode, "nhc")
    print(f"{mode}: outage 1 end S1 {o1.end_error_m:.2f} m, nhc {o_nhc.end_error_m:.2f} m; "
          f"NEES {s.nees_per_axis}")
    assert o_nhc.end_error_m < 0.75 * o1.end_error_m
    cal = res.solution.calibration
    assert "bv_gamma_rad" in cal and "wss_scale" not in cal and "gl1_bias_mps2" not in cal
    assert 0.5 < sum(s.nees_per_axis) / 3 < 2.0
    # the b-v mounting from the IMU alone against the simulator's truth.toml (measured: pitch -0.08,
    # heading -0.005 deg off, 0.6 and 0.1 sigma;
    # roll is not observable by the NHC): within 3 sigma and 0.3 deg
    import tomllib

    true_deg = tomllib.loads((drive.root / "truth.toml").read_text())["wheels"]["b_to_v_deg"]
    for i, c in ((0, "alpha"), (2, "gamma")):
        est, sig = cal[f"bv_{c}_rad"][-1], res.solution.calibration_sigma[f"bv_{c}_rad"][-1]
        err = est - np.radians(true_deg[i])
        print(f"  bv_{c}: error {np.degrees(err):+.3f} deg, {err / sig:+.2f} sigma")
        assert abs(err) < 3 * sig and abs(np.degrees(err)) < 0.3


def test_batch_nhc_bridges_the_outage(imu_only):
    drive, truth = imu_only
    _, o_ekf, _ = _outage(drive, truth, "ekf", "nhc")
    res, o_b, _ = _outage(drive, truth, "batch", "nhc")
    assert o_b.max_error_m <= 0.5 * o_ekf.end_error_m
    assert res.info["constraint_factors"]["zupt"] > 10 and res.info["constraint_factors"]["nhc"] > 100


def test_a_strategy_without_its_sensors_names_the_file(imu_only):
    drive, _ = imu_only
    with pytest.raises(vehnav.api.SolveInputError, match=r"strategy nhc\+wheels needs wheels.csv with its \[wheels\] table"):
        vehnav.solve(drive, "ekf", "nhc+wheels")
    with pytest.raises(vehnav.api.SolveInputError, match=r"strategy 2 needs wheels.csv with its \[wheels\] table and "
                                                         r"glyrs.csv with its \[glyrs\] table"):
        vehnav.solve(drive, "batch", 2)
    with pytest.raises(vehnav.api.SolveInputError, match=r"strategy must be one of 1, 2, 3, 4, 5, 'nhc', 'nhc\+wheels'"):
        vehnav.solve(drive, "ekf", "nhc+gl")
