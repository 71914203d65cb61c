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
    # at rest on the IMU's axes: gravity only (an all-zero accelerometer is refused at load)
    imu = ImuStream(t, np.zeros((t.size, 3)), np.tile([0.0, 0.0, 9.80665], (t.size, 1)))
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
    from vehnav.cli.bench import parse_seeds

    assert parse_seeds("1-3,7") == [1, 2, 3, 7]


def _track(t, east_err_m):
    enu = np.column_stack([5.0 * (t - T0) + east_err_m, np.zeros_like(t), np.zeros_like(t)])
    v_e = np.tile(frames.R_e_n(LLH0[0], LLH0[1]) @ np.array([5.0, 0.0, 0.0]), (t.size, 1))
    return Solution(t, frames.enu_to_ecef(enu, LLH0), v_e)


def test_difference_takes_the_reference_as_available_at_each_epoch():
    """A 20 Hz reference offset by 0 outside and 0.3 m east inside one outage; the solution
    at 1 Hz on half-second stamps (not reference stamps) offset 0.03 m north of truth."""
    t_ref = T0 + np.arange(0, 2001) * 0.05
    o = Outage(T0 + 40.0, T0 + 60.0, "1")
    ref = _track(t_ref, np.where((t_ref > o.start_gps_s) & (t_ref <= o.end_gps_s), 0.3, 0.0))
    t = T0 + 0.5 + np.arange(0, 99) * 1.0 + 0.02   # 20 ms after a reference row
    enu = np.column_stack([5.0 * (t - T0), np.full(t.size, 0.03), np.zeros_like(t)])
    sol = Solution(t, frames.enu_to_ecef(enu, LLH0), np.zeros((t.size, 3)))
    d = bench.difference(sol, ref, [o], seed=3, mode="incremental", strategy=2)
    inside = (t > o.start_gps_s) & (t <= o.end_gps_s)
    h = np.where(inside, np.hypot(0.3, 0.03), 0.03)
    assert d.rms_m == pytest.approx(np.sqrt(np.mean(h**2)), abs=1e-4)
    assert d.rms_with_gnss_m == pytest.approx(0.03, abs=1e-4)     # the velocity moved the row back by 30 ms
    assert d.max_m == pytest.approx(np.hypot(0.3, 0.03), abs=1e-4)
    assert (d.seed, d.mode, d.strategy) == (3, "incremental", 2)


def _run(seed, mode, s, end, mx):
    return bench.Run(seed, mode, s, 1.0, 100.0, 0.01, None, list(end), list(mx))


def test_criteria_ratios_and_flags_on_seed_means():
    runs = [
        _run(1, "ekf", 1, [2.0, 1.0], [2.0, 1.0]), _run(2, "ekf", 1, [4.0, 3.0], [4.0, 3.0]),      # means 3.0, 2.0
        _run(1, "incremental", 1, [2.1, 1.0], [0, 0]), _run(2, "incremental", 1, [4.2, 4.0], [0, 0]),  # 3.15, 2.5
        _run(1, "batch", 1, [0, 0], [1.0, 0.8]), _run(2, "batch", 1, [0, 0], [1.8, 1.4]),               # 1.4, 1.1
    ]
    diffs = [bench.Difference(1, "incremental", 1, 0.02, 0.01, 0.1), bench.Difference(2, "incremental", 1, 0.10, 0.02, 0.3)]
    c = bench.criteria(runs, diffs, [1])
    inc = c["incremental_vs_ekf"]["per_strategy"]["1"]
    assert inc["end_error_ratio"] == pytest.approx([1.05, 1.25])
    assert inc["end_error_ratio_flagged_outages"] == [2]                 # 1.25 is outside 1 +- 0.2
    assert inc["end_error_ratio_per_seed"]["2"] == pytest.approx([1.05, 4.0 / 3.0])
    assert inc["rms_difference_m_mean"] == pytest.approx(0.06) and not inc["rms_ok"]   # mean of 2 and 10 cm > 5 cm
    assert inc["rms_difference_m_per_seed"] == {"1": 0.02, "2": 0.10}
    bat = c["batch_vs_ekf"]["per_strategy"]["1"]
    assert bat["bound_m"] == pytest.approx([1.5, 1.0])
    assert bat["ratio_to_ekf_end"] == pytest.approx([1.4 / 3.0, 1.1 / 2.0])
    assert bat["failed_outages"] == [2]                                  # 1.1 m > half of 2.0 m
    # a mode not run: its part of the criteria is left out
    assert bench.criteria([r for r in runs if r.mode != "batch"], diffs, [1]).keys() == {"incremental_vs_ekf"}


