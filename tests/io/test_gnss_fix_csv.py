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


def test_old_file_without_optional_columns(tmp_path):
    p = tmp_path / "gnss_fix.csv"
    p.write_text(",".join(GNSS_FIX_COLUMNS) + "\n1e9,40,-105,1600,0.01,0.01,0.02\n1000000001,40,-105,1600,0.01,0.01,0.02\n")
    g = read_gnss_fix(p)
    assert g.quality is None and g.vel_enu_mps is None and g.t_gps_s.size == 2


@pytest.mark.parametrize("header_extra, row_extra, message", [
    (",vel_e_mps,vel_n_mps", ",0,0", "line 1: velocity columns come all or none: missing vel_u_mps"),
    (",quality", ",7", "line 2: quality must be an integer within [1, 6], got 7.0"),
    (",quality", ",1.5", "line 2: quality must be an integer within [1, 6], got 1.5"),
    (",speed", ",3", "line 1: unexpected column(s) speed"),
])
def test_bad_optional_columns(tmp_path, header_extra, row_extra, message):
    p = tmp_path / "gnss_fix.csv"
    p.write_text(",".join(GNSS_FIX_COLUMNS) + header_extra + "\n1e9,40,-105,1600,0.01,0.01,0.02" + row_extra + "\n")
    with pytest.raises(DriveFormatError, match=message.replace("[", r"\[").replace("]", r"\]").replace("(", r"\(")
                       .replace(")", r"\)")):
        read_gnss_fix(p)
