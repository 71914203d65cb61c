import dataclasses

import numpy as np
import pytest

from vehnav import frames
from vehnav.config import Outage, paper_config
from vehnav.drive import Drive, Truth
from vehnav.eval import metrics
from vehnav.io.drive_dir import write_drive
from vehnav.io.solution_csv import write_solution_csv
from vehnav.solution import Solution

T0 = 961977600.0
LLH0 = np.array([np.radians(51.08), np.radians(-114.13), 1100.0])


def _truth(duration_s=200.0):
    t = T0 + np.arange(0, duration_s * 100 + 1) * 0.01
    enu = np.column_stack([10.0 * (t - T0), 5.0 * np.sin(0.05 * (t - T0)), np.zeros_like(t)])
    r = frames.enu_to_ecef(enu, LLH0)
    v = np.gradient(r, t, axis=0)
    q = np.tile([1.0, 0, 0, 0], (t.size, 1))
    return Truth(t, r, v, q, {"slip_rear_rad": 0.01 * np.sin(t - T0)})


def _solution_with_errors(truth, enu_err, sigma):
    t = T0 + np.arange(0, 201.0)
    r_true = np.column_stack([np.interp(t, truth.t_gps_s, truth.r_e[:, j]) for j in range(3)])
    llh = frames.ecef_to_llh(r_true)
    Ren = frames.R_e_n(llh[:, 0], llh[:, 1])  # errors are defined in ENU at the true position
    r_est = r_true + np.einsum("nij,nj->ni", Ren, enu_err)
    return Solution(t, r_est, np.zeros((t.size, 3)), sigma_pos_enu_m=sigma)


def test_horizontal_error_and_outage_metrics():
    truth = _truth()
    n = 201
    err = np.zeros((n, 3))
    ramp = np.clip(np.arange(n) - 100.0, 0, 40) * 0.05   # drifts 5 cm/s during 100..140 s
    err[:, 0] = ramp * 0.6
    err[:, 1] = ramp * 0.8
    err[140:, :2] = 0.0                                   # GNSS back after the outage
    err[:, 2] = 7.0                                       # vertical error must not count as horizontal
    sol = _solution_with_errors(truth, err, np.full((n, 3), 1.0))
    e = metrics.position_errors(sol, truth)
    np.testing.assert_allclose(e.horizontal_m, np.hypot(err[:, 0], err[:, 1]), atol=1e-6)
    np.testing.assert_allclose(e.enu_m[:, 2], 7.0, atol=1e-6)
    (o,) = metrics.outage_results(e, [Outage(T0 + 100, T0 + 140, "1")])
    assert o.end_error_m == pytest.approx(39 * 0.05, abs=1e-6)
    assert o.max_error_m == pytest.approx(39 * 0.05, abs=1e-6)
    with pytest.raises(ValueError, match="no epoch inside"):
        metrics.outage_results(e, [Outage(T0 + 300, T0 + 340, "9")])


def test_nees_is_one_for_consistent_sigmas_and_detects_overconfidence():
    truth = _truth()
    rng = np.random.default_rng(4)
    sigma = np.tile([0.01, 0.02, 0.05], (201, 1))
    err = rng.normal(size=(201, 3)) * sigma
    s = metrics.summarize(_solution_with_errors(truth, err, sigma), truth, [])
    assert all(0.7 < x < 1.4 for x in s.nees_per_axis)
    s2 = metrics.summarize(_solution_with_errors(truth, err, sigma / 3), truth, [])
    assert all(x > 6 for x in s2.nees_per_axis)
    assert s.rms_horizontal_with_gnss_m == pytest.approx(np.sqrt(np.mean(err[:, 0] ** 2 + err[:, 1] ** 2)), rel=1e-6)


def test_table2_layout_and_improvement():
    md = metrics.table2_markdown({1: [3.0, 1.0, 2.0, 2.0], 2: [0.3, 0.5, 0.6, 0.2]})
    lines = md.splitlines()
    assert lines[0].startswith("| outage | S1 vehnav | S1 paper | S2 vehnav | S2 paper |")
    assert "| 1 | 3.00 | 3.42 | 0.30 | 0.40 |" in lines
    assert "| average | 2.00 | 2.35 | 0.40 | 0.42 |" in lines
    assert "| [%] over S1 | — | — | 80.0 | 82.1 |" in lines