def test_bench_three_modes_saves_criteria_and_per_seed_values(tmp_path):
    res = bench.run_bench([1, 2], ["ekf", "incremental", "batch"], [1], tmp_path, simulate=fake_simulate,
                          estimators={"ekf": fake_estimator(0.01), "incremental": fake_estimator(0.011),
                                      "batch": fake_estimator(0.004)},
                          progress=bench.Progress(quiet=True))
    ekf = res["modes"]["ekf"]["1"]
    assert ekf["seeds"] == [1, 2] and len(ekf["max_error_m_per_seed"]) == 2 and len(ekf["seconds_per_seed"]) == 2
    inc = res["criteria"]["incremental_vs_ekf"]["per_strategy"]["1"]
    assert inc["end_error_ratio"] == pytest.approx([1.1, 1.1])
    assert inc["end_error_ratio_flagged_outages"] == []
    # the two differ only inside the outages: 0.001 m/s x seconds into them
    assert inc["rms_difference_with_gnss_m_mean"] == pytest.approx(0.0, abs=1e-6)
    assert 0.0 < inc["rms_difference_m_mean"] < 0.04 and set(inc["rms_difference_m_per_seed"]) == {"1", "2"}
    bat = res["criteria"]["batch_vs_ekf"]["per_strategy"]["1"]
    # the max inside an outage is at its end epoch: 0.004 / 0.01
    assert bat["ratio_to_ekf_end"] == pytest.approx([0.4, 0.4]) and bat["failed_outages"] == []
    md = (tmp_path / "report.md").read_text()
    assert "## incremental vs ekf" in md and "| S1 | " in md and "## batch vs ekf" in md
    import json
    assert json.loads((tmp_path / "results.json").read_text())["criteria"] == res["criteria"]


def test_parallel_seeds_refuse_injected_callables(tmp_path):
    """Worker processes import the registered simulator and estimators; injected ones cannot be sent."""
    import pytest

    from vehnav.bench import run_bench

    with pytest.raises(ValueError, match="registered"):
        run_bench([1, 2], ["ekf"], [1], tmp_path, simulate=lambda *a, **k: None, jobs=2)


def test_jobs_below_one_is_refused(capsys):
    from vehnav.cli import main

    assert main(["bench", "--jobs", "0", "--modes", "ekf", "--out", "unused"]) == 2
    assert capsys.readouterr().err.startswith("vehnav: --jobs 0: expected a whole number")


def test_calibration_table_shows_strategy5_slip_compliances():
    """The bench's calibration table picks up the slip-compliance rows of
    `vehnav.eval.calibration` (z per seed, mean, seeds within 3 sigma)."""
    def run(seed, z):
        return bench.Run(seed, "ekf", 5, 1.0, 10.0, 0.01, None, [0.1], [0.1],
                         calib_z={"wss_scale": 0.5, "slip_brake_per_mps2": z, "slip_brake_per_mps2_effective": z / 2},
                         calib_error={"wss_scale": 1e-4, "slip_brake_per_mps2": 1e-3, "slip_brake_per_mps2_effective": 5e-4})

    summary = bench._calibration_summary([run(1, 5.0), run(2, 1.0)])
    assert summary["slip_brake_per_mps2"]["within_3_sigma"] == 1 and summary["slip_brake_per_mps2"]["z_mean"] == 3.0
    lines = bench.render_calibration({"modes": {"ekf": {"5": {"calibration": summary}}}}, ["ekf"])
    header = next(line for line in lines if line.startswith("| strategy"))
    assert header == "| strategy | wss_scale | slip_brake_per_mps2 | slip_brake_per_mps2_effective |"
    assert lines[lines.index(header) + 2] == "| S5 | +0.5 [2/2] | +3.0 [1/2] | +1.5 [2/2] |"
