"""vehnav bench with a fake simulator and fake estimators: aggregation, tables, files."""

import dataclasses

import numpy as np
import pytest

from vehnav import bench, frames
from vehnav.config import Outage, Sensors, paper_config
from vehnav.drive import Drive, ImuStream, Truth
from vehnav.io.drive_dir import write_drive
from vehnav.solution import Solution

T0 = 961977600.0
LLH0 = np.array([np.radians(51.08), np.radians(-114.13), 1100.0])


def fake_simulate(out_dir, seed, duration_s=None):
    t = T0 + np.arange(0, 30001) * 0.01   # 300 s at 100 Hz
    enu = np.column_stack([5.0 * (t - T0), np.zeros_like(t), np.zeros_like(t)])
    truth = Truth(t, frames.enu_to_ecef(enu, LLH0), np.zeros((t.size, 3)), np.tile([1.0, 0, 0, 0], (t.size, 1)),
                  {"slip_rear_rad": np.zeros(t.size)})
    cfg = dataclasses.replace(paper_config(), sensors=Sensors(imu=True),
                              outages=tuple(Outage(T0 + a, T0 + a + 40, str(i + 1)) for i, a in enumerate((80, 200))))
    imu = ImuStream(t, np.zeros((t.size, 3)), np.zeros((t.size, 3)))
    return write_drive(Drive(config=cfg, imu=imu, truth=truth), out_dir)


def fake_estimator(scale):
    """Drifts east by scale * strategy * seconds-into-outage inside outages; exact outside."""
    def solve(drive, strategy, progress=None):
        assert drive.truth is None  # estimators never see truth
        t = drive.imu.t_gps_s[::100]
        err = np.zeros((t.size, 3))
        for o in drive.config.outages:
            m = (t > o.start_gps_s) & (t <= o.end_gps_s)
            err[m, 0] = scale * strategy * (t[m] - o.start_gps_s)
        enu = np.column_stack([5.0 * (t - T0), np.zeros_like(t), np.zeros_like(t)]) + err
        return Solution(t, frames.enu_to_ecef(enu, LLH0), np.zeros((t.size, 3)), sigma_pos_enu_m=np.full((t.size, 3), 0.01))
    return solve


def test_bench_aggregates_and_writes_report(tmp_path):
    res = bench.run_bench([1, 2], ["ekf", "batch"], [1, 2], tmp_path, simulate=fake_simulate,
                          estimators={"ekf": fake_estimator(0.01), "batch": fake_estimator(0.005)},
                          progress=bench.Progress(quiet=True))
    ekf = res["modes"]["ekf"]
    # the end epoch is the last one before the outage ends (39 s in at 1 Hz): 0.01*2*39
    assert ekf["2"]["end_error_m_mean"] == pytest.approx([0.78, 0.78], abs=1e-6)
    assert res["modes"]["batch"]["1"]["max_error_m_mean"] == pytest.approx([0.195, 0.195], abs=1e-6)
    assert ekf["1"]["n_seeds"] == 2
    md = (tmp_path / "report.md").read_text()
    assert "| 1 | 0.39 (max 0.39) | 3.42 | 0.78 (max 0.78) | 0.40 |" in md
    # two outages: the paper's improvement recomputed over its outages 1-2 (not the published 82.1)
    assert f"| [%] over S1 | — | — | -100.0 | {100 * (1 - (0.40 + 0.45) / (3.42 + 1.20)):.1f} |" in md
    assert (tmp_path / "results.json").exists() and (tmp_path / "outages_seed1.png").exists()


def test_parse_seeds():
    assert bench.parse_seeds("1-3,7") == [1, 2, 3, 7]
