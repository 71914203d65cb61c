"""A simulated drive directory checked against its own truth.csv / truth.toml, computed
independently of the simulator's internals (finite differences of the written truth)."""

import tomllib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vehnav import frames
from vehnav.config import paper_config
from vehnav.io.drive_dir import read_drive
from vehnav.sim.simulate import simulate

DURATION_S = 600.0  # covers outages 1 and 2 (after the 288 s static start + warm-up loop)


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper400")
    simulate(out, "paper", seed=11, duration_s=DURATION_S)
    return out


@pytest.fixture(scope="module")
def drive(sim_dir):
    return read_drive(sim_dir)


@pytest.fixture(scope="module")
def cal(sim_dir):
    return tomllib.loads((sim_dir / "truth.toml").read_text())


def _truth_at(truth, t):
    """Indices of truth rows at the stream epochs (the truth is written at every 10 ms)."""
    idx = np.searchsorted(truth.t_gps_s, t)
    assert np.all(np.abs(truth.t_gps_s[idx] - t) < 1e-6)
    return idx


def _w_eb_b(truth, idx):
    """Angular rate of b w.r.t. e from the written quaternions (central difference)."""
    R = truth.R_e_b
    h = truth.t_gps_s[idx + 1] - truth.t_gps_s[idx - 1]
    dR = np.einsum("nji,njk->nik", R[idx - 1], R[idx + 1])
    return Rotation.from_matrix(dR).as_rotvec() / h[:, None]


def _interval_mean(x_rows, idx, n_sub):
    """Trapezoid mean of per-truth-row values over rows idx - n_sub .. idx, i.e. over the
    sample's interval (t - dt, t] (the sample convention of imu, wheels and glyrs)."""
    w = np.ones(n_sub + 1)
    w[[0, -1]] = 0.5
    w /= n_sub
    return sum(w[m] * x_rows[idx - n_sub + m] for m in range(n_sub + 1))


def test_drive_reads_back_and_has_no_calibration_truth(sim_dir, drive, cal):
    cfg = drive.config
    assert drive.imu.t_gps_s.size == int(DURATION_S * 100)
    assert np.allclose(np.diff(drive.wheels.t_gps_s), 0.05) and np.allclose(np.diff(drive.imu.t_gps_s), 0.01)
    assert len(cfg.outages) == 2 and abs(cfg.outages[0].end_gps_s - cfg.outages[0].start_gps_s - 40.0) < 1e-9
    # the estimators' config holds priors only; the true mounting is in truth.toml
    assert cfg.wheels.mount_rad == (0.0, 0.0, 0.0) and cfg.glyrs.mount_rad == (0.0, 0.0, 0.0)
    text = (sim_dir / "drive.toml").read_text()
    assert "scale_error" not in text and "b_to_v" not in text and "bias_initial" not in text
    assert max(abs(x) for x in cal["wheels"]["b_to_v_deg"]) > 1.0
    assert cal["wheels"]["radius_scale_error"] == pytest.approx(0.015)
    # GPS time inside the broadcast file's day (2010-07-01 = GPS week 1590, day 4)
    assert 1590 * 604800 + 4 * 86400 <= drive.imu.t_gps_s[0] < 1590 * 604800 + 5 * 86400


def _instant(x_rows, idx, n_sub):
    """The value at the sample stamp (for showing that the samples are *not* instantaneous)."""
    return x_rows[idx]


def wheel_residuals(drive, cal, window=_interval_mean):
    """Per wheel: measured - (1 + e) * rolling speed from truth.csv (moving samples), and
    the measurements where the truth is exactly at rest."""
    tr, w = drive.truth, drive.wheels
    rows = np.arange(1, tr.t_gps_s.size - 1)
    R_v_b = frames.misalignment_dcm(*np.radians(cal["wheels"]["b_to_v_deg"]))
    w_b = _w_eb_b(tr, rows)
    v_b = np.einsum("nji,nj->ni", tr.R_e_b[rows], tr.v_e[rows])
    e = cal["wheels"]["radius_scale_error"]
    delta = tr.extras["steer_rad"][rows]
    idx = _truth_at(tr, w.t_gps_s)
    keep = (idx >= 6) & (idx <= tr.t_gps_s.size - 2)   # interval inside the differentiable rows
    idx, meas = idx[keep] - 1, w.speed_mps[keep]        # -1: index into `rows`
    out = []
    for i, lever in enumerate(cal["lever_arms_b_m"]["wheels_fl_fr_rl_rr"]):
        v_v = (v_b + np.cross(w_b, lever)) @ R_v_b.T
        kappa = tr.extras["kappa_front" if i < 2 else "kappa_rear"][rows]
        if i < 2:
            roll_rows = (-np.sin(delta) * v_v[:, 0] + np.cos(delta) * v_v[:, 1]) * (1 + kappa)
        else:
            roll_rows = v_v[:, 1] * (1 + kappa)
        roll = window(roll_rows, idx, 5)
        moving = roll > 0.5
        out.append((meas[moving, i] - (1 + e) * roll[moving], meas[np.abs(roll) < 1e-9, i]))
    return out, meas


