"""Both real drives through ``vehnav import`` -> `vehnav.solve` (ekf, incremental, batch; loose
GNSS, the default for a drive with gnss_fix.csv and no RINEX) -> the errors: drive 0708
cut to its first 150 s (a standstill, then residential streets) against its own RTK fixes,
the RAV4 segment (60 s) against comma.ai's reference pose.

Measured (2026-12-22): 0708 cut, horizontal RMS of the antenna against the fixes: ekf 1.4,
incremental 2.4, batch 2.0 cm (S1 and nhc alike; 5.3 / 5.6 / 3.1 cm when first measured,
2026-12-21); the MEMS IMU model, not the fixes, limits it:
the IMU noise measured at rest is 3-4x the data sheet's and raised to it, and the IMU stamps
fit the GNSS best moved by -0.07..-0.10 s). RAV4 (2026-12-22), against the reference on the
u-blox fixes' clock (`[truth] time_offset_s`, measured by the importer) with the u-blox
east/north velocity and the importer's boot-clock offset of the IMU and the wheels: S1
0.53 / 0.50 / 0.44 m, nhc+wheels 0.56 / 0.51 / 0.43 m (ekf / incremental / batch); on the
publisher's stamps about 2 m (the two clocks differ by 0.12 s,
2 m along the track at 17 m/s)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import vehnav
from vehnav.cli import main
from vehnav.drive import ImuStream, WheelStream
from vehnav.eval.metrics import antenna_errors_vs_fixes, position_errors
from vehnav.io.drive_dir import read_drive

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
pytestmark = pytest.mark.skipif(not REAL.is_dir(), reason=f"the real drives are not at {REAL}")


def _cut(drive, t0, t1):
    imu, fx = drive.imu, drive.gnss_fix
    m = (imu.t_gps_s >= t0) & (imu.t_gps_s <= t1)
    kw = dict(imu=ImuStream(imu.t_gps_s[m], imu.gyro_radps[m], imu.acc_mps2[m]),
              gnss_fix=fx.select((fx.t_gps_s >= t0) & (fx.t_gps_s <= t1)))
    if drive.wheels is not None:
        w = drive.wheels
        mw = (w.t_gps_s >= t0) & (w.t_gps_s <= t1)
        kw["wheels"] = WheelStream(w.t_gps_s[mw], w.speed_mps[mw])
    return dataclasses.replace(drive, **kw)


@pytest.fixture(scope="module")
def d0708(tmp_path_factory):
    out = tmp_path_factory.mktemp("real") / "d0708"
    assert main(["import", "gnss-imu", str(REAL / "gnss-imu-drive-0708"), str(out)]) == 0
    d = read_drive(out, with_truth=False)
    return _cut(d, d.imu.t_gps_s[0], d.imu.t_gps_s[0] + 150.0)


@pytest.mark.parametrize("mode", ["ekf", "incremental", "batch"])
@pytest.mark.parametrize("strategy", [1, "nhc"])
def test_drive_0708_cut(d0708, mode, strategy):
    res = vehnav.solve(d0708, mode, strategy)
    assert res.info["gnss_coupling"] == "loose" and "imu_noise_from_rest" in res.info
    h = antenna_errors_vs_fixes(res.solution, d0708.gnss_fix, d0708.config.gnss.antenna_lever_b_m).horizontal_m
    rms = float(np.sqrt(np.mean(h ** 2)))
    print(f"0708 cut {mode} {strategy}: {h.size} rows at fixes, horizontal RMS {100 * rms:.1f} cm, "
          f"{res.info['x_realtime']:.0f}x real time")
    assert h.size > 80
    assert rms < (0.08 if mode == "batch" else 0.15)


@pytest.fixture(scope="module")
def rav4(tmp_path_factory):
    out = tmp_path_factory.mktemp("real") / "rav4"
    assert main(["import", "comma2k19", str(REAL / "comma2k19-rav4-seg40"), str(out)]) == 0
    return read_drive(out, with_truth=True)


@pytest.mark.parametrize("mode", ["ekf", "incremental", "batch"])
@pytest.mark.parametrize("strategy", [1, "nhc+wheels"])
def test_rav4_segment(rav4, mode, strategy):
    res = vehnav.solve(rav4, mode, strategy)          # solve strips the truth
    err = position_errors(res.solution, rav4.truth)
    rms = float(np.sqrt(np.mean(err.horizontal_m[5:] ** 2)))
    print(f"rav4 {mode} {strategy}: horizontal RMS against the reference {rms:.2f} m")
    assert rms < 1.0       # on the fixes' clock ([truth] time_offset_s); about 2 m on the publisher's stamps
    if strategy != 1:
        assert "wss_scale" in res.solution.calibration


def test_drive_0708_innovations_raise_the_imu_noise(tmp_path):
    """The MEMS IMU's noise while driving, the whole drive 0708: the loose filter's NIS
    ratio with drive.toml's noise (raised to the rest values) is above the trigger; with the
    factor found it is consistent (`vehnav.ins.innovation_noise`)."""
    from vehnav.ins.innovation_noise import nis_ratio, with_innovation_noise
    from vehnav.ins.rest_noise import with_rest_noise

    assert main(["import", "gnss-imu", str(REAL / "gnss-imu-drive-0708"), str(tmp_path / "d")]) == 0
    full = read_drive(tmp_path / "d", with_truth=False)
    opts = full.config.estimator
    drive = with_rest_noise(full, opts)
    raised, report = with_innovation_noise(drive, opts)
    print(report)
    assert report["nis_per_dof"]["1"] > opts.alignment.innovation_nis_trigger
    assert 1.5 < report["scale"] < opts.alignment.max_innovation_noise_scale
    assert 0.8 < nis_ratio(raised, opts) < 1.2


def test_vehnav_evaluate_on_both_real_drives(d0708, rav4, tmp_path, capsys):
    """`vehnav evaluate` with its defaults on both real drives: drive 0708 (no truth.csv)
    against its own RTK fixes, the 60-s RAV4 segment against the reference; the start left
    out of the with-GNSS statistics is a quarter of these short solutions (60 s left nothing
    of the RAV4's)."""
    from vehnav.cli import main as cli_main
    from vehnav.io.drive_dir import write_drive
    from vehnav.io.solution_csv import read_solution_csv

    root_0708 = write_drive(d0708, tmp_path / "d0708")
    for name, root, tol in (("0708", root_0708, 0.15), ("rav4", rav4.root, 1.0)):
        out = tmp_path / f"sol-{name}"
        assert cli_main(["solve", str(root), "--mode", "ekf", "-q", "--out", str(out)]) == 0
        assert cli_main(["evaluate", str(root), str(out / "solution.csv"), "--no-plot"]) == 0
        rep = json.loads((out / "evaluation.json").read_text())["solution"]
        text = capsys.readouterr().out
        print(name, rep["reference"], rep["skip_start_s"], rep["rms_horizontal_with_gnss_m"])
        if name == "0708":
            assert rep["reference"] == "gnss_fix" and "against gnss_fix.csv's fixes" in text
        else:
            assert rep["reference"] == "truth" and "[truth] time_offset_s = -0.12" in text
        t = read_solution_csv(out / "solution.csv").t_gps_s     # both solutions are shorter than 240 s
        assert rep["skip_start_s"] == pytest.approx(0.25 * (t[-1] - t[0])) and rep["skip_start_s"] < 60.0
        assert rep["rms_horizontal_with_gnss_m"] < tol
