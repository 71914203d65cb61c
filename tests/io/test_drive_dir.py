"""Drive directory: exact round trip and every DriveFormatError case with its line number."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from vehnav import frames
from vehnav.config import ConfigError, Outage, Sensors, paper_config
from vehnav.drive import Drive, GlyrsStream, GnssFixStream, ImuStream, Truth, WheelStream
from vehnav.io.csvtable import DriveFormatError
from vehnav.io.drive_dir import read_drive, write_drive

T0 = 961977600.0  # 2010-07-01 00:00 GPS time, in GPS seconds


def make_drive(n_imu=500, seed=0) -> Drive:
    rng = np.random.default_rng(seed)
    t_imu = T0 + np.arange(n_imu) * 0.01
    t20 = T0 + np.arange(n_imu // 5) * 0.05
    n20 = t20.size
    cfg = dataclasses.replace(
        paper_config(), sensors=Sensors(imu=True, wheels=True, glyrs=True, gnss=False, gnss_fix=True),
        outages=(Outage(T0 + 1.0, T0 + 3.0, "1"),))
    q = rng.normal(size=(n_imu, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    return Drive(
        config=cfg,
        imu=ImuStream(t_imu, rng.normal(size=(n_imu, 3)) * 1e-3, rng.normal(size=(n_imu, 3)) + [0, 0, 9.8]),
        wheels=WheelStream(t20, np.abs(rng.normal(size=(n20, 4))) * 10),
        glyrs=GlyrsStream(t20, rng.normal(size=n20), rng.normal(size=n20), rng.normal(size=n20) * 0.1),
        gnss_fix=GnssFixStream(t20, 51.08 + rng.normal(size=n20) * 1e-5, -114.13 + rng.normal(size=n20) * 1e-5,
                               1100 + rng.normal(size=n20), np.full((n20, 3), 0.02)),
        truth=Truth(t_imu, frames.llh_to_ecef([0.89, -1.99, 1100.0]) + rng.normal(size=(n_imu, 3)),
                    rng.normal(size=(n_imu, 3)), q, {"slip_rear_rad": rng.normal(size=n_imu) * 0.1}),
    )


def test_round_trip_is_exact(tmp_path):
    d = make_drive()
    write_drive(d, tmp_path / "d")
    r = read_drive(tmp_path / "d")
    assert r.config == d.config
    for name in ("imu", "wheels", "glyrs", "gnss_fix", "truth"):
        a, b = getattr(d, name), getattr(r, name)
        for f in dataclasses.fields(a):
            va, vb = getattr(a, f.name), getattr(b, f.name)
            if isinstance(va, dict):
                assert va.keys() == vb.keys()
                for k in va:
                    assert np.array_equal(va[k], vb[k])
            else:
                assert np.array_equal(va, vb), (name, f.name)
    assert r.truth is not None and read_drive(tmp_path / "d", with_truth=False).truth is None
    assert "1: 961977601.0 .. 961977603.0 GPS s (2 s)" in r.summary()


def test_speed_csv_round_trip(tmp_path):
    """speed.csv (one vehicle speed) reads as four equal wheels and writes back as one column."""
    d = make_drive()
    v = d.wheels.speed_mps[:, 2]
    cfg = dataclasses.replace(d.config, sensors=dataclasses.replace(d.config.sensors, speed=True))
    d = dataclasses.replace(d, config=cfg, speed=WheelStream(d.wheels.t_gps_s, np.repeat(v[:, None], 4, axis=1)))
    write_drive(d, tmp_path / "d")
    assert (tmp_path / "d" / "speed.csv").read_text().splitlines()[0] == "t_gps_s,speed_mps"
    r = read_drive(tmp_path / "d")
    assert np.array_equal(r.speed.speed_mps, d.speed.speed_mps) and np.array_equal(r.speed.t_gps_s, d.speed.t_gps_s)
    assert "speed" in r.streams()


def test_imu_time_offset_moves_the_imu_stamps_only(tmp_path):
    """[imu] time_offset_s is added to the IMU stamps on reading (the other streams keep
    theirs), imu.csv keeps the logged stamps, and writing the drive back does not add it twice."""
    from vehnav.io.drive_dir import read_imu

    d = make_drive()
    write_drive(d, tmp_path / "d")
    cfg_path = tmp_path / "d" / "drive.toml"
    imu_part, wheels_part = cfg_path.read_text().split("[wheels]")     # [wheels] has its own time_offset_s
    assert imu_part.count("time_offset_s = 0.0\n") == 1
    cfg_path.write_text(imu_part.replace("time_offset_s = 0.0\n", "time_offset_s = -0.085\n") + "[wheels]" + wheels_part)
    r = read_drive(tmp_path / "d")
    assert r.config.imu.time_offset_s == -0.085
    np.testing.assert_allclose(r.imu.t_gps_s, d.imu.t_gps_s - 0.085, rtol=0, atol=1e-6)
    assert np.array_equal(r.wheels.t_gps_s, d.wheels.t_gps_s) and np.array_equal(r.gnss_fix.t_gps_s, d.gnss_fix.t_gps_s)
    assert np.array_equal(read_imu(tmp_path / "d" / "imu.csv").t_gps_s, d.imu.t_gps_s)
    again = read_drive(write_drive(r, tmp_path / "again"))
    np.testing.assert_allclose(again.imu.t_gps_s, r.imu.t_gps_s, rtol=0, atol=1e-6)
    np.testing.assert_allclose(read_imu(tmp_path / "again" / "imu.csv").t_gps_s, d.imu.t_gps_s, rtol=0, atol=1e-6)
    moved = r.with_imu_time_offset(0.02)        # the estimators' shift keeps the config in step
    assert moved.config.imu.time_offset_s == pytest.approx(-0.065)
    np.testing.assert_allclose(moved.imu.t_gps_s, d.imu.t_gps_s - 0.065, rtol=0, atol=1e-6)
    write_drive(moved, tmp_path / "moved")
    np.testing.assert_allclose(read_imu(tmp_path / "moved" / "imu.csv").t_gps_s, d.imu.t_gps_s, rtol=0, atol=1e-6)


@pytest.mark.parametrize("table, stream, other, offset, bad, error", [
    ("truth", "truth", "imu", -0.12, 18.0, r"\[truth\].*time_offset_s.*must be within \[-10, 10\].*time-system slip"),
    ("wheels", "wheels", "imu", -0.11, 1.5, r"\[wheels\].*time_offset_s.*must be within \[-1, 1\].*time-base slip"),
], ids=["truth", "wheels"])
def test_table_time_offset_moves_its_stream_only(tmp_path, table, stream, other, offset, bad, error):
    """``[truth]`` / ``[wheels] time_offset_s`` is added to truth.csv's / wheels.csv's stamps
    on reading (a reference on its own clock, wheel speeds logged late: onto the fixes'
    clock), no other stream moves, the file keeps the logged stamps, a drive written back
    does not add it twice; out of its bounds it is a ConfigError naming the table."""
    from vehnav.config import TruthSpec
    from vehnav.io.drive_dir import read_truth, read_wheels

    d = make_drive()
    spec = TruthSpec(time_offset_s=offset) if table == "truth" else dataclasses.replace(d.config.wheels,
                                                                                       time_offset_s=offset)
    s0 = getattr(d, stream)
    logged_t = s0.t_gps_s - offset                                   # the file's stamps
    write_drive(dataclasses.replace(d, config=dataclasses.replace(d.config, **{table: spec})), tmp_path / "d")
    reader = read_truth if stream == "truth" else read_wheels
    np.testing.assert_allclose(reader(tmp_path / "d" / f"{stream}.csv").t_gps_s, logged_t, rtol=0, atol=1e-6)
    r = read_drive(tmp_path / "d")
    assert getattr(r.config, table).time_offset_s == offset
    np.testing.assert_allclose(getattr(r, stream).t_gps_s, s0.t_gps_s, rtol=0, atol=1e-6)
    for name in (other, "gnss_fix"):
        assert np.array_equal(getattr(r, name).t_gps_s, getattr(d, name).t_gps_s)
    again = read_drive(write_drive(r, tmp_path / "again"))
    np.testing.assert_allclose(getattr(again, stream).t_gps_s, s0.t_gps_s, rtol=0, atol=1e-6)
    text = (tmp_path / "d" / "drive.toml").read_text()
    (tmp_path / "d" / "drive.toml").write_text(text.replace(f"time_offset_s = {offset}", f"time_offset_s = {bad}"))
    with pytest.raises(ConfigError, match=error):
        read_drive(tmp_path / "d")


@pytest.fixture()
def drive_dir(tmp_path) -> Path:
    return write_drive(make_drive(n_imu=50), tmp_path / "d")


def _edit(path: Path, fn):
    lines = path.read_text().split("\n")
    path.write_text("\n".join(fn(lines)))


def _raises(root, line, fragment, file="imu.csv"):
    with pytest.raises(DriveFormatError) as ei:
        read_drive(root)
    e = ei.value
    assert Path(e.path).name == file, str(e)
    assert e.line == line, str(e)
    assert fragment in str(e), str(e)
    return e


def test_missing_column(drive_dir):
    _edit(drive_dir / "imu.csv", lambda L: [L[0].replace(",acc_z_mps2", "")] + [",".join(l.split(",")[:-1]) for l in L[1:]])
    _raises(drive_dir, 1, "missing column(s) acc_z_mps2")


def test_extra_column(drive_dir):
    _edit(drive_dir / "wheels.csv", lambda L: [L[0] + ",temp_c"] + [l + ",1" if l else l for l in L[1:]])
    _raises(drive_dir, 1, "unexpected column(s) temp_c", "wheels.csv")


def test_row_with_wrong_field_count(drive_dir):
    def f(L):
        L[7] = ",".join(L[7].split(",")[:-2])
        return L
    _edit(drive_dir / "imu.csv", f)
    _raises(drive_dir, 8, "expected 7 comma-separated fields, found 5")


def test_row_with_too_many_fields(drive_dir):
    def f(L):
        L[4] = L[4] + ",3.0"
        return L
    _edit(drive_dir / "glyrs.csv", f)
    _raises(drive_dir, 5, "expected 4 comma-separated fields, found 5", "glyrs.csv")


def test_non_numeric_field(drive_dir):
    def f(L):
        p = L[11].split(",")
        p[2] = "abc"
        L[11] = ",".join(p)
        return L
    _edit(drive_dir / "imu.csv", f)
    _raises(drive_dir, 12, "field 3 ('abc') is not a number")


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf", "NaN"])
def test_nan_and_inf(drive_dir, bad):
    def f(L):
        p = L[3].split(",")
        p[1] = bad
        L[3] = ",".join(p)
        return L
    _edit(drive_dir / "wheels.csv", f)
    _raises(drive_dir, 4, "NaN and infinity are not allowed", "wheels.csv")


def test_empty_field(drive_dir):
    def f(L):
        p = L[3].split(",")
        p[1] = ""
        L[3] = ",".join(p)
        return L
    _edit(drive_dir / "wheels.csv", f)
    _raises(drive_dir, 4, "is not a number", "wheels.csv")


def test_duplicate_timestamp_reported_with_line(drive_dir):
    def f(L):
        p = L[6].split(",")
        p[0] = L[5].split(",")[0]
        L[6] = ",".join(p)
        return L
    _edit(drive_dir / "imu.csv", f)
    e = _raises(drive_dir, 7, "duplicate of line 6")
    assert "1 row(s) are not" in str(e)


def test_out_of_order_rows_all_reported(drive_dir):
    def f(L):
        L[10], L[11] = L[11], L[10]
        L[20], L[21] = L[21], L[20]
        return L
    _edit(drive_dir / "imu.csv", f)
    e = _raises(drive_dir, 12, "earlier than line 11")
    assert "line 22: t_gps_s" in str(e) and "2 row(s) are not" in str(e)


def test_empty_file_and_header_only(drive_dir):
    (drive_dir / "glyrs.csv").write_text("")
    _raises(drive_dir, None, "empty file", "glyrs.csv")
    (drive_dir / "glyrs.csv").write_text("t_gps_s,gl1_mps2,gl2_mps2,yaw_rate_radps\n")
    _raises(drive_dir, None, "no data rows", "glyrs.csv")


def test_blank_line_inside(drive_dir):
    def f(L):
        L.insert(9, "")
        return L
    _edit(drive_dir / "imu.csv", f)
    _raises(drive_dir, 10, "empty line inside the table")


def test_declared_stream_missing(drive_dir):
    (drive_dir / "wheels.csv").unlink()
    _raises(drive_dir, None, "declares [sensors] wheels = true", "wheels.csv")


def test_gnss_declared_but_rinex_missing(drive_dir):
    t = (drive_dir / "drive.toml").read_text().replace("gnss = false", "gnss = true")
    (drive_dir / "drive.toml").write_text(t)
    _raises(drive_dir, None, "declares [sensors] gnss = true", "rover.obs")


def test_bad_quaternion_in_truth(drive_dir):
    def f(L):
        p = L[2].split(",")
        p[7] = "2.0"
        L[2] = ",".join(p)
        return L
    _edit(drive_dir / "truth.csv", f)
    _raises(drive_dir, 3, "quaternion", "truth.csv")


def test_config_error_names_file_line_and_key(drive_dir):
    t = (drive_dir / "drive.toml").read_text()
    (drive_dir / "drive.toml").write_text(t.replace("sigma_mps = 0.05", "sigma_mps = \"0.05\""))
    with pytest.raises(ConfigError) as ei:
        read_drive(drive_dir)
    msg = str(ei.value)
    line = next(i for i, l in enumerate(t.split("\n"), 1) if l.startswith("sigma_mps"))
    assert f"drive.toml, line {line}: [wheels] key 'sigma_mps' must be a number (m/s)" in msg


def test_stream_constructor_rejects_bad_arrays():
    with pytest.raises(ValueError, match="not strictly increasing at row 2"):
        ImuStream(np.array([0.0, 1.0, 1.0]), np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"expected shape \(3, 4\)"):
        WheelStream(np.arange(3.0), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="non-finite value in row 1"):
        GlyrsStream(np.arange(3.0), np.array([0, np.nan, 0]), np.zeros(3), np.zeros(3))
