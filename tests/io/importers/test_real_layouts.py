"""comma2k19 and GNSS_IMU layouts on the cuts in tests/io/importers/data (their licences
beside them): times, axes, truth frame, the named errors of a wrong setting or time system."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from tests.io.importers.conftest import DATA
from vehnav import frames
from vehnav.io.drive_dir import read_drive, read_imu, read_truth, read_wheels
from vehnav.io.importers import comma2k19, gnss_imu, timebase
from vehnav.io.importers.errors import ImportInputError
from vehnav.io.importers.write import write_imported
from vehnav.io.output_dir import OutputError

COMMA = DATA / "comma2k19-cut"
COMMA_30S = DATA / "comma2k19-30s"
GNSS_IMU = DATA / "gnss-imu-cut"


def test_comma2k19_cut(tmp_path):
    imp = comma2k19.run(COMMA)
    src_t = np.load(COMMA / "processed_log/IMU/accelerometer/t")
    acc_dev = np.load(COMMA / "processed_log/IMU/accelerometer/value")
    gt, ft = np.load(COMMA / "global_pose/frame_gps_times"), np.load(COMMA / "global_pose/frame_times")
    offset = float(np.median(gt[:, 0] * 604800 + gt[:, 1] - ft))
    t, gyro_b, acc_b = imp.imu
    np.testing.assert_allclose(t, src_t + offset, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(acc_b, np.column_stack([acc_dev[:, 1], acc_dev[:, 0], -acc_dev[:, 2]]))  # FRD -> RFU
    # fixes: UTC + 18 s, single, the assumed sigmas
    ub = np.load(COMMA / "processed_log/GNSS/live_gnss_ublox/value")
    np.testing.assert_allclose(imp.fixes.t_gps_s, ub[:, 3] / 1000 - timebase.UNIX_TO_GPS_S + 18.0, atol=1e-6)
    assert imp.fixes.quality_counts() == {"single": ub.shape[0]}
    # velocity: east/north from the speed and the bearing (clockwise from north), no vertical
    ve, vn = imp.fixes.vel_enu_mps.T
    np.testing.assert_allclose(np.hypot(ve, vn), ub[:, 2], rtol=1e-12)
    np.testing.assert_allclose(np.degrees(np.arctan2(ve, vn)) % 360.0, ub[:, 5] % 360.0, atol=1e-9)
    assert imp.fixes.sigma_vel_enu_mps.shape == (ub.shape[0], 2)
    # truth: the forward axis of R_e_b along the reference velocity, the fixes within metres of it
    tt, r, v, q = imp.truth
    fwd = np.einsum("kij,j->ki", frames.dcm_from_quat(q), np.array([0.0, 1.0, 0.0]))
    cos = np.sum(fwd * v, axis=1) / np.linalg.norm(v, axis=1)
    assert np.all(cos > np.cos(np.radians(10)))
    r_fix = np.column_stack([np.interp(imp.fixes.t_gps_s, tt, r[:, j]) for j in range(3)])
    llh = np.column_stack([np.radians(imp.fixes.lat_deg), np.radians(imp.fixes.lon_deg), imp.fixes.h_m])
    assert np.median(np.linalg.norm(frames.llh_to_ecef(llh) - r_fix, axis=1)) < 5.0
    out = write_imported(imp, tmp_path / "rav4")
    tr = read_truth(out / "truth.csv")
    np.testing.assert_allclose(tr.q_e_b, q, atol=1e-15)
    assert read_wheels(out / "wheels.csv").speed_mps.shape[1] == 4
    text = (out / "drive.toml").read_text()
    assert "rear_axle_lever_b_m = [0.0, 0.0, 0.0]        # unknown: 0 assumed" in text
    assert "antenna_lever_b_m = [0.0, 0.0, 0.0]          # unknown: 0 assumed" in text
    # the reference's clock: measured against the fixes, written as [truth] time_offset_s, applied on reading
    line = next(r for r in imp.report if "match global_pose" in r)
    delta = float(line.split("match global_pose ")[1].split(" s later")[0])
    assert f"time_offset_s = {round(-delta, 4)}" in text
    rd = read_drive(out)
    np.testing.assert_allclose(rd.truth.t_gps_s, tt - delta, rtol=0, atol=1e-4)
    shifted = np.column_stack([np.interp(imp.fixes.t_gps_s + delta, tt, r[:, j]) for j in range(3)])
    assert (np.median(np.linalg.norm(frames.llh_to_ecef(llh) - shifted, axis=1))
            < np.median(np.linalg.norm(frames.llh_to_ecef(llh) - r_fix, axis=1)))


def test_comma2k19_boot_clock_from_the_wheel_speeds(tmp_path):
    """The first 30 s of segment 40 (8 -> 19 m/s): the wheel speeds match the fixes' speed
    ~0.1 s later; the same offset is written for the boot-stamped IMU and wheels and applied
    on reading (the files keep the logged stamps); about the reference's own clock offset
    (+0.114 s on this cut); ``[clock] align_boot = false`` writes none. The 5-s cut (7
    pairs of fixes while moving) is "not measured" and says so."""
    imp = comma2k19.run(COMMA_30S)
    line = next(r for r in imp.report if "wheel speeds (mean of four) match" in r)
    lag = float(line.split("speed ")[1].split(" s later")[0])
    assert 0.07 < lag < 0.13
    ref = next(r for r in imp.report if "match global_pose" in r)
    assert abs(lag - float(ref.split("match global_pose ")[1].split(" s later")[0])) < 0.04
    key = dict((k, v) for k, v, _ in imp.tables["wheels"])["time_offset_s"]
    assert key == pytest.approx(-lag, abs=5e-4)
    out = write_imported(imp, tmp_path / "rav4")
    text = (out / "drive.toml").read_text()
    assert text.count(f"time_offset_s = {key} ") == 2           # [imu] and [wheels]
    d = read_drive(out, with_truth=False)
    assert d.config.imu.time_offset_s == d.config.wheels.time_offset_s == key
    np.testing.assert_allclose(d.imu.t_gps_s, read_imu(out / "imu.csv").t_gps_s + key, rtol=0, atol=1e-6)
    np.testing.assert_allclose(d.wheels.t_gps_s, read_wheels(out / "wheels.csv").t_gps_s + key, rtol=0, atol=1e-6)
    (tmp_path / "s.toml").write_text("[clock]\nalign_boot = false\n")
    off = comma2k19.run(COMMA_30S, tmp_path / "s.toml")
    assert any("not applied ([clock] align_boot = false)" in r for r in off.report)
    assert dict((k, v) for k, v, _ in off.tables["imu"])["time_offset_s"] == 0.0
    assert "time_offset_s" not in {k for k, _, _ in off.tables["wheels"]}
    short = comma2k19.run(COMMA)
    assert any("boot clock against the u-blox fixes not measured (7 pairs of fixes faster than 3 m/s" in r
               for r in short.report)


@pytest.mark.parametrize("settings, pattern", [
    ('[axes]\nconvention = "FLU"\n', r"accelerometer/value: gravity check: with axes = \"FLU\" the specific "
                                       r"force .* along b's -Z: the up axis is wrong"),
    ('[wheels]\nunit = "km/h"\n', r"wheel_speed/value: wheel-speed check: the median wheel speed is "
                                    r"0\.27\d* x the GNSS speed while moving, expected 0\.8-1\.25: not m/s\?"),
    ('[reference]\nmax_clock_offset_s = 0.05\n', r"global_pose/frame_gps_times: clock check: the u-blox fixes match "
                                                  r"global_pose \+0\.\d+ s later .* more than \[reference\] "
                                                  r"max_clock_offset_s = 0\.05 s"),
    ('[clock]\nmax_offset_s = 0.05\n', r"wheel_speed/value: clock check: the wheel speeds match the u-blox fixes' "
                                        r"speed \+0\.\d+ s later, more than \[clock\] max_offset_s = 0\.05 s"),
], ids=["axes_FLU_is_the_gravity_error", "km_per_h_wheels_is_the_wheel_error", "clock_offset_over_the_limit",
        "boot_clock_over_the_limit"])
def test_comma2k19_wrong_setting_is_the_check_that_names_it(tmp_path, settings, pattern):
    (tmp_path / "s.toml").write_text(settings)
    with pytest.raises(ImportInputError, match=pattern):
        comma2k19.run(COMMA_30S if "[clock]" in settings else COMMA, tmp_path / "s.toml")


def test_comma2k19_utc_off_by_a_second_is_the_time_error(tmp_path):
    seg = tmp_path / "seg"
    shutil.copytree(COMMA, seg)
    p = seg / "processed_log/GNSS/live_gnss_ublox/value"
    v = np.load(p)
    v[:, 3] += 1000.0                                     # a wrong leap-second count
    with open(p, "wb") as fh:
        np.save(fh, v)
    with pytest.raises(ImportInputError, match=r"live_gnss_ublox/value, line \d+: time check: fix epoch \(UTC \+ 18 leap "
                       r"s\) minus its log time \(boot \+ offset\) is \+0\.\d+ s, expected -1\.\.0 s: the UTC -> GPST "
                       r"leap seconds or the boot offset is wrong"):
        comma2k19.run(seg)


def test_gnss_imu_cut(tmp_path):
    imp = gnss_imu.run(GNSS_IMU)
    raw = np.loadtxt(GNSS_IMU / "imu_0001.csv", delimiter=",")
    tag = timebase.read_timetag(GNSS_IMU / "imu_0001.csv.tag")
    t, gyro_b, acc_b = imp.imu
    assert t[0] == pytest.approx(tag.start_gpst_s - 0.125, abs=1e-9)
    assert t[-1] == pytest.approx(tag.end_gpst_s - 0.125, abs=1e-9)
    g = frames.G0_MPS2
    np.testing.assert_allclose(acc_b, np.column_stack([raw[:, 1], -raw[:, 0], raw[:, 2]]) * g, rtol=1e-15)  # BRU
    np.testing.assert_allclose(gyro_b, np.radians(np.column_stack([raw[:, 4], -raw[:, 3], raw[:, 5]])), rtol=1e-15)
    assert len(imp.fixes) == 40 and imp.fixes.vel_enu_mps is not None
    out = write_imported(imp, tmp_path / "d")
    np.testing.assert_array_equal(read_imu(out / "imu.csv").acc_mps2, acc_b)
    text = (out / "drive.toml").read_text()
    assert "antenna_lever_b_m = [-0.05, 0.0, 0.0]" in text and "gyro_arw_deg_per_sqrt_h = 0.228" in text
    # re-import with the written settings gives the same drive
    again = gnss_imu.run(GNSS_IMU, out / "import.toml")
    np.testing.assert_array_equal(again.imu[2], acc_b)
    with pytest.raises(OutputError, match=r"holds an imported drive already; --force replaces it"):
        write_imported(again, out)
    write_imported(again, out, force=True)


def test_output_is_refused_over_other_data_and_the_input(tmp_path):
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    imp = gnss_imu.run(GNSS_IMU)
    with pytest.raises(OutputError, match=r"busy: not empty and not an imported drive directory \(no import.toml\)"):
        write_imported(imp, tmp_path / "busy")
    assert (tmp_path / "busy" / "notes.txt").read_text() == "mine"
    with pytest.raises(OutputError, match=r"would overlap the input"):
        write_imported(imp, GNSS_IMU / "out")


def test_gnss_imu_wrong_tag_file(tmp_path):
    d = tmp_path / "g"
    shutil.copytree(GNSS_IMU, d)
    (d / "imu_0001.csv.tag").write_bytes(b"NOT A TAG" + bytes(80))
    with pytest.raises(ImportInputError, match=r"imu_0001.csv.tag: not an RTKLIB TIMETAG file"):
        gnss_imu.run(d)
