"""Broadcast ephemeris: against RTKLIB (pyrtklib), derivatives, light time, Sagnac, selection."""

from pathlib import Path

import numpy as np
import pytest

from vehnav.frames import C_MPS
from vehnav.gnss import ephemeris as E
from vehnav.gpstime import SECONDS_PER_WEEK
from vehnav.io.rinex import RinexError

from vehnav.data import RINEX_DIR as DATA  # the real RINEX files shipped with vehnav
NAV05 = DATA / "07590920.05n"
BRDC10 = DATA / "brdc1820.10n"
BASE_E = np.array([-3978242.4348, 3382841.1715, 3649902.7667])   # 3040 header position
T0_05 = 1316 * SECONDS_PER_WEEK + 6 * 86400.0                     # 2005-04-02 00:00 GPS
T0_10 = 1590 * SECONDS_PER_WEEK + 4 * 86400.0                     # 2010-07-01 00:00 GPS


@pytest.fixture(scope="module")
def eph05():
    return E.load_nav(NAV05)


def _rtklib_satpos(nav_path, sats, t_gps_s):
    p = pytest.importorskip("pyrtklib")
    obs, nav, sta = p.obs_t(), p.nav_t(), p.sta_t()
    assert p.readrnx(str(nav_path), 1, "", obs, nav, sta) == 1
    out = []
    for s, t in zip(sats, t_gps_s):
        week = int(t // SECONDS_PER_WEEK)
        tt = p.gpst2time(week, float(t - week * SECONDS_PER_WEEK))
        rs, dts, var, svh = p.Arr1Ddouble(6), p.Arr1Ddouble(2), p.Arr1Ddouble(1), p.Arr1Dint(1)
        ok = p.satpos(tt, tt, p.satno(p.SYS_GPS, int(s[1:])), p.EPHOPT_BRDC, nav, rs, dts, var, svh)
        out.append([rs[i] for i in range(3)] + [dts[0], svh[0]] if ok else [np.nan] * 5)
    return np.array(out)


@pytest.mark.parametrize("nav_path,t0", [(NAV05, T0_05), (BRDC10, T0_10)])
def test_positions_and_clocks_agree_with_rtklib(nav_path, t0):
    eph = E.load_nav(nav_path)
    t = t0 + np.arange(0.0, 86400.0, 1800.0) + 17.0
    sats, times = [], []
    for s in eph.sats:
        ok = eph.available(s, t)
        sats += [s] * int(ok.sum())
        times += list(t[ok])
    assert len(sats) > 300
    ours = E.sat_pos_vel_clock(eph, np.array(sats), np.array(times))
    ref = _rtklib_satpos(nav_path, sats, times)
    assert np.isfinite(ref[:, 0]).all()     # RTKLIB found an ephemeris wherever we did
    # RTKLIB picks the nearest toe whatever the health word and flags svh; we skip
    # unhealthy records (G01 was unhealthy on 2010-07-01), so compare where RTKLIB's
    # choice is healthy, and check that ours never is unhealthy
    assert np.all(eph.health[ours.record] == 0)
    good = ref[:, 4] == 0
    assert good.sum() > 0.9 * len(sats)
    d_m = np.linalg.norm(ours.r_e[good] - ref[good, :3], axis=1)
    assert d_m.max() < 1e-3                  # requirement 0.1 m; measured ~1e-8 m
    # RTKLIB's satpos clock = af polynomial + relativistic term, without TGD (as ours)
    assert np.max(np.abs(ours.clock_bias_s[good] - ref[good, 3])) * C_MPS < 1e-3


def test_velocity_is_derivative_of_position(eph05):
    t = T0_05 + 1234.5
    sats = np.array(eph05.sats)[eph05.available(eph05.sats, t)]
    assert sats.size >= 15
    st = E.sat_pos_vel_clock(eph05, sats, t)
    h = 0.5
    fd = (E.sat_pos_vel_clock(eph05, sats, t + h).r_e
          - E.sat_pos_vel_clock(eph05, sats, t - h).r_e) / (2 * h)
    assert np.max(np.abs(st.v_e - fd)) < 1e-4                       # m/s
    fd_clk = (E.sat_pos_vel_clock(eph05, sats, t + h).clock_bias_s
              - E.sat_pos_vel_clock(eph05, sats, t - h).clock_bias_s) / (2 * h)
    assert np.max(np.abs(st.clock_drift_sps - fd_clk)) < 1e-15
    # orbit radius of GPS satellites
    assert np.all(np.abs(np.linalg.norm(st.r_e, axis=1) - 26.56e6) < 0.5e6)


def test_light_time_solution_is_self_consistent(eph05):
    sats = np.array(["G03", "G07", "G08", "G11", "G19", "G20", "G24", "G28"])
    t_rx = T0_05 + 600.0
    sol = E.transmit_time_and_position(eph05, sats, t_rx, BASE_E)
    st = E.sat_pos_vel_clock(eph05, sats, t_rx, offset_s=-sol.travel_time_s)
    np.testing.assert_array_equal(st.r_e, sol.r_sat_e_tx)
    coarse = E.sat_pos_vel_clock(eph05, sats, sol.t_tx_gps_s)      # rounded absolute time
    assert np.max(np.linalg.norm(coarse.r_e - st.r_e, axis=1)) < 2e-3
    # tau = rho / c with the Sagnac-corrected range
    assert np.max(np.abs(sol.travel_time_s * C_MPS - E.geometric_range_m(sol.r_sat_e_tx, BASE_E))) < 1e-4
    # the rotated-frame plain norm equals the Sagnac-corrected range to < 1 mm
    plain = np.linalg.norm(sol.r_sat_e_rx - BASE_E, axis=1)
    assert np.max(np.abs(plain - sol.range_m)) < 1e-3
    # and the Sagnac term itself is tens of metres, so the test would see it missing
    assert np.max(np.abs(E.sagnac_m(sol.r_sat_e_tx, BASE_E))) > 5.0
    # rotation angle omega*tau: displacement |r_rx - r_tx| ~ omega tau |r_xy|
    assert np.all(np.linalg.norm(sol.r_sat_e_rx - sol.r_sat_e_tx, axis=1) > 10.0)


def test_pseudorange_transmit_time_absorbs_receiver_clock(eph05):
    sats = np.array(["G03", "G07", "G20"])
    t_true = T0_05 + 900.0
    geo = E.transmit_time_and_position(eph05, sats, t_true, BASE_E)
    dt_rx_s = 2.6e-4                    # receiver clock ahead by 0.26 ms
    p_m = C_MPS * (dt_rx_s + geo.travel_time_s) - C_MPS * geo.state.clock_bias_s
    sol = E.transmit_time_and_position(eph05, sats, t_true + dt_rx_s, BASE_E, pseudorange_m=p_m)
    assert np.max(np.abs(sol.travel_time_s - dt_rx_s - geo.travel_time_s)) < 1e-12
    # (t_true + dt_rx_s rounds in float64 at ~1e9 s: ~1e-5 m of along-track motion)
    assert np.max(np.linalg.norm(sol.r_sat_e_tx - geo.r_sat_e_tx, axis=1)) < 1e-4
    # the naive geometric solution at the clock-shifted time is off by ~0.8 m
    bad = E.transmit_time_and_position(eph05, sats, t_true + dt_rx_s, BASE_E)
    assert np.max(np.linalg.norm(bad.r_sat_e_tx - geo.r_sat_e_tx, axis=1)) > 0.3


def test_range_model_matches_gtsam_dd_factor(eph05):
    gtsam = pytest.importorskip("gtsam")
    rover_e = BASE_E + np.array([2022.9, -468.6, 2610.2])
    sats = np.array(["G07", "G20"])
    t_rx = T0_05 + 300.0
    sr = E.transmit_time_and_position(eph05, sats, t_rx, rover_e)
    sb = E.transmit_time_and_position(eph05, sats, t_rx, BASE_E)
    key = gtsam.symbol("x", 0)
    f = gtsam.DoubleDifferencePseudorangeFactorArm(
        key, sr.range_m[0], sb.range_m[0], sr.range_m[1], sb.range_m[1],
        sr.r_sat_e_tx[0], sr.r_sat_e_tx[1], sb.r_sat_e_tx[0], sb.r_sat_e_tx[1], BASE_E,
        np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(1, 1.0))
    v = gtsam.Values()
    v.insert(key, gtsam.Pose3(gtsam.Rot3(), rover_e))
    assert abs(f.unwhitenedError(v)[0]) < 1e-6
    # handing the factor the rotated positions double-counts Sagnac: visibly wrong
    f2 = gtsam.DoubleDifferencePseudorangeFactorArm(
        key, sr.range_m[0], sb.range_m[0], sr.range_m[1], sb.range_m[1],
        sr.r_sat_e_rx[0], sr.r_sat_e_rx[1], sb.r_sat_e_rx[0], sb.r_sat_e_rx[1], BASE_E,
        np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(1, 1.0))
    assert abs(f2.unwhitenedError(v)[0]) > 1e-3


def test_selection_nearest_toe_healthy_and_window(eph05):
    s = "G03"
    rec = np.flatnonzero(eph05.sat == s)
    toes = eph05.toe_gps_s[rec]
    t = toes[0] + 3000.0
    i = eph05.select(s, t)[0]
    expect = rec[np.argmin(np.abs(toes - t))]
    assert i == expect
    # outside every fit window: none, and sat_pos_vel_clock raises naming sat and file
    t_far = toes.max() + 3 * 86400.0
    assert eph05.select(s, t_far)[0] == -1
    with pytest.raises(E.EphemerisError, match=r"G03.*no healthy|no healthy.*G03"):
        E.sat_pos_vel_clock(eph05, s, t_far)
    with pytest.raises(E.EphemerisError, match="07590920.05n"):
        E.sat_pos_vel_clock(eph05, "G17", T0_05)           # G17 absent from the file
    # mark the nearest record unhealthy: the next-nearest one is chosen instead
    data = dict(eph05.data)
    data["health"] = data["health"].copy()
    data["health"][expect] = 1.0
    sick = E.Ephemerides(path=eph05.path, sat=eph05.sat, data=data)
    j = sick.select(s, t)[0]
    assert j != expect and j in rec and eph05.health[j] == 0


def test_load_nav_errors(tmp_path):
    with pytest.raises(RinexError, match="not found"):
        E.load_nav(tmp_path / "nope.05n")
    bad = tmp_path / "junk.05n"
    bad.write_text("this is not rinex\n" * 5)
    with pytest.raises(RinexError, match="junk.05n.*line 1"):
        E.load_nav(bad)
    lines = NAV05.read_text().splitlines(keepends=True)
    head = [ln for ln in lines[:20]]
    end = next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln)
    only_header = tmp_path / "hdr.05n"
    only_header.write_text("".join(lines[: end + 1]))
    with pytest.raises(RinexError, match="hdr.05n: no GPS navigation records"):
        E.load_nav(only_header)
    assert head
    # truncated inside a record: georinex alone silently drops the partial record
    trunc = tmp_path / "trunc.05n"
    trunc.write_text("".join(lines[: end + 1 + 8 * 5 + 3]))
    with pytest.raises(RinexError, match=r"trunc.05n: line \d+: GPS navigation record .* has 3 "
                       r"lines, expected 8 \(truncated file\)"):
        E.load_nav(trunc)
    # a corrupt number: translated, with its line
    corrupt = tmp_path / "corrupt.05n"
    bad_lines = list(lines)
    k = end + 3
    bad_lines[k] = bad_lines[k][:10] + "x" + bad_lines[k][11:]
    corrupt.write_text("".join(bad_lines))
    with pytest.raises(RinexError, match=rf"corrupt.05n: line {k + 1}:"):
        E.load_nav(corrupt)


