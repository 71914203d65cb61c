"""Simulate a drive and write it as a drive directory (the README's format) plus ``truth.csv`` and
``truth.toml``.

``simulate(out_dir, scenario, seed)`` runs the scenario through the dynamics, synthesizes
every sensor from the one smooth truth, and writes with the project's writer
(`vehnav.io.drive_dir.write_drive`) and RINEX writer. Estimators read ``drive.toml`` and
the sensor files only; the calibration truth (true WSS scale, b->v and b->GY
misalignments, biases, the slip compliances of strategy 5 (`vehnav.sim.slip_truth`), cycle
slips, receiver clocks) goes to ``truth.toml`` and the
time series truth to ``truth.csv``. The GNSS error model's parameters (multipath share,
time constants and L1/L2 correlation, ionosphere) go into ``drive.toml``'s ``[gnss]`` as
the receiver's and site's data sheet (`gnss_data_sheet`), like the other sensors' noise
specs; the realized errors never leave the simulator. Each sensor draws from its own seeded stream
(``SeedSequence(seed).spawn``), so the same seed gives byte-identical files.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w

from vehnav import frames
from vehnav.config import DriveConfig, DriveInfo, Files, GnssSpec, Outage, Sensors, paper_config
from vehnav.drive import Drive, GlyrsStream, GnssFixStream, ImuStream, Truth, WheelStream
from vehnav.io.drive_dir import write_drive
from vehnav.io.rinex_write import write_obs
from vehnav.sim import imu as imu_mod
from vehnav.sim import slip_truth
from vehnav.sim import vehicle_sensors as vs
from vehnav.sim.library import SCENARIOS
from vehnav.sim.scenario import BuiltScenario, Scenario, build, scenario_from_toml, ScenarioError

BASE_OFFSET_ENU_M = (1800.0, 2200.0, 4.0)     # base pillar relative to the start point


@dataclass
class SimResult:
    out_dir: Path
    built: BuiltScenario
    drive: Drive
    truth_calibration: dict


def nav_file() -> Path:
    """The real broadcast ephemeris shipped with vehnav (`vehnav.data`)."""
    from vehnav.data import rinex_path

    return rinex_path("brdc1820.10n")


def resolve_scenario(scenario: str | Path | Scenario) -> Scenario:
    if isinstance(scenario, Scenario):
        return scenario
    if str(scenario) in SCENARIOS:
        return SCENARIOS[str(scenario)]()
    p = Path(scenario)
    if p.suffix == ".toml" or p.is_file():
        return scenario_from_toml(p)
    raise ScenarioError(f"unknown scenario {scenario!r}: expected one of {sorted(SCENARIOS)} or a TOML file")


# the loose fixes' error model (gnss_fix.csv): sigma x (0.6 white + 0.8 first-order Gauss-Markov
# with this time constant), i.e. 64 % of each variance correlated; drive.toml's [gnss] declares
# it (fix_correlated_share, fix_tau_s)
FIX_WHITE_AMPLITUDE, FIX_GM_AMPLITUDE = 0.6, 0.8
FIX_CORRELATED_SHARE = round(FIX_GM_AMPLITUDE ** 2, 12)
FIX_TAU_S = 10.0


def drive_config(b: BuiltScenario, base_r_e: np.ndarray, gnss: bool) -> DriveConfig:
    """The drive.toml: the paper's sensor set with this vehicle's surveyed lever arms.

    Lever arms are measured (true) values; the mounting angles are left at the a-priori
    zero with a 3 deg sigma (the estimators calibrate them); outage windows in GPS time.
    """
    cfg = paper_config()
    p, g = b.params, b.geometry
    outs = tuple(Outage(start_gps_s=b.t0_gps_s + a, end_gps_s=b.t0_gps_s + e, label=lab)
                 for (a, e, lab) in b.outages_rel_s)
    return dataclasses.replace(
        cfg,
        drive=DriveInfo(name=b.scenario.name, description=f"vehnav.sim scenario '{b.scenario.name}'"),
        files=Files(),
        sensors=Sensors(imu=True, wheels=True, glyrs=True, gnss=gnss, gnss_fix=gnss),
        glyrs=dataclasses.replace(cfg.glyrs, lever_b_m=tuple(float(x) for x in g.lever_b(g.glyrs_v_m))),
        wheels=dataclasses.replace(cfg.wheels, rear_axle_lever_b_m=tuple(float(x) for x in g.lever_b(g.rear_axle_v(p))),
                                   drive_axle="rear"),   # the car of `vehnav.sim.dynamics` (its data sheet)
        gnss=dataclasses.replace(cfg.gnss, antenna_lever_b_m=tuple(float(x) for x in g.lever_b(g.antenna_v_m)),
                                 base_ecef_m=tuple(float(x) for x in base_r_e),
                                 fix_correlated_share=FIX_CORRELATED_SHARE, fix_tau_s=FIX_TAU_S),
        outages=outs,
    )


def _truth_stream(b: BuiltScenario, t_rel: np.ndarray, extras: dict) -> Truth:
    kin = b.trajectory.kinematics(t_rel)
    ss = vs.side_slip(b, t_rel)
    d = b.dyn
    ex = {"side_slip_rear_rad": ss["rear"], "side_slip_front_rad": ss["front"], "side_slip_cg_rad": ss["cg"],
          "speed_mps": ss["speed_mps"], "steer_rad": np.interp(t_rel, d.t_s, d.steer_rad),
          "mu": np.interp(t_rel, d.t_s, d.mu), "kappa_front": np.interp(t_rel, d.t_s, d.kappa_front),
          "kappa_rear": np.interp(t_rel, d.t_s, d.kappa_rear)}
    ex.update(extras)
    return Truth(t_gps_s=b.t0_gps_s + t_rel, r_e=kin.r_e, v_e=kin.v_e, q_e_b=frames.quat_from_dcm(kin.R_e_b),
                 extras=ex)


def _gnss(b: BuiltScenario, cfg: DriveConfig, rngs, out: Path, t_end_rel: float, model):
    from vehnav.gnss.ephemeris import load_nav
    from vehnav.sim.gnss_obs import simulate_receiver

    nav = nav_file()
    eph = load_nav(nav)
    lever = np.asarray(cfg.gnss.antenna_lever_b_m)
    tr = b.trajectory

    def rover_pos(t_gps):
        t_rel = np.clip(np.asarray(t_gps) - b.t0_gps_s, tr.t0_s, tr.t_end_s)
        k = tr.kinematics(t_rel)
        return k.r_e + np.einsum("nij,j->ni", k.R_e_b, lever)

    base_r_e = np.asarray(cfg.gnss.base_ecef_m)

    def base_pos(t_gps):
        return np.broadcast_to(base_r_e, (np.size(t_gps), 3)).copy()

    t_ep = b.t0_gps_s + np.arange(0.0, math.floor(t_end_rel - 0.02) + 1.0, 1.0 / cfg.gnss.rover_rate_hz)
    t_base = b.t0_gps_s + np.arange(0.0, math.floor(t_end_rel - 0.02) + 1.0, 1.0 / cfg.gnss.base_rate_hz)
    if not eph.available(eph.sats, np.full(len(eph.sats), t_ep[0])).any():
        raise ScenarioError(f"the drive starts at GPS second {t_ep[0]:.0f}, outside the broadcast ephemeris {nav}; "
                         "set the scenario's start_gps_time inside 2010-07-01")
    rover = simulate_receiver("ROVER", eph, t_ep, rover_pos, cfg.gnss, rngs[0], model, True, base_r_e)
    base = simulate_receiver("BASE", eph, t_base, base_pos, cfg.gnss, rngs[1], dataclasses.replace(
        model, slips_flagged=0, slips_unflagged=0), False, base_r_e, sats=rover.sats)
    for rx, fname in ((rover, cfg.files.rover_obs), (base, cfg.files.base_obs)):
        write_obs(out / fname, rx.t_gps_s, rx.sats, {k: getattr(rx, k) for k in (
            "l1_cyc", "l2_cyc", "c1_m", "p1_m", "p2_m", "d1_hz", "d2_hz", "snr1_dbhz", "snr2_dbhz")},
            rx.lli1, rx.lli2, rx.approx_r_e, rx.name, 1.0 / (cfg.gnss.rover_rate_hz if rx is rover
                                                             else cfg.gnss.base_rate_hz),
            comments=("simulated by vehnav.sim (broadcast orbits brdc1820.10n)",))
    shutil.copyfile(nav, out / cfg.files.nav)
    # loose fixes: the true antenna position plus white and Gauss-Markov errors (RTK-like)
    r_ant = rover_pos(t_ep)
    llh = frames.ecef_to_llh(r_ant)
    sig = np.array([0.02, 0.02, 0.04])
    rng = rngs[2]
    err_enu = sig * (FIX_WHITE_AMPLITUDE * rng.standard_normal((t_ep.size, 3))
                     + FIX_GM_AMPLITUDE * imu_mod.gauss_markov(rng, t_ep.size, 3, 1.0, 1.0, FIX_TAU_S))
    r_fix = r_ant + np.einsum("nij,nj->ni", frames.R_e_n(llh[:, 0], llh[:, 1]), err_enu)
    llh_fix = frames.ecef_to_llh(r_fix)
    fix = GnssFixStream(t_ep, np.degrees(llh_fix[:, 0]), np.degrees(llh_fix[:, 1]), llh_fix[:, 2],
                        np.broadcast_to(sig, (t_ep.size, 3)).copy())
    return rover, base, fix


def gnss_data_sheet(spec: GnssSpec, model) -> GnssSpec:
    """``spec`` with the error model's declared (data-sheet) parameters of the
    time-correlated errors: the multipath share and time constants, its L1/L2 correlation
    (the simulator puts the same multipath in metres on both frequencies), the zenith
    ionosphere gradient in ppm and the zenith ionospheric delay. Model parameters, not realized errors."""
    return dataclasses.replace(
        spec, multipath_share=1.0 - model.white_share, multipath_tau_rover_s=model.mp_tau_rover_s,
        multipath_tau_base_s=model.mp_tau_base_s, multipath_l1_l2_correlation=1.0,
        # zenith L1 delay I0 (1 + g (E + N / 2)): gradient I0 g |(1, 1/2)| per metre
        iono_gradient_ppm=1e6 * model.iono_zenith_l1_m * model.iono_gradient_per_m * math.hypot(1.0, 0.5),
        iono_zenith_l1_m=model.iono_zenith_l1_m)


def zero_noise_config(cfg: DriveConfig) -> DriveConfig:
    """The same sensors without random errors (white noise, biases, multipath set to 0)."""
    r = dataclasses.replace
    return r(cfg,
             imu=r(cfg.imu, gyro_arw_rad_per_sqrt_s=0.0, acc_vrw_mps_per_sqrt_s=0.0, gyro_bias_sigma_radps=0.0,
                   acc_bias_sigma_mps2=0.0, gyro_scale_sigma=0.0, acc_scale_sigma=0.0),
             glyrs=r(cfg.glyrs, gl1_sigma_mps2=0.0, gl2_sigma_mps2=0.0, yrs_sigma_radps=0.0, gl_bias_sigma_mps2=0.0,
                     yrs_bias_sigma_radps=0.0),
             wheels=r(cfg.wheels, sigma_mps=0.0),
             gnss=r(cfg.gnss, code_sigma_m=0.0, phase_sigma_m=0.0, doppler_sigma_hz=0.0))


def _imu_samples(b: BuiltScenario, cfg: DriveConfig, t_imu: np.ndarray, dt: float, rng):
    """``(acc, gyro, err)``: the IMU samples at ``t_imu`` (averages over ``(t - dt, t]``) and their realized errors."""
    f_b, w_b = imu_mod.ideal_imu(b.trajectory, t_imu, dt)
    err, wa, wg = imu_mod.imu_errors(rng, cfg.imu, t_imu.size)
    acc, gyro = imu_mod.corrupt(f_b, w_b, err, wa, wg)
    return acc, gyro, err


def _truth_with_biases(b: BuiltScenario, t_truth: np.ndarray, err, t_gl: np.ndarray, gl_err) -> Truth:
    """The truth stream at ``t_truth`` with the IMU and GL/YRS bias trajectories among its extras."""
    pad = lambda a: np.concatenate([a[:1], a])   # noqa: E731  (no IMU sample at t = 0)
    extras = {f"acc_bias_{c}_mps2": pad(err.acc_bias_mps2[:, i]) for i, c in enumerate("xyz")}
    extras.update({f"gyro_bias_{c}_radps": pad(err.gyro_bias_radps[:, i]) for i, c in enumerate("xyz")})
    extras["gl1_bias_mps2"] = np.interp(t_truth, t_gl, gl_err.gl_bias_mps2[:, 0])
    extras["gl2_bias_mps2"] = np.interp(t_truth, t_gl, gl_err.gl_bias_mps2[:, 1])
    extras["yrs_bias_radps"] = np.interp(t_truth, t_gl, gl_err.yrs_bias_radps)
    return _truth_stream(b, t_truth, extras)


def _gnss_truth(m, rover, base) -> dict:
    """truth.toml's ``[gnss]``: model ionosphere, rover cycle slips, receivers' first/last clock biases."""
    return {"iono": {"zenith_l1_m": m.iono_zenith_l1_m,       # `vehnav.models.ionosphere`'s p
                     "gradient_east_ppm": 1e6 * m.iono_zenith_l1_m * m.iono_gradient_per_m,
                     "gradient_north_ppm": 0.5e6 * m.iono_zenith_l1_m * m.iono_gradient_per_m},
            "rover_cycle_slips": rover.slips,
            "rover_clock_bias_first_last_s": [float(rover.clock_s[0]), float(rover.clock_s[-1])],
            "base_clock_bias_first_last_s": [float(base.clock_s[0]), float(base.clock_s[-1])]}


def slip_compliance_truth(b: BuiltScenario, t_rel_s: np.ndarray, wheel_model) -> dict[str, float]:
    """truth.toml's ``[wheels]`` slip-compliance keys (`vehnav.sim.slip_truth`): the tyre
    model's closed form (``slip_lat_rad_per_mps2``, ``slip_drive_per_mps2``,
    ``slip_brake_per_mps2``) and this drive's fit with the estimator's regressors at
    ``t_rel_s`` (``slip_lat_effective_rad_per_mps2``, ...; left out when the drive has too
    little traction or braking in the linear tyre range to fit)."""
    out = slip_truth.closed_form(b.params, wheel_model.longitudinal_slip).as_toml()
    try:
        fit = slip_truth.drive_fit(b.params, **slip_truth.truth_samples(b, t_rel_s),
                                   longitudinal_slip=wheel_model.longitudinal_slip)
    except ValueError:
        return out
    return out | fit.as_toml("_effective")


def _truth_calibration(sc: Scenario, seed: int, t0: float, T: float, b: BuiltScenario, wheel_model, s_effective,
                       err, gl_err, cal_gnss: dict, slip: dict) -> dict:
    """truth.toml's content: scenario, calibration truth and what truth.csv's extra columns mean."""
    g = b.geometry
    return {
        "scenario": sc.name, "seed": int(seed), "t0_gps_s": t0, "duration_s": T,
        "wheels": {"radius_scale_error": wheel_model.radius_scale_error,
                   "S_eq22": 1.0 / (1.0 + wheel_model.radius_scale_error),
                   "S_effective": s_effective, "longitudinal_slip": wheel_model.longitudinal_slip,
                   "quantum_mps": wheel_model.quantum_mps, "min_speed_mps": wheel_model.min_speed_mps,
                   "b_to_v_deg": list(g.b_to_v_deg), **slip},
        "glyrs": {"b_to_gy_deg": list(g.b_to_gy_deg),
                  "gl_bias_initial_mps2": [float(x) for x in gl_err.gl_bias_mps2[0]],
                  "yrs_bias_initial_radps": float(gl_err.yrs_bias_radps[0])},
        "imu": {"acc_bias_initial_mps2": [float(x) for x in err.acc_bias_mps2[0]],
                "gyro_bias_initial_radps": [float(x) for x in err.gyro_bias_radps[0]],
                "acc_scale": [float(x) for x in err.acc_scale], "gyro_scale": [float(x) for x in err.gyro_scale],
                "sample_convention": "average over (t - dt, t]"},
        "vehicle": {k: float(v) for k, v in dataclasses.asdict(b.params).items()},
        "lever_arms_b_m": {"glyrs": [float(x) for x in g.lever_b(g.glyrs_v_m)],
                           "rear_axle": [float(x) for x in g.lever_b(g.rear_axle_v(b.params))],
                           "antenna": [float(x) for x in g.lever_b(g.antenna_v_m)],
                           "wheels_fl_fr_rl_rr": [[float(x) for x in g.lever_b(c)]
                                                  for c in g.wheel_centres_v(b.params)]},
        "gnss": cal_gnss,
        "truth_csv_extras": {
            "side_slip_rear_rad": "side slip of the rear-axle centre, atan2(v_x, v_y) in v (eq (11)'s beta_r; + = moving right)",
            "side_slip_front_rad": "the same at the front-axle centre (relative to the vehicle axis, not the wheel)",
            "side_slip_cg_rad": "the same at the CG",
            "speed_mps": "ground speed of the CG",
            "steer_rad": "front-wheel steering angle, + = left",
            "mu": "surface friction under the vehicle",
            "kappa_front": "longitudinal slip ratio of each front wheel", "kappa_rear": "of each rear wheel",
            "acc_bias_*_mps2, gyro_bias_*_radps": "IMU Gauss-Markov biases (value of the sample ending here)",
            "sample convention": "imu, wheels and glyrs samples stamped t are averages over (t - dt, t]",
            "gl1_bias_mps2, gl2_bias_mps2, yrs_bias_radps": "GL/YRS sensor biases (20 Hz process, linear in "
                                                              "between); eq (5)'s b_GL1, b_GL2 on f_x, f_y are "
                                                              "(b1 + b2) cos45 and (b2 - b1) cos45 by eq (4)",
        },
    }


def simulate(out_dir: str | Path, scenario: str | Path | Scenario = "paper", seed: int = 0,
             duration_s: float | None = None, gnss: bool = True, zero_noise: bool = False,
             gnss_errors: "GnssErrorModel | None" = None,
             wheel_errors: "vs.WheelErrorModel | None" = None) -> SimResult:
    """Simulate ``scenario`` (a built-in name, a TOML path or a `Scenario`) into ``out_dir``.

    ``zero_noise``: no random sensor errors (the deterministic ones stay: wheel radius scale
    error and quantization, mounting misalignments, receiver clocks, atmosphere, slips);
    drive.toml still declares the data-sheet sigmas (zero sigmas are refused at load).
    ``gnss_errors``: the GNSS error model (`vehnav.sim.gnss_obs.GnssErrorModel`; default its
    defaults), e.g. ``GnssErrorModel(white_share=1.0)`` for white observation errors only.
    ``wheel_errors``: the wheel-speed error model (`vehnav.sim.vehicle_sensors.WheelErrorModel`),
    e.g. ``WheelErrorModel(longitudinal_slip=False)`` for wheel speeds without tyre slip."""
    from vehnav.sim.gnss_obs import GnssErrorModel

    gnss_errors = GnssErrorModel() if gnss_errors is None else gnss_errors
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = resolve_scenario(scenario)
    b = build(sc, duration_s=duration_s)
    T = float(b.dyn.t_s[-1])
    r0 = b.trajectory.kinematics(np.array([0.0])).r_e[0]
    base_r_e = frames.enu_to_ecef(np.asarray(BASE_OFFSET_ENU_M), frames.ecef_to_llh(r0))
    cfg = drive_config(b, base_r_e, gnss)
    cfg = dataclasses.replace(cfg, gnss=gnss_data_sheet(cfg.gnss, gnss_errors))
    # drive.toml keeps the data sheet (sigmas > 0, as `vehnav.config` requires: the estimators
    # cannot use a zero sigma); a zero-noise drive is only generated without random errors
    declared = cfg if not zero_noise else dataclasses.replace(cfg, drive=dataclasses.replace(
        cfg.drive, description=cfg.drive.description + " without random sensor errors (zero noise; drive.toml "
                                                        "keeps the data-sheet sigmas)"))
    if zero_noise:
        cfg = zero_noise_config(cfg)
    ss = np.random.SeedSequence(seed).spawn(6)
    rng_imu, rng_wheel, rng_gl, rng_rover, rng_base, rng_fix = (np.random.default_rng(s) for s in ss)
    # IMU: sample k averages (t_k - dt, t_k]
    dt = 1.0 / cfg.imu.rate_hz
    n_imu = int(round(T * cfg.imu.rate_hz))
    t_imu = np.arange(1, n_imu + 1) * dt
    acc, gyro, err = _imu_samples(b, cfg, t_imu, dt, rng_imu)
    # wheels and GL/YRS at 20 Hz
    # wheels and GL/YRS: averages over (t - dt, t], first sample at dt (as the IMU)
    t_veh = np.arange(1, int(round(T * cfg.wheels.rate_hz)) + 1) / cfg.wheels.rate_hz
    wheel_model = vs.WheelErrorModel() if wheel_errors is None else wheel_errors
    wheels, rolling = vs.wheel_speeds(b, t_veh, cfg.wheels, rng_wheel, wheel_model)
    s_effective = vs.effective_scale(b, t_veh, rolling, cfg.wheels, wheel_model)
    t_gl = np.arange(1, int(round(T * cfg.glyrs.rate_hz)) + 1) / cfg.glyrs.rate_hz
    gl_meas, _, gl_err = vs.glyrs(b, t_gl, cfg.glyrs, rng_gl)
    # truth at the IMU rate, with the bias trajectories
    t_truth = np.arange(0, n_imu + 1) * dt
    truth = _truth_with_biases(b, t_truth, err, t_gl, gl_err)
    t0 = b.t0_gps_s
    drive_kw = {}
    cal_gnss = {}
    if gnss:
        rover, base, fix = _gnss(b, cfg, (rng_rover, rng_base, rng_fix), out, T, gnss_errors)
        drive_kw = dict(gnss_fix=fix, rover_obs=out / cfg.files.rover_obs, base_obs=out / cfg.files.base_obs,
                        nav=out / cfg.files.nav)
        cal_gnss = _gnss_truth(gnss_errors, rover, base)
    drive = Drive(config=declared,
                  imu=ImuStream(t0 + t_imu, gyro, acc),
                  wheels=WheelStream(t0 + t_veh, wheels),
                  glyrs=GlyrsStream(t0 + t_gl, gl_meas[:, 0], gl_meas[:, 1], gl_meas[:, 2]),
                  truth=truth, root=out, **drive_kw)
    write_drive(drive, out)
    slip = slip_compliance_truth(b, t_veh, wheel_model)
    cal = _truth_calibration(sc, seed, t0, T, b, wheel_model, s_effective, err, gl_err, cal_gnss, slip)
    (out / "truth.toml").write_text(tomli_w.dumps(cal), encoding="utf-8")
    return SimResult(out_dir=out, built=b, drive=drive, truth_calibration=cal)


def simulate_paper(out_dir: str | Path, seed: int = 0, duration_s: float | None = None,
                   gnss_errors=None) -> Path:
    """The paper's field test (`vehnav.sim.library.paper_scenario`) as a drive directory;
    returns the directory (`simulate` returns everything)."""
    return simulate(out_dir, "paper", seed, duration_s, gnss_errors=gnss_errors).out_dir


def simulate_paper_no_wheel_slip(out_dir: str | Path, seed: int = 0, duration_s: float | None = None) -> Path:
    """`simulate_paper` with wheel speeds that follow the paper's WSS model (no tyre
    longitudinal slip, `vehnav.sim.vehicle_sensors.WheelErrorModel.longitudinal_slip`): a
    diagnostic that separates the estimators from the slip the paper does not model."""
    return simulate(out_dir, "paper", seed, duration_s,
                    wheel_errors=vs.WheelErrorModel(longitudinal_slip=False)).out_dir
