"""gnss_fix.csv with the agreed optional columns (quality, n_sat, velocity with sigmas):
written and read back exactly, old files still readable, bad columns named."""

import numpy as np
import pytest

from vehnav.drive import GnssFixStream
from vehnav.io.csvtable import DriveFormatError
from vehnav.io.drive_dir import GNSS_FIX_COLUMNS, read_gnss_fix, write_gnss_fix


def _fix(n=5, vel=True):
    rng = np.random.default_rng(3)
    t = 1e9 + np.arange(n) * 0.25
    return GnssFixStream(t, 40.0 + rng.normal(size=n) * 1e-6, -105.0 + rng.normal(size=n) * 1e-6,
                         1600 + rng.normal(size=n), np.full((n, 3), 0.01), np.array([1, 1, 2, 5, 1][:n]),
                         np.arange(n) + 6, rng.normal(size=(n, 3)) if vel else None,
                         np.full((n, 3), 0.02) if vel else None)


def test_round_trip_with_every_optional_column(tmp_path):
    f = _fix()
    write_gnss_fix(f, tmp_path / "gnss_fix.csv")
    g = read_gnss_fix(tmp_path / "gnss_fix.csv")
    for name in ("t_gps_s", "lat_deg", "lon_deg", "h_m", "sigma_enu_m", "quality", "n_sat", "vel_enu_mps",
                 "sigma_vel_enu_mps"):
        assert np.array_equal(getattr(f, name), getattr(g, name)), name
    assert g.quality.dtype == np.int64


def test_round_trip_with_east_north_velocity_only(tmp_path):
    """A receiver's speed and course: the four horizontal velocity columns, read as (n, 2)."""
    f3 = _fix()
    f = GnssFixStream(f3.t_gps_s, f3.lat_deg, f3.lon_deg, f3.h_m, f3.sigma_enu_m, f3.quality, f3.n_sat,
                      f3.vel_enu_mps[:, :2], f3.sigma_vel_enu_mps[:, :2])
    assert f.horizontal_velocity_only and not f3.horizontal_velocity_only
    write_gnss_fix(f, tmp_path / "gnss_fix.csv")
    header = (tmp_path / "gnss_fix.csv").read_text().splitlines()[0]
    assert header.endswith("vel_e_mps,vel_n_mps,sigma_vel_e_mps,sigma_vel_n_mps")
    g = read_gnss_fix(tmp_path / "gnss_fix.csv")
    assert g.horizontal_velocity_only
    assert np.array_equal(g.vel_enu_mps, f.vel_enu_mps) and np.array_equal(g.sigma_vel_enu_mps, f.sigma_vel_enu_mps)


def test_old_file_without_optional_columns(tmp_path):
    p = tmp_path / "gnss_fix.csv"
    p.write_text(",".join(GNSS_FIX_COLUMNS) + "\n1e9,40,-105,1600,0.01,0.01,0.02\n1000000001,40,-105,1600,0.01,0.01,0.02\n")
    g = read_gnss_fix(p)
    assert g.quality is None and g.vel_enu_mps is None and g.t_gps_s.size == 2


@pytest.mark.parametrize("header_extra, row_extra, message", [
    (",vel_e_mps,vel_n_mps", ",0,0", "line 1: velocity columns come as all six, as the four horizontal ones "
     "(vel_e_mps, vel_n_mps, sigma_vel_e_mps, sigma_vel_n_mps) or none: missing sigma_vel_e_mps, sigma_vel_n_mps"),
    (",vel_e_mps,vel_n_mps,vel_u_mps,sigma_vel_e_mps,sigma_vel_n_mps", ",0,0,0,1,1",
     "line 1: velocity columns come as all six, .* or none: missing sigma_vel_u_mps"),
    (",vel_e_mps,vel_n_mps,sigma_vel_e_mps,sigma_vel_n_mps", ",0,0,0,1", "line 2: sigma_vel_e_mps must be > 0, got 0.0"),
    (",quality", ",7", "line 2: quality must be an integer within [1, 6], got 7.0"),
    (",quality", ",1.5", "line 2: quality must be an integer within [1, 6], got 1.5"),
    (",speed", ",3", "line 1: unexpected column(s) speed"),
])
def test_bad_optional_columns(tmp_path, header_extra, row_extra, message):
    p = tmp_path / "gnss_fix.csv"
    p.write_text(",".join(GNSS_FIX_COLUMNS) + header_extra + "\n1e9,40,-105,1600,0.01,0.01,0.02" + row_extra + "\n")
    pattern = message.replace("[", r"\[").replace("]", r"\]").replace("(", r"\(").replace(")", r"\)")
    with pytest.raises(DriveFormatError, match=pattern):
        read_gnss_fix(p)