def glyrs_residuals(drive, cal, window=_interval_mean):
    """GL1, GL2, YRS: measured - bias (truth.csv) - value from truth.csv (eqs (2)(4))."""
    tr, g = drive.truth, drive.glyrs
    dt = 0.01
    rows = np.arange(1, tr.t_gps_s.size - 1)
    lever = np.asarray(cal["lever_arms_b_m"]["glyrs"])
    R = tr.R_e_b
    r_p = tr.r_e + R @ lever                       # GL/YRS point at every truth row
    a_p = (r_p[rows + 1] - 2 * r_p[rows] + r_p[rows - 1]) / dt**2
    v_p = (r_p[rows + 1] - r_p[rows - 1]) / (2 * dt)
    om = frames.OMEGA_IE_E
    rp = r_p[rows]
    f_e = a_p + 2 * np.cross(om, v_p) + np.cross(om, np.cross(om, rp)) - frames.gravitation_e(rp)
    R_gy_b = frames.misalignment_dcm(*np.radians(cal["glyrs"]["b_to_gy_deg"]))
    f_gy = np.einsum("ij,njk,nk->ni", R_gy_b, np.swapaxes(R[rows], 1, 2), f_e)
    gl1_rows = (f_gy[:, 0] - f_gy[:, 1]) * np.cos(np.pi / 4)          # eq (4) inverted
    gl2_rows = (f_gy[:, 0] + f_gy[:, 1]) * np.cos(np.pi / 4)
    w_ib_b = np.einsum("nji,j->ni", R[rows], om) + _w_eb_b(tr, rows)
    yrs_rows = (w_ib_b @ R_gy_b.T)[:, 2]
    idx = _truth_at(tr, g.t_gps_s)
    keep = (idx >= 6) & (idx <= tr.t_gps_s.size - 2)
    i_r = idx[keep] - 1
    spec = drive.config.glyrs
    out = {}
    for name, meas, rows_val, bias, sigma in (
            ("GL1", g.gl1_mps2[keep], gl1_rows, tr.extras["gl1_bias_mps2"][idx[keep]], spec.gl1_sigma_mps2),
            ("GL2", g.gl2_mps2[keep], gl2_rows, tr.extras["gl2_bias_mps2"][idx[keep]], spec.gl2_sigma_mps2),
            ("YRS", g.yaw_rate_radps[keep], yrs_rows, tr.extras["yrs_bias_radps"][idx[keep]], spec.yrs_sigma_radps)):
        out[name] = (meas - window(rows_val, i_r, 5) - bias, sigma)
    return out, gl1_rows


def test_wheel_speeds_agree_with_truth_within_noise(drive, cal):
    sigma = drive.config.wheels.sigma_mps
    q = cal["wheels"]["quantum_mps"]
    sigma_q = np.sqrt(sigma**2 + q**2 / 12)     # white noise plus rounding to the CAN quantum
    per_wheel, meas = wheel_residuals(drive, cal)
    for i, (res, at_rest) in enumerate(per_wheel):
        n = res.size
        print(f"wheel {i}: residual mean {res.mean():+.4f} m/s, sigma {res.std():.4f} m/s (n={n})")
        assert n > 3000
        assert abs(res.mean()) < 4 * sigma_q / np.sqrt(n)
        assert abs(res.std() / sigma_q - 1.0) < 4 / np.sqrt(2 * n)
        assert at_rest.size > 1500 and np.all(at_rest == 0.0)     # exactly zero at rest
    assert np.sum(np.all(meas == 0.0, axis=1)) > 1500      # the static start