def _nav2_to_nav3(lines, n_records):
    """Test fixture: the first GPS records of a RINEX 2 nav file rewritten as RINEX 3.04."""
    end = next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln)
    out = [f"{'3.04':>9}{'':11}{'N: GNSS NAV DATA':20}{'G: GPS':20}RINEX VERSION / TYPE\n",
           f"{'':60}END OF HEADER\n"]
    body = lines[end + 1: end + 1 + 8 * n_records]
    for i, ln in enumerate(body):
        if i % 8 == 0:
            f = ln[:22].split()
            prn, yy, mo, dd, hh, mi, ss = int(f[0]), int(f[1]), *map(int, f[2:6]), float(f[6])
            out.append(f"G{prn:02d} {2000 + yy:4d} {mo:02d} {dd:02d} {hh:02d} {mi:02d} "
                       f"{int(ss):02d}{ln[22:].rstrip()}\n")
        else:
            out.append(" " + ln.rstrip() + "\n")
    return out


def test_rinex3_nav_gives_the_same_orbits(tmp_path, eph05):
    lines = NAV05.read_text().splitlines(keepends=True)
    p = tmp_path / "nav3.rnx"
    p.write_text("".join(_nav2_to_nav3(lines, 12)))
    e3 = E.load_nav(p)
    assert len(e3) == 12
    t = T0_05 + 1800.0
    sats = np.array(e3.sats)[e3.available(e3.sats, t)]
    assert sats.size >= 5
    a = E.sat_pos_vel_clock(e3, sats, t)
    b = E.sat_pos_vel_clock(eph05, sats, t)
    same = np.array([e3.toe_gps_s[i] == eph05.toe_gps_s[j] for i, j in zip(a.record, b.record)])
    assert same.all()
    np.testing.assert_allclose(a.r_e, b.r_e, atol=1e-6)
    np.testing.assert_allclose(a.clock_bias_s, b.clock_bias_s, atol=1e-15)
