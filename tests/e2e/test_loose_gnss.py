"""Loose GNSS end to end: a simulated drive with its RINEX files removed (gnss_fix.csv
only) solved by all three estimators with ``coupling = "auto"`` (hence loose): the
position errors are consistent with the printed sigmas (NEES about 1: the fixes carry
64 % Gauss-Markov error, declared in drive.toml and inflated over the averaging windows),
the solution is at the fixes' centimetre level, and asking for tight coupling names the
missing files."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import vehnav
from vehnav import frames
from vehnav.eval.metrics import in_any_outage, position_errors
from tests.helpers.loose_sim import simulate_loose
from vehnav.io.drive_dir import read_drive, read_truth


@pytest.fixture(scope="module")
def loose_drive(tmp_path_factory):
    root = simulate_loose(tmp_path_factory.mktemp("sim") / "loose200", seed=4, duration_s=200.0)
    return read_drive(root, with_truth=False), read_truth(root / "truth.csv")


@pytest.mark.parametrize("mode", ["ekf", "incremental", "batch"])
def test_loose_solution_consistent_with_its_sigma(loose_drive, mode):
    drive, truth = loose_drive
    assert drive.rover_obs is None and drive.gnss_fix is not None
    res = vehnav.solve(drive, mode, 1)
    assert res.info["gnss_coupling"] == "loose"
    err = position_errors(res.solution, truth)
    keep = (err.t_gps_s > err.t_gps_s[0] + 60.0) & ~in_any_outage(err.t_gps_s, drive.config.outages)
    nees = np.mean((err.enu_m[keep] / err.sigma_enu_m[keep]) ** 2, axis=0)
    rms_h = float(np.sqrt(np.mean(err.horizontal_m[keep] ** 2)))
    print(f"{mode}: horizontal RMS {100 * rms_h:.2f} cm, NEES E N U {np.round(nees, 2)}")
    assert rms_h < 0.04                                   # fixes: 2 cm per horizontal axis
    assert 0.5 < float(np.mean(nees[:2])) < 2.0 and 0.5 < float(np.mean(nees)) < 2.0, nees
    assert np.all(res.solution.status["fix"][keep[:res.solution.t_gps_s.size]] == 2)


def test_tight_coupling_without_rinex_names_the_files(loose_drive):
    drive, _ = loose_drive
    opts = drive.config.estimator
    opts = dataclasses.replace(opts, gnss=dataclasses.replace(opts.gnss, coupling="tight"))
    with pytest.raises(ValueError, match=r"coupling 'tight' needs rover.obs, base.obs and nav.nav.*--gnss loose"):
        vehnav.solve(drive, "ekf", 1, options=opts)


def test_a_blunder_is_rejected_by_the_filter_and_down_weighted_by_the_smoother(loose_drive):
    """One fix 5 m off (250 sigma): the filter's gate rejects it (counted); the batch
    smoother's Huber kernel keeps the node within centimetres of the truth."""
    drive, truth = loose_drive
    fx = drive.gnss_fix
    k = fx.t_gps_s.size // 2
    lat = fx.lat_deg.copy()
    lat[k] += 5.0 / 6.37e6 * 180 / np.pi
    bad = dataclasses.replace(drive, gnss_fix=dataclasses.replace(fx, lat_deg=lat))
    ekf = vehnav.solve(bad, "ekf", 1)
    assert ekf.info["rejected"] == 1
    batch = vehnav.solve(bad, "batch", 1)
    err = position_errors(batch.solution, truth)
    j = int(np.argmin(np.abs(err.t_gps_s - fx.t_gps_s[k])))
    assert err.horizontal_m[j] < 0.10, err.horizontal_m[j]