def test_glyrs_agree_with_truth_within_noise(drive, cal):
    res, gl1_rows = glyrs_residuals(drive, cal)
    for name, (r, sigma) in res.items():
        n = r.size
        print(f"{name}: residual mean {r.mean():+.5f}, sigma {r.std():.5f} (Table 1: {sigma:.5f}), n={n}")
        assert abs(r.mean()) < 4 * sigma / np.sqrt(n)
        assert abs(r.std() / sigma - 1.0) < 4 / np.sqrt(2 * n)
    # the GL really sense the manoeuvres (lateral force during the launch slide)
    assert np.abs(gl1_rows).max() > 1.5


def test_zero_noise_wheels_and_glyrs_are_exact_interval_averages(tmp_path):
    """Without noise the residuals are only the quantum (wheels) and the finite differences of
    the 100 Hz truth; the same data read as instantaneous samples is visibly off (25 ms)."""
    simulate(tmp_path, "paper", seed=0, duration_s=150.0, gnss=False, zero_noise=True)
    d = read_drive(tmp_path)
    cal = tomllib.loads((tmp_path / "truth.toml").read_text())
    q = cal["wheels"]["quantum_mps"]
    avg, _ = wheel_residuals(d, cal)
    inst, _ = wheel_residuals(d, cal, window=_instant)
    for i, ((ra, _), (ri, _)) in enumerate(zip(avg, inst)):
        print(f"wheel {i} zero noise: max |res| {np.abs(ra).max():.5f} m/s (as instantaneous {np.abs(ri).max():.4f})")
        assert np.abs(ra).max() < 0.5 * q + 1e-3
        assert np.abs(ri).max() > 10 * np.abs(ra).max()
    avg, _ = glyrs_residuals(d, cal)
    inst, _ = glyrs_residuals(d, cal, window=_instant)
    table1 = paper_config().glyrs
    for name, sigma in (("GL1", table1.gl1_sigma_mps2), ("GL2", table1.gl2_sigma_mps2), ("YRS", table1.yrs_sigma_radps)):
        ra, ri = np.abs(avg[name][0]).max(), np.abs(inst[name][0]).max()
        print(f"{name} zero noise: max |res| {ra:.2e} (as instantaneous {ri:.2e}; Table 1 sigma {sigma:.3f})")
        # the test's own truth (second differences of 100 Hz positions over bumps) is good to ~5e-3
        assert ra < 0.1 * sigma
        assert ri > 10 * ra


def _dd_setup(sim_dir, drive):
    from vehnav.gnss.ephemeris import load_nav, transmit_time_and_position
    from vehnav.gnss.spp import elevation_rad
    from vehnav.io.rinex import read_obs

    rov, base = read_obs(sim_dir / "rover.obs"), read_obs(sim_dir / "base.obs")
    eph = load_nav(sim_dir / "nav.nav")
    assert np.array_equal(rov.t_gps_s, base.t_gps_s) and list(rov.sats) == list(base.sats)
    tr = drive.truth
    idx = _truth_at(tr, rov.t_gps_s)
    lever = np.asarray(drive.config.gnss.antenna_lever_b_m)
    r_rov = tr.r_e[idx] + tr.R_e_b[idx] @ lever
    r_base = np.asarray(drive.config.gnss.base_ecef_m)
    ne, ns = rov.t_gps_s.size, rov.sats.size
    rho = {"rov": np.full((ne, ns), np.nan), "base": np.full((ne, ns), np.nan)}
    rate = {"rov": np.full((ne, ns), np.nan), "base": np.full((ne, ns), np.nan)}
    el = np.full((ne, ns), np.nan)
    for j, s in enumerate(rov.sats):
        ok = np.isfinite(rov.l1_cyc[:, j]) & np.isfinite(base.l1_cyc[:, j])
        if not ok.any():
            continue
        t = rov.t_gps_s[ok]
        for who, rr in (("rov", r_rov[ok]), ("base", np.broadcast_to(r_base, (ok.sum(), 3)))):
            sol = transmit_time_and_position(eph, s, t, rr)
            rho[who][ok, j] = sol.range_m
            if who == "rov":
                el[ok, j] = elevation_rad(sol.r_sat_e_rx, rr)
                # range rate from the truth 10 ms either side
                ip, im = idx[ok] + 1, idx[ok] - 1
                rp = tr.r_e[ip] + tr.R_e_b[ip] @ lever
                rm = tr.r_e[im] + tr.R_e_b[im] @ lever
            else:
                rp = rm = rr
            plus = transmit_time_and_position(eph, s, t + 0.01, rp).range_m
            minus = transmit_time_and_position(eph, s, t - 0.01, rm).range_m
            rate[who][ok, j] = (plus - minus) / 0.02
    for who in rate:   # no truth 10 ms before the first epoch
        rate[who][idx == 0] = np.nan
    return rov, base, rho, rate, el