def test_evaluate_cli_end_to_end(tmp_path, capsys):
    from vehnav import cli

    truth = _truth()
    cfg = dataclasses.replace(paper_config(), outages=(Outage(T0 + 100, T0 + 140, "1"),))
    cfg = dataclasses.replace(cfg, sensors=dataclasses.replace(cfg.sensors, wheels=False, glyrs=False, gnss=False, imu=False))
    write_drive(Drive(config=cfg, truth=truth), tmp_path / "d")
    err = np.zeros((201, 3))
    err[101:141, 0] = np.arange(1, 41) * 0.1  # the row at the end time (140 s) must not count
    write_solution_csv(_solution_with_errors(truth, err, np.full((201, 3), 0.01)), tmp_path / "ekf-s1.csv")
    assert cli.main(["evaluate", str(tmp_path / "d"), str(tmp_path / "ekf-s1.csv"), "--skip-start-s", "0"]) == 0
    out = capsys.readouterr().out
    assert "outage  1: end   3.900 m   max   3.900 m" in out
    assert (tmp_path / "outages.png").stat().st_size > 10000


def test_table2_partial_outages_compare_like_with_like():
    md = metrics.table2_markdown({1: [2.0], 3: [0.5]})
    # the paper's columns are averaged over the same outage (1 only), not its 4-outage average
    assert "| average of outage 1 | 2.00 | 3.42 | 0.50 | 0.09 |" in md
    assert f"| [%] over S1 | — | — | 75.0 | {100 * (1 - 0.09 / 3.42):.1f} |" in md


def _fixes_of(t, r_ant_e):
    from vehnav.drive import GnssFixStream

    llh = frames.ecef_to_llh(r_ant_e)
    return GnssFixStream(t, np.degrees(llh[:, 0]), np.degrees(llh[:, 1]), llh[:, 2], np.full((t.size, 3), 0.01))


@pytest.mark.parametrize("dense", [True, False])
def test_antenna_errors_vs_fixes(dense):
    """The antenna (IMU point + R_e_b lever) against fixes of it: zero on the true track,
    both for a 20-Hz solution interpolated to the fixes and for graph rows 30 ms off them
    (moved by v dt); a 1-m east offset of the solution reads 1 m east."""
    q_e_b = np.array([0.5, 0.5, -0.5, 0.5])                        # some attitude, fixed
    lever_b = np.array([0.3, 1.2, -0.8])
    v_e = np.array([8.0, -3.0, 1.0])
    r0 = frames.llh_to_ecef(LLH0)

    def track(t):
        return r0 + np.outer(t - T0, v_e)

    sol0 = Solution(np.array([T0]), r0[None], v_e[None], q_e_b[None])
    R = sol0.R_e_b[0]
    t_fix = T0 + np.arange(0, 40.0, 0.25)
    fixes = _fixes_of(t_fix, track(t_fix) + R @ lever_b)
    t_sol = T0 + np.arange(0, 40.0, 0.05) if dense else t_fix[1:-1] + 0.03
    n = t_sol.size

    def solution(shift_e):
        return Solution(t_sol, track(t_sol) + shift_e, np.tile(v_e, (n, 1)), np.tile(q_e_b, (n, 1)),
                        sigma_pos_enu_m=np.full((n, 3), 0.02))

    e = metrics.antenna_errors_vs_fixes(solution(0.0), fixes, lever_b)
    assert e.t_gps_s.size == (t_fix.size if dense else n)
    assert np.abs(e.enu_m).max() < 1e-6 and e.sigma_enu_m.shape == (e.t_gps_s.size, 3)
    llh = frames.ecef_to_llh(fixes.r_e[:1])
    east_e = frames.R_e_n(llh[:, 0], llh[:, 1])[0][:, 0]
    e = metrics.antenna_errors_vs_fixes(solution(east_e), fixes, lever_b)
    assert np.allclose(e.enu_m[:, 0], 1.0, atol=1e-4) and np.allclose(e.horizontal_m, 1.0, atol=1e-4)
    assert np.abs(metrics.antenna_errors_vs_fixes(solution(0.0), fixes, np.zeros(3)).horizontal_m).min() > 1.0
