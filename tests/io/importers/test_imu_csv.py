"""imu-csv: round trip of a simulated IMU written in a sensor's axes and units; every axis
convention; the named errors of a wrong unit, axis or sign; bad lines; time bases."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from tests.io.importers.conftest import pos_text, sensor_csv, settings_text, truth_pos
from vehnav import frames
from vehnav.io.importers import axes, imu_csv, timebase
from vehnav.io.importers.errors import ImportInputError
from vehnav.io.importers.write import write_imported
from vehnav.io.drive_dir import read_imu

G, DEG = frames.G0_MPS2, math.pi / 180.0


@pytest.fixture()
def workdir(tmp_path, sim_drive):
    t, llh = truth_pos(sim_drive)
    (tmp_path / "track.pos").write_text(pos_text(t, llh))
    return tmp_path


def _import(workdir, drive, axes_code="FRD", R=None, acc=("g", G), gyro=("deg/s", DEG), settings=None, **kw):
    R = axes.R_b_s_from_axes(axes_code) if R is None else R
    sensor_csv(workdir / "imu_in.csv", drive, R, acc[1], gyro[1], **kw)
    (workdir / "s.toml").write_text(settings or settings_text(axes_code, acc[0], gyro[0]))
    return imu_csv.run(workdir / "imu_in.csv", workdir / "s.toml")


def test_round_trip_frd_g_degps(workdir, sim_drive, tmp_path):
    imp = _import(workdir, sim_drive)
    np.testing.assert_array_equal(imp.imu[0], sim_drive.imu.t_gps_s)
    np.testing.assert_allclose(imp.imu[1], sim_drive.imu.gyro_radps, rtol=0, atol=1e-15)
    np.testing.assert_allclose(imp.imu[2], sim_drive.imu.acc_mps2, rtol=0, atol=1e-13)
    assert any(r.startswith("yaw rate: gyro Z vs GNSS heading rate correlation +") for r in imp.report)
    assert any(r.startswith("forward axis: accelerometer Y vs GNSS speed change correlation +") for r in imp.report)
    out = write_imported(imp, tmp_path / "out")
    back = read_imu(out / "imu.csv")          # the drive directory's own reader
    np.testing.assert_array_equal(back.gyro_radps, imp.imu[1])
    np.testing.assert_array_equal(back.acc_mps2, imp.imu[2])


@pytest.mark.parametrize("code", ["FLU", "BRU", "RFU", "LBU", "FRD", "DFR"])
def test_every_axis_code_gives_the_same_b_data(workdir, sim_drive, code):
    imp = _import(workdir, sim_drive, code, acc=("m/s^2", 1.0), gyro=("rad/s", 1.0))
    np.testing.assert_allclose(imp.imu[2], sim_drive.imu.acc_mps2, atol=1e-12)


def test_rpy_and_matrix_equal_the_axis_code(workdir, sim_drive):
    R = axes.R_b_s_from_axes("BRU")
    np.testing.assert_allclose(axes.R_b_s_from_rpy_deg(0.0, 0.0, -90.0), R, atol=1e-15)   # x back = yaw -90 of x right
    for key, value in (("rpy_deg", "[0.0, 0.0, -90.0]"), ("matrix", str(R.tolist()))):
        text = settings_text("BRU").replace('convention = "BRU"', f"{key} = {value}")
        imp = _import(workdir, sim_drive, "BRU", settings=text, acc=("m/s^2", 1.0), gyro=("rad/s", 1.0))
        np.testing.assert_allclose(imp.imu[1], sim_drive.imu.gyro_radps, atol=1e-15)


def test_left_handed_code_is_refused():
    assert axes.axes_problem("RBU") == ("axes 'RBU' is left-handed (x cross y = -z): no IMU has such axes; flip one "
                                       "letter (e.g. x back, y right, z up is \"BRU\")")


@pytest.mark.parametrize("declared, pattern", [
    # acc in g declared m/s^2: the gravity check names the unit the values fit
    (("FRD", "m/s^2", "deg/s"), r"imu_in.csv: gravity check: the specific force over .* is 1\.0\d* m/s\^2 "
                                r"after the unit conversion .*: the file's values fit \[units\] acc = \"g\""),
    # gyro in deg/s declared rad/s: the yaw-rate slope names the unit
    (("FRD", "g", "rad/s"), r"yaw-rate check: the gyro Z is 5\d\.\d+ x the GNSS heading rate .*"
                            r"the file's values fit \[units\] gyro = \"deg/s\""),
    # z down declared up: the gravity check names the axes the data fit
    (("FLU", "g", "deg/s"), r"gravity check: with axes = \"FLU\" the specific force .* points 1\d\d deg "
                            r"away from b's \+Z \(up\), along b's -Z: the up axis is wrong, the data fit axes = \"FRD\""),
], ids=["acc_g_declared_mps2", "gyro_degps_declared_radps", "z_down_declared_up"])
def test_a_wrong_unit_or_axis_setting_is_the_check_that_names_it(workdir, sim_drive, declared, pattern):
    """An FRD file in g and deg/s imported with one wrong setting: the error names the check
    and the setting the data fit."""
    sensor_csv(workdir / "imu_in.csv", sim_drive, axes.R_b_s_from_axes("FRD"), G, DEG)
    (workdir / "s.toml").write_text(settings_text(*declared))
    with pytest.raises(ImportInputError, match=pattern):
        imu_csv.run(workdir / "imu_in.csv", workdir / "s.toml")


def test_clockwise_gyro_is_the_yaw_sign_error(workdir, sim_drive):
    """A gyro whose rates are left-handed (clockwise positive): gravity is fine, the yaw
    rate correlates -1 with the GNSS heading rate."""
    sensor_csv(workdir / "imu_in.csv", sim_drive, axes.R_b_s_from_axes("FRD"), G, DEG, gyro_sign=-1.0)
    (workdir / "s.toml").write_text(settings_text("FRD", "g", "deg/s"))
    with pytest.raises(ImportInputError, match=r"yaw-rate check: with axes = \"FRD\" the gyro Z correlates -1\.00 with the "
                       r"GNSS heading rate .*: the gyro's z axis points down while gravity puts the accelerometer's \+Z "
                       r"up: the gyro turns the other way \(clockwise positive\?\); set \[units\] gyro_sign = -1"):
        imu_csv.run(workdir / "imu_in.csv", workdir / "s.toml")
    (workdir / "s.toml").write_text(settings_text("FRD", "g", "deg/s").replace("[units]", "[units]\ngyro_sign = -1"))
    imp = imu_csv.run(workdir / "imu_in.csv", workdir / "s.toml")
    np.testing.assert_allclose(imp.imu[1], sim_drive.imu.gyro_radps, atol=1e-15)


def test_backward_y_is_the_forward_axis_error(workdir, sim_drive):
    sensor_csv(workdir / "imu_in.csv", sim_drive, axes.R_b_s_from_axes("RFU"), 1.0, 1.0)
    (workdir / "s.toml").write_text(settings_text("LBU"))
    with pytest.raises(ImportInputError, match=r"forward-axis check: with axes = \"LBU\" the accelerometer Y correlates "
                       r"-1\.00 with the GNSS speed change .*: the y axis points backwards, the data fit axes = \"RFU\""):
        imu_csv.run(workdir / "imu_in.csv", workdir / "s.toml")


def test_bad_field_names_file_and_line(workdir, sim_drive):
    p = sensor_csv(workdir / "imu_in.csv", sim_drive, np.eye(3))
    lines = p.read_text().splitlines()
    f = lines[41].split(",")
    f[2] = "abc"
    lines[41] = ",".join(f)
    p.write_text("\n".join(lines) + "\n")
    (workdir / "s.toml").write_text(settings_text())
    with pytest.raises(ImportInputError) as e:
        imu_csv.run(p, workdir / "s.toml")
    assert str(e.value) == f"{p}, line 42: field 3 (acc_y) 'abc' is not a number"


def test_short_row_and_nan_row(workdir, sim_drive):
    p = sensor_csv(workdir / "imu_in.csv", sim_drive, np.eye(3))
    lines = p.read_text().splitlines()
    lines[10] = ",".join(lines[10].split(",")[:4])
    p.write_text("\n".join(lines) + "\n")
    (workdir / "s.toml").write_text(settings_text())
    with pytest.raises(ImportInputError, match=r"imu_in.csv, line 11: 4 fields, expected at least 7"):
        imu_csv.run(p, workdir / "s.toml")
    lines = sensor_csv(workdir / "imu_in.csv", sim_drive, np.eye(3)).read_text().splitlines()
    for k in (20, 21):
        f = lines[k].split(",")
        f[5] = "nan" if k == 20 else ""
        lines[k] = ",".join(f)
    p.write_text("\n".join(lines) + "\n")
    imp = imu_csv.run(p, workdir / "s.toml")
    assert imp.imu[0].size == sim_drive.imu.t_gps_s.size - 2
    assert f"{p}: 2 row(s) with an empty or NaN field dropped (lines 21, 22)" in imp.report


def test_time_not_increasing_names_the_line(workdir, sim_drive):
    t = sim_drive.imu.t_gps_s.copy()
    t[100] = t[99]
    p = sensor_csv(workdir / "imu_in.csv", sim_drive, np.eye(3), time_values=t)
    (workdir / "s.toml").write_text(settings_text())
    with pytest.raises(ImportInputError, match=r"imu_in.csv, line 102: time .* is the same as the previous row's "
                       r"\(line 101\); 1 such row\(s\): times must increase"):
        imu_csv.run(p, workdir / "s.toml")


def test_utc_boot_and_tow_time_bases(workdir, sim_drive):
    t = sim_drive.imu.t_gps_s
    unix = t + timebase.UNIX_TO_GPS_S - 18.0                      # UTC in 2010 (GPS - UTC = 15 s)
    leap = float(timebase.leap_seconds_at_unix_utc(unix[0]))
    assert leap == 15.0
    for base, values, extra in (("utc", t + timebase.UNIX_TO_GPS_S - leap, ""),
                                ("boot", t - 962000000.0, "boot_offset_s = 962000000.0"),
                                ("gps_tow", t % 604800.0, f"gps_week = {int(t[0] // 604800)}")):
        sensor_csv(workdir / "imu_in.csv", sim_drive, np.eye(3), time_values=values)
        (workdir / "s.toml").write_text(settings_text("RFU", base=base, extra=extra))
        imp = imu_csv.run(workdir / "imu_in.csv", workdir / "s.toml")
        np.testing.assert_allclose(imp.imu[0], t, rtol=0, atol=2e-6)


def _tag(path, start_gpst_s, last_tick_ms):
    sec = int(start_gpst_s + timebase.UNIX_TO_GPS_S)
    frac = start_gpst_s + timebase.UNIX_TO_GPS_S - sec
    head = b"TIMETAG RTKLIB demo5".ljust(60, b"\0")
    path.write_bytes(head + struct.pack("<IId", 123, sec, frac) + struct.pack("<II", 10, 0)
                     + struct.pack("<II", last_tick_ms, 999))


def test_ticks_through_a_timetag_file_and_the_delay(workdir, sim_drive):
    t = sim_drive.imu.t_gps_s
    ticks = 5000.0 + np.round((t - t[0]) * 1000.0)
    sensor_csv(workdir / "imu_in.csv", sim_drive, np.eye(3), time_values=ticks)
    _tag(workdir / "imu_in.csv.tag", float(t[0]), int(ticks[-1] - ticks[0]))
    extra = 'timetag_file = "imu_in.csv.tag"\ndelay_s = -0.125'
    (workdir / "s.toml").write_text(settings_text("RFU", base="ticks", extra=extra))
    imp = imu_csv.run(workdir / "imu_in.csv", workdir / "s.toml")
    np.testing.assert_allclose(imp.imu[0], t - 0.125, rtol=0, atol=2e-6)
    _tag(workdir / "imu_in.csv.tag", float(t[0]), int((ticks[-1] - ticks[0]) * 1.01))
    with pytest.raises(ImportInputError, match=r"the tick counter spans 59\.99 s at tick_hz = 1000, the TIMETAG file "
                       r"60\.589 s: more than 0\.2% apart"):
        imu_csv.run(workdir / "imu_in.csv", workdir / "s.toml")


def test_settings_errors_name_file_line_and_key(workdir, sim_drive):
    from vehnav.config import ConfigError

    sensor_csv(workdir / "imu_in.csv", sim_drive, np.eye(3))
    (workdir / "s.toml").write_text(settings_text().replace('acc = "m/s^2"', 'acc = "G"'))
    with pytest.raises(ConfigError) as e:
        imu_csv.run(workdir / "imu_in.csv", workdir / "s.toml")
    assert str(e.value) == (f"{workdir / 's.toml'}, line 13: [units] key 'acc': must be one of 'm/s^2', 'g', 'mg', "
                            "got 'G'")
    (workdir / "s.toml").write_text(settings_text().replace("[units]", "[units]\ngyr = 1"))
    with pytest.raises(ConfigError, match=r"line 13: \[units\] unknown key 'gyr' \(did you mean 'gyro'\?\)"):
        imu_csv.run(workdir / "imu_in.csv", workdir / "s.toml")


def test_node_rate_is_the_fix_rate_only_for_rtk_fixed_fixes(sim_drive):
    from vehnav.io.importers.fixes import Fixes, estimator_rows

    t, llh = truth_pos(sim_drive, rate_hz=5.0)
    n = t.size
    for q, want in ((1, 5.0), (5, 1.0)):
        f = Fixes(t, np.degrees(llh[:, 0]), np.degrees(llh[:, 1]), llh[:, 2], np.full((n, 3), 0.01),
                  quality=np.full(n, q))
        (row,) = estimator_rows(f)
        assert row[:2] == ("node_rate_hz", want)