@pytest.fixture(scope="module")
def dd_data(sim_dir, drive):
    return _dd_setup(sim_dir, drive)


def _dd(x_rov, x_base, ref):
    sd = x_rov - x_base
    return sd[:, [ref]] - sd


def test_georinex_opens_the_written_rinex(sim_dir, cal):
    import georinex as gr

    for name in ("rover.obs", "base.obs"):
        ds = gr.load(sim_dir / name, useindicators=True)
        assert ds.sizes["time"] == int(DURATION_S) and ds.sizes["sv"] >= 7
        for code in ("L1", "L2", "C1", "P1", "P2", "D1", "D2"):
            assert code in ds and np.isfinite(ds[code].values).sum() > 0
    nav = gr.load(sim_dir / "nav.nav")
    assert nav.sizes["sv"] >= 28
    ds = gr.load(sim_dir / "rover.obs", useindicators=True)
    flagged = [s for s in cal["gnss"]["rover_cycle_slips"] if s["lli_flagged"]]
    unflagged = [s for s in cal["gnss"]["rover_cycle_slips"] if not s["lli_flagged"]]
    assert flagged and unflagged
    lli = np.nan_to_num(ds["L1lli"].values).astype(int)
    assert int((lli & 1).sum()) == len(flagged)


def _var_dd(el, ref):
    """DD variance in units of sigma_zenith^2 for the sigma / sin(el) model (base elevations
    are within 1e-3 rad of the rover's at a few km: the rover's are used)."""
    var_sd = 2 * (1 / np.sin(el)) ** 2
    return var_sd[:, [ref]] + var_sd


def test_dd_carrier_phase_is_integer_cycles(drive, dd_data, cal):
    from vehnav.models.signals import LAMBDA_L1_M, LAMBDA_L2_M

    rov, base, rho, _, el = dd_data
    ref = int(np.nanargmax(np.nanmean(el, axis=0)))
    assert np.isfinite(el[:, ref]).all()
    dd_rho = _dd(rho["rov"], rho["base"], ref)
    sig_dd = drive.config.gnss.phase_sigma_m * np.sqrt(_var_dd(el, ref))
    slips = {(s["sat"], s["t_gps_s"]) for s in cal["gnss"]["rover_cycle_slips"]}
    for lam, L_r, L_b in ((LAMBDA_L1_M, rov.l1_cyc, base.l1_cyc), (LAMBDA_L2_M, rov.l2_cyc, base.l2_cyc)):
        x = (lam * _dd(L_r, L_b, ref) - dd_rho) / lam          # DD ambiguity in cycles
        frac = x - np.round(x)
        good = np.isfinite(frac) & (el > np.radians(10))
        good[:, ref] = False
        z = (frac * lam / sig_dd)[good]
        print(f"lambda {lam:.4f} m: DD phase - DD true range - integer: max {np.abs(frac[good]).max():.3f} cyc, "
              f"rms {np.sqrt(np.mean(frac[good] ** 2)):.4f} cyc; / sigma_DD: mean {z.mean():+.3f} "
              f"std {z.std():.3f} max {np.abs(z).max():.2f} over {z.size} DDs")
        assert z.size > 1000
        # every DD is an integer number of cycles: the remainder is noise-sized, never half a cycle
        assert np.abs(frac[good]).max() < 0.4 and np.abs(z).max() < 6.0
        # noise plus multipath as modelled (the residual atmosphere of a 3 km baseline, ~2.5 mm
        # rms in a zero-noise drive, adds under 5 % to sigma_DD); sampling: as for the code below
        assert abs(z.std() - 1.0) < 0.15
        # the integer only changes at a cycle slip of the pair
        n_int = np.round(x)
        for j in range(x.shape[1]):
            ok = np.flatnonzero(good[:, j])
            jumps = ok[1:][np.diff(n_int[ok, j]) != 0]
            for k in jumps:
                t = rov.t_gps_s[k]
                assert (rov.sats[j], t) in slips or (rov.sats[ref], t) in slips


