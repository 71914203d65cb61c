"""rtklib-pos: the real cut, the xyz/dms/UTC/JST/week forms against the llh form, the
gnss_fix.csv round trip, and the one-line errors of bad lines."""

from __future__ import annotations

import numpy as np
import pytest

from tests.io.importers.conftest import DATA, POS_HEADER, pos_text
from vehnav import frames
from vehnav.io.csvtable import read_table
from vehnav.io.importers import fixes as fixes_mod
from vehnav.io.importers import rtklib_pos
from vehnav.io.importers.errors import ImportInputError
from vehnav.io.importers.write import write_imported

REAL_CUT = DATA / "gnss-imu-cut" / "gnss_0001_sf.pos"
T0 = 2374 * 604800.0 + 2 * 86400 + 19 * 3600 + 34 * 60 + 18.499     # 2025/07/08 19:34:18.499 GPST


def test_real_cut_values():
    p = rtklib_pos.read_pos(REAL_CUT)
    f = p.fixes
    assert (len(f), p.form, p.time_system) == (40, "llh-deg", "GPST")
    assert f.t_gps_s[0] == pytest.approx(T0, abs=1e-6)
    np.testing.assert_allclose(np.diff(f.t_gps_s), 0.25, atol=1e-6)
    assert (f.lat_deg[0], f.lon_deg[0], f.h_m[0]) == (40.0966268, -105.1474483, 1601.474)
    np.testing.assert_array_equal(f.sigma_enu_m[0], [0.0098995, 0.0098995, 0.01])        # sde, sdn, sdu
    np.testing.assert_array_equal(f.vel_enu_mps[0], [-0.002, 0.01, 0.009])               # ve, vn, vu
    np.testing.assert_array_equal(f.sigma_vel_enu_mps[0], [0.0586899] * 3)
    assert f.quality_counts() == {"fixed": 40} and int(f.n_sat[0]) == 21


def test_import_writes_the_agreed_columns_exactly(tmp_path):
    out = write_imported(rtklib_pos.run(REAL_CUT), tmp_path / "d")
    tab = read_table(out / "gnss_fix.csv", fixes_mod.REQUIRED, allow_extra=True)
    assert tuple(tab) == fixes_mod.REQUIRED + fixes_mod.QUALITY + fixes_mod.N_SAT + fixes_mod.VELOCITY
    f = rtklib_pos.read_pos(REAL_CUT).fixes
    np.testing.assert_array_equal(tab["lat_deg"], f.lat_deg)
    np.testing.assert_array_equal(tab["sigma_vel_u_mps"], f.sigma_vel_enu_mps[:, 2])
    np.testing.assert_array_equal(tab["quality"], 1.0)


def _track(n=20):
    t = T0 + 0.2 * np.arange(n)
    llh = np.column_stack([np.radians(40.1 + 1e-5 * np.arange(n)), np.radians(-105.1 + 2e-5 * np.arange(n)),
                           1600.0 + 0.1 * np.arange(n)])
    return t, llh


@pytest.mark.parametrize("system", ["UTC", "JST"])
def test_utc_and_jst_headers_become_gpst(tmp_path, system):
    t, llh = _track()
    (tmp_path / "a.pos").write_text(pos_text(t, llh, time_system=system))
    f = rtklib_pos.read_pos(tmp_path / "a.pos").fixes
    np.testing.assert_allclose(f.t_gps_s, t, rtol=0, atol=1e-6)       # 18 leap seconds in 2025


def test_week_seconds_form(tmp_path):
    t, llh = _track()
    (tmp_path / "a.pos").write_text(pos_text(t, llh, time_format="week"))
    np.testing.assert_allclose(rtklib_pos.read_pos(tmp_path / "a.pos").fixes.t_gps_s, t, atol=1e-6)


def test_xyz_form_equals_llh_form(tmp_path):
    t, llh = _track()
    r_e = frames.llh_to_ecef(llh)
    # ENU sigmas 0.01 / 0.02 / 0.03 rotated into an ECEF covariance, written as RTKLIB does
    lines = ["%  GPST                      x-ecef(m)      y-ecef(m)      z-ecef(m)   Q  ns   sdx(m)   sdy(m)   sdz(m)  "
             "sdxy(m)  sdyz(m)  sdzx(m) age(s)  ratio"]
    for k in range(t.size):
        R = frames.R_e_n(llh[k, 0], llh[k, 1])
        C = R @ np.diag([0.01, 0.02, 0.03]) ** 2 @ R.T
        sd = [np.sqrt(C[0, 0]), np.sqrt(C[1, 1]), np.sqrt(C[2, 2])]
        off = [np.sign(C[i, j]) * np.sqrt(abs(C[i, j])) for i, j in ((0, 1), (1, 2), (2, 0))]
        lines.append(f"{int(t[k] // 604800)} {t[k] % 604800:.3f} " + " ".join(f"{x:.6f}" for x in r_e[k])
                     + " 2 9 " + " ".join(f"{x:.9f}" for x in sd + off) + " 0.0 0.0")
    (tmp_path / "x.pos").write_text("\n".join(lines) + "\n")
    f = rtklib_pos.read_pos(tmp_path / "x.pos").fixes
    np.testing.assert_allclose(np.radians(f.lat_deg), llh[:, 0], atol=1e-12)
    np.testing.assert_allclose(f.h_m, llh[:, 2], atol=1e-5)
    np.testing.assert_allclose(f.sigma_enu_m, np.tile([0.01, 0.02, 0.03], (t.size, 1)), atol=1e-7)
    assert f.quality_counts() == {"float": t.size}