def test_cli_gnss_flag(loose_drive, tmp_path, capsys):
    """``vehnav solve --gnss loose`` runs; ``--gnss tight`` on a drive without RINEX is one
    line naming the files, exit 2."""
    from vehnav import cli

    drive, _ = loose_drive
    out = tmp_path / "sol"
    assert cli.main(["solve", str(drive.root), "--mode", "ekf", "--gnss", "loose", "-q", "--out", str(out)]) == 0
    assert "coupling = \"loose\"" in (out / "options.toml").read_text()
    capsys.readouterr()
    assert cli.main(["solve", str(drive.root), "--mode", "ekf", "--gnss", "tight", "-q",
                     "--out", str(tmp_path / "sol2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "coupling 'tight' needs rover.obs, base.obs and nav.nav" in err[0]


def _mems(drive, bias_degps):
    """The drive with a MEMS gyro: a constant bias added and a MEMS-grade [imu] spec."""
    from vehnav.drive import ImuStream

    imu = drive.imu
    bias = np.radians(np.asarray(bias_degps, float))
    spec = dataclasses.replace(drive.config.imu, gyro_bias_sigma_radps=np.radians(0.1), gyro_bias_tau_s=300.0)
    return dataclasses.replace(drive, imu=ImuStream(imu.t_gps_s, imu.gyro_radps + bias, imu.acc_mps2),
                               config=dataclasses.replace(drive.config, imu=spec))


def test_mems_alignment_levels_at_rest_and_takes_the_heading_from_gnss(loose_drive):
    """A gyro bias of 0.05 deg/s (180 deg/h, 12x the Earth rate) makes gyrocompassing wrong
    by tens of degrees; ``heading = "auto"`` sees its predicted sigma and waits for the GNSS
    velocity: heading error 30 s later below 1 deg, roll/pitch from the levelling."""
    from vehnav import frames

    drive, truth = loose_drive
    bad = _mems(drive, [0.03, -0.02, 0.05])
    res = vehnav.solve(bad, "ekf", 1)
    assert res.info["mode"] == "levelled, heading from the GNSS velocity"
    sol = res.solution
    k = int(np.searchsorted(sol.t_gps_s, sol.t_gps_s[0] + 30.0))
    j = int(np.argmin(np.abs(truth.t_gps_s - sol.t_gps_s[k])))
    az_true = frames.rpa_from_R_e_b(truth.R_e_b[j], truth.r_e[j])[2]
    d_az = np.degrees(np.angle(np.exp(1j * (sol.rpa()[k, 2] - az_true))))
    assert abs(d_az) < 1.0, d_az
    opts = bad.config.estimator
    gyro = vehnav.solve(bad, "ekf", 1, options=dataclasses.replace(
        opts, alignment=dataclasses.replace(opts.alignment, heading="gyrocompass")))
    assert gyro.info["mode"] == "static" and gyro.info["sigma_heading_deg"] == pytest.approx(30.0)   # clipped: a lie


def test_batch_estimates_a_late_imu_clock(loose_drive):
    """IMU stamps 50 ms late against GNSS time: the loose batch smoother's first pass
    estimates the offset (`vehnav.factors.time_offset`) and its second pass, on the moved
    stamps, is as accurate and as honest as on the true stamps; without the estimate the
    along-track error is v x 50 ms."""
    drive, truth = loose_drive
    late = dataclasses.replace(drive, imu=dataclasses.replace(drive.imu, t_gps_s=drive.imu.t_gps_s + 0.05))
    res = vehnav.solve(late, "batch", 1)
    tau, s_tau = res.info["imu_time_offset_s"], res.info["imu_time_offset_sigma_s"]
    print(f"tau {1e3 * tau:+.2f} +- {1e3 * s_tau:.2f} ms (truth -50 ms)")
    assert abs(tau + 0.05) < max(3 * s_tau, 0.002)
    err = position_errors(res.solution, truth)
    keep = (err.t_gps_s > err.t_gps_s[0] + 60.0) & ~in_any_outage(err.t_gps_s, drive.config.outages)
    nees = np.mean((err.enu_m[keep] / err.sigma_enu_m[keep]) ** 2, axis=0)
    rms = float(np.sqrt(np.mean(err.horizontal_m[keep] ** 2)))
    assert rms < 0.04
    assert 0.5 < float(np.mean(nees[:2])) < 2.0, nees
    opts = drive.config.estimator
    off = dataclasses.replace(opts, batch=dataclasses.replace(opts.batch, loose_time_offset_sigma_s=0.0))
    err0 = position_errors(vehnav.solve(late, "batch", 1, options=off).solution, truth)
    assert float(np.sqrt(np.mean(err0.horizontal_m[keep] ** 2))) > 2.5 * rms


def _with_fix_velocity(drive, truth, horizontal_only: bool, sigma_mps=0.05, seed=5):
    """The drive's fixes with the antenna velocity of the truth (+ white noise), at the fix
    stamps ("stamp" convention); east/north only when ``horizontal_only``."""
    fx = drive.gnss_fix
    t = fx.t_gps_s
    idx = np.clip(np.searchsorted(truth.t_gps_s, t), 1, truth.t_gps_s.size - 2)
    R = frames.dcm_from_quat(truth.q_e_b)
    dt = truth.t_gps_s[idx + 1] - truth.t_gps_s[idx - 1]
    dR = np.einsum("nji,njk->nik", R[idx - 1], R[idx + 1])          # R(k-1)^T R(k+1)
    w_eb_b = 0.5 * np.stack([dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0], dR[:, 1, 0] - dR[:, 0, 1]], 1) / dt[:, None]
    v = np.column_stack([np.interp(t, truth.t_gps_s, truth.v_e[:, j]) for j in range(3)])
    lever = np.asarray(drive.config.gnss.antenna_lever_b_m)
    v_ant_e = v + np.einsum("nij,nj->ni", R[idx], np.cross(w_eb_b, lever))
    llh = fx.llh
    v_enu = np.einsum("nji,nj->ni", frames.R_e_n(llh[:, 0], llh[:, 1]), v_ant_e)
    v_enu += np.random.default_rng(seed).normal(0.0, sigma_mps, v_enu.shape)
    k = 2 if horizontal_only else 3
    fx = dataclasses.replace(fx, vel_enu_mps=v_enu[:, :k], sigma_vel_enu_mps=np.full((t.size, k), sigma_mps))
    opts = drive.config.estimator
    opts = dataclasses.replace(opts, gnss=dataclasses.replace(opts.gnss, loose_velocity_time="stamp"))
    return dataclasses.replace(drive, gnss_fix=fx, config=dataclasses.replace(drive.config, estimator=opts))


def test_east_north_velocity_without_vertical(loose_drive):
    """Fixes with east/north velocity only (a receiver's speed and course): each loose epoch
    has the two rows P = (E, N) in e with z = P v_fix and a 2x2 covariance, and the filter
    and the batch smoother solve with them, consistent and at the fixes' centimetres, the
    filter rejecting none (its gate on 2 rows)."""
    from vehnav.gnss.loose import load_loose

    drive, truth = loose_drive
    d2 = _with_fix_velocity(drive, truth, horizontal_only=True)
    assert d2.gnss_fix.horizontal_velocity_only
    ep = load_loose(d2).epochs[10]
    P, z, R = ep.velocity_rows()
    llh = frames.ecef_to_llh(ep.r_ant_e)
    np.testing.assert_allclose(P, frames.R_e_n(llh[0], llh[1])[:, :2].T, atol=1e-6)
    assert R.shape == (2, 2) and z.shape == (2,) and np.allclose(np.diag(R), 0.05 ** 2)
    for mode in ("ekf", "batch"):
        res = vehnav.solve(d2, mode, 1)
        err = position_errors(res.solution, truth)
        keep = (err.t_gps_s > err.t_gps_s[0] + 60.0) & ~in_any_outage(err.t_gps_s, drive.config.outages)
        nees = np.mean((err.enu_m[keep] / err.sigma_enu_m[keep]) ** 2, axis=0)
        rms_h = float(np.sqrt(np.mean(err.horizontal_m[keep] ** 2)))
        print(f"{mode}, east/north velocity: horizontal RMS {100 * rms_h:.2f} cm, NEES E N U {np.round(nees, 2)}")
        assert rms_h < 0.04 and 0.5 < float(np.mean(nees[:2])) < 2.0, nees
        if mode == "ekf":
            assert res.info["rejected"] == 0 and res.info.get("rejected_velocity", 0) == 0


def test_evaluate_without_truth_uses_the_fixes(loose_drive, tmp_path, capsys):
    """A drive with gnss_fix.csv and no truth.csv (a real drive with RTK fixes): `vehnav
    evaluate` takes the fixes as the reference, says so, and gives the outage table; its
    numbers are those of `antenna_errors_vs_fixes`; with neither file it is one error line."""
    import json
    import shutil

    from vehnav import cli
    from vehnav.eval.metrics import antenna_errors_vs_fixes
    from vehnav.io.solution_csv import read_solution_csv

    drive, _ = loose_drive
    root = tmp_path / "d"
    shutil.copytree(drive.root, root)
    (root / "truth.csv").unlink()
    (root / "truth.toml").unlink(missing_ok=True)
    from vehnav.config import Outage, load_config, save_config

    t0 = float(drive.imu.t_gps_s[0])
    save_config(dataclasses.replace(load_config(root / "drive.toml"), outages=(Outage(t0 + 120, t0 + 135, "15 s"),)),
                root / "drive.toml")
    out = tmp_path / "sol"
    assert cli.main(["solve", str(root), "--mode", "ekf", "-q", "--out", str(out)]) == 0
    capsys.readouterr()
    assert cli.main(["evaluate", str(root), str(out / "solution.csv"), "--no-plot"]) == 0
    assert "no truth.csv: each solution's antenna against gnss_fix.csv's fixes" in capsys.readouterr().out
    rep = json.loads((out / "evaluation.json").read_text())["solution"]
    sol = read_solution_csv(out / "solution.csv")
    span = float(sol.t_gps_s[-1] - sol.t_gps_s[0])          # < 240 s: a quarter of it is left out
    assert rep["reference"] == "gnss_fix" and rep["skip_start_s"] == pytest.approx(0.25 * span)
    assert len(rep["outages"]) == 1 and rep["rms_horizontal_with_gnss_m"] < 0.05
    err = antenna_errors_vs_fixes(sol, drive.gnss_fix, drive.config.gnss.antenna_lever_b_m)
    o = Outage(t0 + 120, t0 + 135)
    inside = (err.t_gps_s > o.start_gps_s) & (err.t_gps_s < o.end_gps_s)
    assert rep["outages"][0]["max_error_m"] == pytest.approx(float(err.horizontal_m[inside].max()), rel=1e-9)
    (root / "gnss_fix.csv").unlink()
    cfg = (root / "drive.toml").read_text().replace("gnss_fix = true", "gnss_fix = false")
    (root / "drive.toml").write_text(cfg)
    assert cli.main(["evaluate", str(root), str(out / "solution.csv"), "--no-plot"]) == 2
    assert "no truth.csv and no gnss_fix.csv: nothing to evaluate against" in capsys.readouterr().err