def test_dd_code_and_doppler_residuals_match_the_noise_model(drive, dd_data):
    from vehnav.models.signals import LAMBDA_L1_M

    rov, base, rho, rate, el = dd_data
    spec = drive.config.gnss
    ref = int(np.nanargmax(np.nanmean(el, axis=0)))
    good = np.isfinite(el) & (el > np.radians(10))
    good[:, ref] = False
    var_dd = _var_dd(el, ref)
    res_c = _dd(rov.c1_m, base.c1_m, ref) - _dd(rho["rov"], rho["base"], ref)
    z = (res_c / (spec.code_sigma_m * np.sqrt(var_dd)))[good]
    print(f"DD C1 residual / sigma: mean {z.mean():+.3f}, std {z.std():.3f}, n={z.size}")
    # multipath is 64 % of the variance, Gauss-Markov with tau 5 s (rover) / 30 s (base); the
    # reference satellite's share (half of each DD) is common to all DDs of an epoch, so over
    # 400 s the mean has ~13 independent values of variance ~0.3: sigma of the mean ~0.16
    assert abs(z.mean()) < 0.5 and abs(z.std() - 1.0) < 0.15
    res_d = _dd(-LAMBDA_L1_M * rov.d1_hz, -LAMBDA_L1_M * base.d1_hz, ref) - _dd(rate["rov"], rate["base"], ref)
    z = (res_d / (LAMBDA_L1_M * spec.doppler_sigma_hz * np.sqrt(var_dd)))[good & np.isfinite(res_d)]
    print(f"DD D1 residual / sigma: mean {z.mean():+.3f}, std {z.std():.3f}, n={z.size}")
    ne = rov.t_gps_s.size
    # white noise; DDs of one epoch share the reference satellite's error (half the variance)
    assert abs(z.mean()) < 4 * np.sqrt(0.5 / ne + 0.5 / z.size) and abs(z.std() - 1.0) < 0.05


def test_gnss_fix_agrees_with_truth(drive):
    fx, tr = drive.gnss_fix, drive.truth
    idx = _truth_at(tr, fx.t_gps_s)
    r_ant = tr.r_e[idx] + tr.R_e_b[idx] @ np.asarray(drive.config.gnss.antenna_lever_b_m)
    llh = frames.ecef_to_llh(r_ant)
    d_n = np.einsum("nji,nj->ni", frames.R_e_n(llh[:, 0], llh[:, 1]), fx.r_e - r_ant)
    z = d_n / fx.sigma_enu_m
    print("gnss_fix ENU error / sigma: mean", np.round(z.mean(axis=0), 3), "std", np.round(z.std(axis=0), 3))
    assert np.all(np.abs(z.mean(axis=0)) < 0.5) and np.all(np.abs(z.std(axis=0) - 1.0) < 0.3)


