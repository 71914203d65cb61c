"""``vehnav import`` of the two full real drives in ../shared/data/real (read in place):
the drive directory is read back by `vehnav.io.drive_dir`, with the expected duration,
rates and the import's gravity and axis checks passing."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from vehnav.cli import main
from vehnav.io import drive_dir
from vehnav.io.csvtable import DriveFormatError, read_table
from vehnav.io.importers import fixes as fixes_mod

REAL = Path(__file__).resolve().parents[3] / "shared" / "data" / "real"
pytestmark = pytest.mark.skipif(not REAL.is_dir(), reason=f"the real drives are not at {REAL}")


def _reader_takes_the_optional_columns(tmp_path) -> bool:
    """Whether this checkout's gnss_fix.csv reader has the agreed optional columns (they
    land with the loose-coupling branch; until then `read_drive` refuses them)."""
    p = tmp_path / "probe.csv"
    p.write_text(",".join(fixes_mod.REQUIRED + fixes_mod.QUALITY) + "\n1e9,40,-105,1600,1,1,1,1\n")
    try:
        drive_dir.read_gnss_fix(p)
    except DriveFormatError:
        return False
    return True


def _rate(t):
    return (t.size - 1) / (t[-1] - t[0])


def _import(capsys, fmt, src, out):
    assert main(["import", fmt, str(src), str(out)]) == 0
    return capsys.readouterr().out


def _check_read_drive(tmp_path, out):
    if not _reader_takes_the_optional_columns(tmp_path):
        pytest.xfail("drive_dir.read_gnss_fix of this branch lacks the agreed optional gnss_fix.csv columns")
    return drive_dir.read_drive(out)


def test_gnss_imu_drive_0708(tmp_path, capsys):
    out = tmp_path / "d0708"
    text = _import(capsys, "gnss-imu", REAL / "gnss-imu-drive-0708", out)
    g = float(re.search(r"gravity: ([\d.]+) m/s\^2 over \d+ 1-s block\(s\) at rest", text).group(1))
    assert 9.7 < g < 10.0
    corr = float(re.search(r"yaw rate: gyro Z vs GNSS heading rate correlation ([+-][\d.]+)", text).group(1))
    assert corr > 0.99
    assert float(re.search(r"forward axis: accelerometer Y vs GNSS speed change correlation ([+-][\d.]+)",
                           text).group(1)) > 0.8
    imu = drive_dir.read_imu(out / "imu.csv")
    assert imu.t_gps_s.size == 54860 and 548.6 < imu.t_gps_s[-1] - imu.t_gps_s[0] < 548.8   # the TIMETAG span (548.73 s)
    assert abs(_rate(imu.t_gps_s) - 100.0) < 0.1
    fix = read_table(out / "gnss_fix.csv", fixes_mod.REQUIRED, allow_extra=True)
    assert fix["t_gps_s"].size == 2197 and abs(_rate(fix["t_gps_s"]) - 4.0) < 1e-6
    assert (np.count_nonzero(fix["quality"] == 1), np.count_nonzero(fix["quality"] == 2)) == (2189, 8)
    # the GNSS starts 3.2 s before the IMU and ends 3.0 s before it (as the files' clocks say)
    assert imu.t_gps_s[0] - fix["t_gps_s"][0] == pytest.approx(3.23, abs=0.01)
    assert imu.t_gps_s[-1] - fix["t_gps_s"][-1] == pytest.approx(2.96, abs=0.01)
    assert not (out / "truth.csv").exists()
    d = _check_read_drive(tmp_path, out)
    assert d.gnss_fix.t_gps_s.size == 2197 and d.imu.t_gps_s.size == 54860


def test_comma2k19_rav4_segment(tmp_path, capsys):
    out = tmp_path / "rav4"
    text = _import(capsys, "comma2k19", REAL / "comma2k19-rav4-seg40", out)
    g = float(re.search(r"gravity: ([\d.]+) m/s\^2", text).group(1))
    assert 9.6 < g < 9.9
    assert re.search(r"wheel speeds: 0\.9\d+ x the GNSS speed", text)
    imu = drive_dir.read_imu(out / "imu.csv")
    assert 59.9 < imu.t_gps_s[-1] - imu.t_gps_s[0] < 60.1 and 103.5 < _rate(imu.t_gps_s) < 105.0
    wheels = drive_dir.read_wheels(out / "wheels.csv")
    assert wheels.t_gps_s.size == 4974 and 82.0 < _rate(wheels.t_gps_s) < 84.0
    truth = drive_dir.read_truth(out / "truth.csv")
    assert truth.t_gps_s.size == 1200 and abs(_rate(truth.t_gps_s) - 20.0) < 0.01
    fix = read_table(out / "gnss_fix.csv", fixes_mod.REQUIRED, allow_extra=True)
    assert fix["t_gps_s"].size == 579 and np.all(fix["quality"] == 5)
    # the reference runs 0.12 s off the fixes' clock (docs/importers.md): 2.1 m -> 0.4 m once shifted
    m = re.search(r"the u-blox fixes match global_pose ([+-][\d.]+) s later \(horizontal RMS of fix minus "
                  r"reference ([\d.]+) m at the stamps, ([\d.]+) m shifted", text)
    assert 0.10 < float(m.group(1)) < 0.14 and float(m.group(2)) > 1.5 and float(m.group(3)) < 0.6
    d = _check_read_drive(tmp_path, out)
    assert d.truth is not None and d.wheels is not None
    assert d.config.truth.time_offset_s == pytest.approx(-float(m.group(1)), abs=6e-4)
    np.testing.assert_allclose(d.truth.t_gps_s, truth.t_gps_s + d.config.truth.time_offset_s, rtol=0, atol=1e-6)