def test_dms_form(tmp_path):
    (tmp_path / "d.pos").write_text("%  GPST                  latitude(d'\")   longitude(d'\")  height(m)   Q  ns   sdn(m)   "
                                    "sde(m)   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio\n"
                                    "2025/07/08 19:34:18.499  40 05 47.85648 -105 08 50.81388 1601.4740 5 9 1.0 2.0 3.0 "
                                    "0 0 0 0.0 0.0\n")
    f = rtklib_pos.read_pos(tmp_path / "d.pos").fixes
    assert f.lat_deg[0] == pytest.approx(40 + 5 / 60 + 47.85648 / 3600, abs=1e-12)
    assert f.lon_deg[0] == pytest.approx(-(105 + 8 / 60 + 50.81388 / 3600), abs=1e-12)
    np.testing.assert_array_equal(f.sigma_enu_m[0], [2.0, 1.0, 3.0])
    assert f.quality_counts() == {"single": 1}


def _real_lines():
    return REAL_CUT.read_text().splitlines()


def _write(tmp_path, lines):
    p = tmp_path / "bad.pos"
    p.write_text("\n".join(lines) + "\n")
    return p


@pytest.mark.parametrize("edit, message", [
    (lambda f: f.__setitem__(4, "x.5"), "line 6: height(m) 'x.5' is not a number"),
    (lambda f: f.__setitem__(5, "7.0000"), "line 6: Q = 7.0000, expected an integer 1-6 (1 fixed, 2 float, 3 sbas, "
                                           "4 dgps, 5 single, 6 ppp)"),
    (lambda f: f.pop(), "line 6: expected 15 or 24 fields (time, position, Q, ns, 6 sigmas, age, ratio[, 9 velocity "
                        "fields]), found 23"),
    (lambda f: f.__setitem__(7, "0.0000000"), "line 6: sdn(m) = 0.0: a sigma must be > 0 (1 line(s) in all; set "
                                              "[rtklib_pos] min_sigma_m to floor them)"),
    (lambda f: f.__setitem__(1, "19:34:19.249"), "line 6: solution time is the same time as line 5 (1 such line(s)): "
                                                 "times must increase"),
])
def test_bad_line_is_one_error_naming_file_and_line(tmp_path, edit, message):
    lines = _real_lines()
    f = lines[5].split()
    edit(f)
    lines[5] = " ".join(f)
    p = _write(tmp_path, lines)
    with pytest.raises(ImportInputError) as e:
        rtklib_pos.read_pos(p)
    assert str(e.value) == f"{p}, {message}"


def test_nan_rows_are_counted_and_reported_and_zero_sigma_can_be_floored(tmp_path):
    lines = _real_lines()
    for k in (3, 9):
        f = lines[k].split()
        f[4] = "nan"
        lines[k] = " ".join(f)
    f = lines[6].split()
    f[8] = "0.0"
    lines[6] = " ".join(f)
    p = _write(tmp_path, lines)
    (tmp_path / "s.toml").write_text("[rtklib_pos]\nmin_sigma_m = 0.005\n")
    imp = rtklib_pos.run(p, tmp_path / "s.toml")
    assert len(imp.fixes) == 38
    assert f"{p}: 2 line(s) with NaN dropped (lines 4, 10)" in imp.report
    assert f"{p}: 1 line(s) with a sigma raised to the floor" in imp.report
    assert imp.fixes.sigma_enu_m[4, 0] == 0.005


def test_not_a_pos_file(tmp_path):
    p = _write(tmp_path, ["% just a comment", "1 2 3"])
    with pytest.raises(ImportInputError, match=r"bad.pos, line 2: no column header before the first solution line"):
        rtklib_pos.read_pos(p)
    p = _write(tmp_path, [POS_HEADER.replace("latitude(deg)", "e-baseline(m)")
                          .replace("longitude(deg)", "n-baseline(m)"), "2025/07/08 19:34:18.499 1 2 3"])
    with pytest.raises(ImportInputError, match=r"unsupported solution format"):
        rtklib_pos.read_pos(p)