def test_same_seed_gives_byte_identical_files(tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    simulate(a, "straight", seed=5, duration_s=30.0)
    simulate(b, "straight", seed=5, duration_s=30.0)
    simulate(c, "straight", seed=6, duration_s=30.0)
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    assert {"drive.toml", "imu.csv", "wheels.csv", "glyrs.csv", "rover.obs", "base.obs", "nav.nav",
            "gnss_fix.csv", "truth.csv", "truth.toml"} <= set(names)
    for n in names:
        assert (a / n).read_bytes() == (b / n).read_bytes(), n
    assert (a / "imu.csv").read_bytes() != (c / "imu.csv").read_bytes()


def test_estimator_slip_config_finds_the_injected_slips_with_few_false_events(drive, cal):
    """All three estimators' arcs (`vehnav.gnss.frontend.estimator_slip_config`): every injected rover slip starts
    a new arc at its epoch, and no false event falls on a satellite the DDs use (above the
    15 deg mask; the simulator's SNR is 35 + 15 sin(el) dB-Hz). Below it the geometry-free
    test does false-alarm (5 deg satellites: its fixed 3.5 cm floor is ~2 sigma there),
    harmlessly. The default Doppler threshold floods a 1 Hz drive with false events."""
    from vehnav.gnss.frontend import estimator_slip_config
    from vehnav.gnss.slips import SlipConfig, detect_slips
    from vehnav.io.rinex import read_obs

    snr_mask = 35.0 + 15.0 * np.sin(np.radians(15.0))
    true = {(s["sat"], s["t_gps_s"]) for s in cal["gnss"]["rover_cycle_slips"]}
    for rx in (read_obs(drive.rover_obs), read_obs(drive.base_obs)):
        events = detect_slips(rx, estimator_slip_config()).events
        found = {(e.sat, e.t_gps_s) for e in events}
        if rx.marker != "BASE":
            assert true <= found
            assert len(detect_slips(rx, SlipConfig()).events) > 20 * len(found)
        sats = list(rx.sats)
        false_used = [e for e in events if (e.sat, e.t_gps_s) not in true
                      and rx.snr1_dbhz[e.epoch, sats.index(e.sat)] >= snr_mask]
        assert false_used == []


def test_effective_wss_scale_carries_the_mean_drive_slip(drive, cal):
    """``[wheels] S_effective`` (what a slip-free eq (22) can recover) is the tyre scale
    divided by ``1 +`` the speed-squared-weighted mean rear slip of the truth; the rear-drive
    car's traction makes it smaller than ``S_eq22``."""
    tr = drive.truth
    k, v = tr.extras["kappa_rear"], tr.extras["speed_mps"]
    m = v > 0.5
    kbar = float((k * v * v)[m].sum() / (v * v)[m].sum())
    assert kbar > 1e-3                                  # traction, drag and rolling resistance
    s, s_eff = cal["wheels"]["S_eq22"], cal["wheels"]["S_effective"]
    assert cal["wheels"]["longitudinal_slip"] is True
    assert s_eff == pytest.approx(s / (1.0 + kbar), abs=5e-5)
    assert s - s_eff > 0.5 * s * kbar


def test_wheels_without_slip_follow_the_paper_model():
    """``WheelErrorModel(longitudinal_slip=False)``: the rear-wheel average is the rear axle's
    forward speed times ``1 + e`` (no noise: exact to the interval averaging), so the
    effective scale is the tyre's ``1 / (1 + e)``; with slip the same motion reads faster."""
    from vehnav.sim import vehicle_sensors as vs
    from vehnav.sim.library import paper_scenario
    from vehnav.sim.scenario import build

    b = build(paper_scenario(), duration_s=420.0)
    spec = paper_config().wheels
    t = np.arange(1, int(420.0 * spec.rate_hz) + 1) / spec.rate_hz
    off = vs.WheelErrorModel(longitudinal_slip=False)
    on = vs.WheelErrorModel()
    free = vs.rolling_speeds(b, t, with_slip=False)
    slip = vs.rolling_speeds(b, t)
    moving = free[:, 2] > 1.0
    assert moving.sum() > 1000
    # rolling with slip is (1 + kappa) times the free rolling speed
    assert np.all(slip[moving, 2] > free[moving, 2] * (1 - 0.05))
    assert np.abs(slip[moving, 2] / free[moving, 2] - 1).max() > 1e-3
    zero = np.random.default_rng(0)
    _, roll_off = vs.wheel_speeds(b, t, spec, zero, off)
    _, roll_on = vs.wheel_speeds(b, t, spec, zero, on)
    assert vs.effective_scale(b, t, roll_off, spec, off) == pytest.approx(1 / (1 + off.radius_scale_error), abs=1e-12)
    assert vs.effective_scale(b, t, roll_on, spec, on) < 1 / (1 + on.radius_scale_error) - 5e-4


def test_truth_toml_has_the_slip_compliances_and_drive_toml_does_not(sim_dir, cal):
    """``[wheels]`` carries the tyre model's closed form (`vehnav.sim.slip_truth`) and the
    drive's fit with the estimator's regressors; an estimator must not see either."""
    from vehnav.sim import slip_truth
    from vehnav.sim.dynamics import VehicleParams

    w = cal["wheels"]
    cf = slip_truth.closed_form(VehicleParams())
    assert w["slip_lat_rad_per_mps2"] == cf.lat_rad_per_mps2
    assert (w["slip_drive_per_mps2"], w["slip_brake_per_mps2"]) == (cf.drive_per_mps2, cf.brake_per_mps2)
    # the fit of this drive's truth: the closed form within 5 % laterally and in traction;
    # k_brake's depends on how much of the braking is light (rolling resistance and drag
    # keep the rear tyres in traction there): 0.94 of the closed form on these 600 s, 1.36
    # on the whole paper drive (docs/slip-truth.md)
    assert w["slip_lat_effective_rad_per_mps2"] == pytest.approx(cf.lat_rad_per_mps2, rel=0.05)
    assert w["slip_drive_effective_per_mps2"] == pytest.approx(cf.drive_per_mps2, rel=0.05)
    assert w["slip_brake_effective_per_mps2"] == pytest.approx(cf.brake_per_mps2, rel=0.35)
    text = (sim_dir / "drive.toml").read_text()
    for key in [k for k in w if k.startswith("slip_")]:
        assert key not in text and repr(w[key]) not in text
