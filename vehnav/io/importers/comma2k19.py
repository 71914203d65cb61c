"""``vehnav import comma2k19 SEGMENT OUT``: a comma2k19 segment -> a drive directory.

The segment (``shared/data/real/README.md``) holds numpy arrays (``np.save`` without the
suffix): ``processed_log/IMU/{accelerometer,gyro}`` (device frame forward, right, down;
m/s^2, rad/s; boot time), ``processed_log/CAN/wheel_speed`` (fl fr rl rr, m/s),
``processed_log/GNSS/live_gnss_ublox`` (lat, lon [deg], speed [m/s], UTC [ms since 1970],
altitude [m], bearing [deg]) and ``global_pose`` (the publisher's fused camera pose:
ECEF position, velocity, the quaternion camera -> ECEF, boot and GPS times).

* Boot time -> GPST by the constant offset measured from ``global_pose`` (frame_gps_times
  minus frame_times; its spread must be below 1 ms).
* The u-blox fixes are stamped by their UTC time + leap seconds (GPST), checked against
  their logging time (the fix must precede its log entry by less than 1 s); quality
  "single" (Q 5); the file gives no sigmas: ``[ublox] sigma_h_m`` / ``sigma_u_m`` assumed
  (u-blox M8 data sheet: 2.5 m CEP horizontal, i.e. ~2.1 m per axis); the altitude is
  checked to be ellipsoidal against global_pose (within ``max_height_diff_m``).
* ``global_pose`` -> truth.csv of the IMU point: the device holds both camera and IMU (lever
  unknown, 0 assumed); its frame is checked to be the IMU's (angular rate from the
  quaternions against the gyro) and rotated to b.
* The reference's clock against the fixes' (`vehnav.io.importers.reference_clock`): the
  fixes match ``global_pose`` ``delta`` later (segment 40: +0.12 s, 2.1 m -> 0.4 m RMS);
  ``[truth] time_offset_s = -delta`` puts the reference on the fixes' clock, the
  solutions' (``[reference] align_clock``; more than ``max_clock_offset_s`` is an error).
  Evaluation only: the IMU and the fixes are written as stamped.
* The boot clock against the fixes' (`vehnav.io.importers.speed_lag`): the wheel speeds
  (the mean of the four, one CAN frame) match the fixes' position-differenced speed ``lag``
  later (segment 40: +0.10 s). The IMU and the wheels are stamped by the same boot clock
  (and the same boot -> GPST mapping, global_pose's), and global_pose, stamped by it too,
  is off the fixes by about the same (+0.120 s, above): the mapping, not a CAN latency. So
  ``[imu] time_offset_s = [wheels] time_offset_s = -lag`` put both on the fixes' clock for
  the estimators (``[clock] align_boot``; more than ``max_offset_s`` is an error). The
  files keep the logged stamps.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vehnav import frames
from vehnav.io.importers import axes as axes_mod
from vehnav.io.importers import checks, reference_clock, speed_lag, timebase
from vehnav.io.importers.errors import ImportInputError
from vehnav.io.importers.fixes import Fixes, estimator_rows
from vehnav.io.importers.imu_csv import SCHEMA as IMU_SCHEMA
from vehnav.io.importers.settings import Setting, load_settings
from vehnav.io.importers.write import ImportedDrive, check_increasing, median_rate_hz

WEEK_S = 604800.0
MAX_FIX_LATENCY_S = 1.0        # a fix is logged within 1 s of its epoch (10-Hz receiver); more: a time-system slip
MIN_POSE_GYRO_CORR = 0.5       # angular rate from the reference quaternions vs the gyro, per axis


def _pos(v):
    return None if v > 0 else "must be > 0"


SCHEMA = {
    "axes": {"convention": Setting("str", "FRD", "IMU device frame (comma2k19: forward, right, down)",
                                   axes_mod.axes_problem)},
    "ublox": {"sigma_h_m": Setting("float", 2.1, "assumed per-axis horizontal sigma [m] (M8: 2.5 m CEP / 1.18)", _pos),
              "sigma_u_m": Setting("float", 4.2, "assumed vertical sigma [m] (twice the horizontal)", _pos),
              "sigma_vel_mps": Setting("float", 0.07, "assumed per-axis sigma of the speed-and-bearing velocity [m/s] "
                                       "(M8: 0.05 m/s at 50 %)", _pos),
              "velocity": Setting("bool", True, "write the east/north velocity from speed and bearing"),
              "max_height_diff_m": Setting("float", 10.0, "altitude vs global_pose height: more is MSL, not ellipsoidal",
                                           _pos)},
    "reference": {"align_clock": Setting("bool", True, "put global_pose on the fixes' clock ([truth] time_offset_s)"),
                  "max_clock_offset_s": Setting("float", 1.0, "a larger fixes-vs-global_pose clock offset is an error", _pos)},
    "wheels": {"unit": Setting("str", "m/s", "wheel speed unit: m/s or km/h",
                               lambda v: None if v in ("m/s", "km/h") else "must be 'm/s' or 'km/h'"),
               "sigma_mps": Setting("float", 0.05, "assumed per-sample sigma [m/s] (CAN quantum ~0.003 m/s)", _pos)},
    "clock": {"align_boot": Setting("bool", True, "put the boot-stamped IMU and wheel speeds on the fixes' clock "
                                    "([imu] / [wheels] time_offset_s, from the wheel speeds' lag against the fixes)"),
              "max_offset_s": Setting("float", 0.5, "a larger boot-clock offset against the fixes is an error", _pos)},
    "imu": {k: v for k, v in IMU_SCHEMA["imu"].items()},
    "drive": {"name": Setting("str", "comma2k19", "drive name")},
}


def _load(src: Path, rel: str) -> np.ndarray:
    p = src / rel
    if not p.is_file():
        raise ImportInputError(p, None, "missing: expected a comma2k19 segment (processed_log/ and global_pose/ "
                               "with numpy arrays)")
    try:
        return np.load(p, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise ImportInputError(p, None, f"not a numpy array file: {exc}") from None


def _finite_rows(path: Path, t: np.ndarray, v: np.ndarray, report: list[str], what: str):
    ok = np.isfinite(t) & np.all(np.isfinite(v.reshape(v.shape[0], -1)), axis=1)
    if not ok.all():
        bad = np.nonzero(~ok)[0]
        report.append(f"{path}: {bad.size} {what} row(s) with NaN dropped (rows {', '.join(map(str, bad[:10]))}"
                      f"{' ...' if bad.size > 10 else ''})")
    rows = np.nonzero(ok)[0]
    check_increasing(path, t[ok], rows + 1, "t")            # "line" = 1-based row of the array
    return t[ok], v[ok], rows


def _pose_frame_check(src: Path, t_pose, q_e_dev, t_imu, gyro_dev) -> str:
    """The reference quaternion's frame is the IMU's: its angular rate correlates with the gyro."""
    R = frames.dcm_from_quat(q_e_dev)
    dR = np.einsum("kji,kjl->kil", R[:-1], R[1:])                    # R_dev(k)^T R_dev(k+1)
    w = 0.5 * np.stack([dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0], dR[:, 1, 0] - dR[:, 0, 1]], axis=1)
    w /= np.diff(t_pose)[:, None]
    inside = (t_pose[:-1] >= t_imu[0]) & (t_pose[1:] <= t_imu[-1])
    g = np.column_stack([checks.interval_means(t_imu, gyro_dev[:, j], t_pose) for j in range(3)])
    corr = [float(np.corrcoef(w[inside, j], g[inside, j])[0, 1]) for j in range(3)]
    if min(corr) < MIN_POSE_GYRO_CORR:
        raise ImportInputError(src / "global_pose/frame_orientations", None, f"frame check: the angular rate of the "
                               f"reference quaternions correlates {corr[0]:+.2f} {corr[1]:+.2f} {corr[2]:+.2f} with the "
                               f"gyro x y z: the quaternion is not of the IMU (device) frame")
    return f"global_pose frame = IMU frame: angular-rate correlation with the gyro x y z {corr[0]:+.3f} {corr[1]:+.3f} {corr[2]:+.3f}"


def _fixes(src: Path, s: dict, offset_s: float, pose, report: list[str]) -> Fixes:
    path = src / "processed_log/GNSS/live_gnss_ublox/value"
    t_log, v, rows = _finite_rows(path, _load(src, "processed_log/GNSS/live_gnss_ublox/t"),
                            _load(src, "processed_log/GNSS/live_gnss_ublox/value"), report, "u-blox fix")
    if v.ndim != 2 or v.shape[1] != 6:
        raise ImportInputError(path, None, f"shape {v.shape}, expected (n, 6): lat, lon, speed, UTC ms, altitude, bearing")
    t = timebase.gpst_from_unix_utc(v[:, 3] / 1000.0)
    lat = t - (t_log + offset_s)
    if not (np.all(lat < 0.05) and np.all(lat > -MAX_FIX_LATENCY_S)):
        k = int(np.argmax(np.abs(lat + 0.2)))
        raise ImportInputError(path, int(rows[k]) + 1, f"time check: fix epoch (UTC + {int(timebase.leap_seconds_at_unix_utc(v[k, 3] / 1e3))} "
                               f"leap s) minus its log time (boot + offset) is {lat[k]:+.3f} s, expected -{MAX_FIX_LATENCY_S:g}"
                               f"..0 s: the UTC -> GPST leap seconds or the boot offset is wrong")
    check_increasing(path, t, rows + 1, "fix UTC time")
    t_p, r_p = pose
    h_ref = np.interp(t, t_p, frames.ecef_to_llh(r_p)[:, 2])
    dh = float(np.median(v[:, 4] - h_ref))
    if abs(dh) > s["ublox"]["max_height_diff_m"]:
        raise ImportInputError(path, None, f"height check: the u-blox altitude is {dh:+.1f} m from global_pose's "
                               f"ellipsoidal height (median): it is not ellipsoidal (above mean sea level?)")
    report.append(f"{path}: {t.size} u-blox fixes, quality single; latency to the log {-lat.max():.3f}..{-lat.min():.3f} s; "
                  f"altitude {dh:+.2f} m from global_pose's ellipsoidal height (median)")
    n = t.size
    sig = np.column_stack([np.full(n, s["ublox"]["sigma_h_m"])] * 2 + [np.full(n, s["ublox"]["sigma_u_m"])])
    if not s["ublox"]["velocity"]:
        return Fixes(t, v[:, 0], v[:, 1], v[:, 4], sig, quality=np.full(n, 5))
    bearing = np.radians(v[:, 5])                 # clockwise from north
    vel = np.column_stack([v[:, 2] * np.sin(bearing), v[:, 2] * np.cos(bearing)])   # east, north: no vertical
    return Fixes(t, v[:, 0], v[:, 1], v[:, 4], sig, quality=np.full(n, 5), vel_enu_mps=vel,
                 sigma_vel_enu_mps=np.full((n, 2), s["ublox"]["sigma_vel_mps"]))


def _truth(src: Path, offset_s: float, report: list[str]):
    gt = _load(src, "global_pose/frame_gps_times")
    t = gt[:, 0] * WEEK_S + gt[:, 1]
    r, v = _load(src, "global_pose/frame_positions"), _load(src, "global_pose/frame_velocities")
    q = _load(src, "global_pose/frame_orientations")
    t, stacked, _ = _finite_rows(src / "global_pose/frame_positions", t, np.column_stack([r, v, q]), report, "pose")
    q = stacked[:, 6:10] / np.linalg.norm(stacked[:, 6:10], axis=1, keepdims=True)
    return t, stacked[:, 0:3], stacked[:, 3:6], q


def run(src: str | Path, settings_path: str | Path | None = None) -> ImportedDrive:
    """Import a comma2k19 segment (module docstring)."""
    src = Path(src)
    if not src.is_dir():
        raise ImportInputError(src, None, "not a directory (expected a comma2k19 segment folder)")
    s = load_settings(SCHEMA, settings_path)
    report: list[str] = []
    gt = _load(src, "global_pose/frame_gps_times")
    offset = timebase.constant_offset_s(src / "global_pose/frame_gps_times", _load(src, "global_pose/frame_times"),
                                        gt[:, 0] * WEEK_S + gt[:, 1])
    t_p, r_p, v_p, q_dev = _truth(src, offset, report)
    # IMU
    ta, acc = _load(src, "processed_log/IMU/accelerometer/t"), _load(src, "processed_log/IMU/accelerometer/value")
    tg, gyro = _load(src, "processed_log/IMU/gyro/t"), _load(src, "processed_log/IMU/gyro/value")
    if ta.shape != tg.shape or not np.array_equal(ta, tg):
        raise ImportInputError(src / "processed_log/IMU/gyro/t", None, "the gyro and accelerometer time stamps differ: "
                               "expected one stamp per IMU sample")
    imu_path = src / "processed_log/IMU/accelerometer/value"
    t_boot, fg, _ = _finite_rows(imu_path, ta, np.column_stack([acc, gyro]), report, "IMU")
    R_b_s = axes_mod.R_b_s_from_axes(s["axes"]["convention"])
    t_imu = t_boot + offset
    acc_b, gyro_b = fg[:, :3] @ R_b_s.T, fg[:, 3:] @ R_b_s.T
    report.insert(0, f"{imu_path}: {t_imu.size} IMU samples; boot time + {offset:.6f} s = GPST (from global_pose)")
    report.append(_pose_frame_check(src, t_p, q_dev, t_imu, fg[:, 3:]))     # both in the device frame
    fixes = _fixes(src, s, offset, (t_p, r_p), report)
    track = checks.Track.from_llh_deg(fixes.t_gps_s, fixes.lat_deg, fixes.lon_deg, fixes.h_m)
    axes_text = f"\"{s['axes']['convention'].upper()}\""
    line, up = checks.check_gravity(imu_path, t_imu, acc_b, gyro_b, 1.0, axes_text, "[units] acc", R_b_s, track)
    report += [line, checks.check_yaw_rate(imu_path, t_imu, gyro_b, track, 1.0, axes_text, "[units] gyro", R_b_s,
                                           acc_b, "(the gyro's sign: not a setting of comma2k19)"),
               checks.check_forward(imu_path, t_imu, acc_b, track, axes_text, R_b_s, up)]
    # wheels
    wpath = src / "processed_log/CAN/wheel_speed/value"
    tw, w, _ = _finite_rows(wpath, _load(src, "processed_log/CAN/wheel_speed/t"),
                         _load(src, "processed_log/CAN/wheel_speed/value"), report, "wheel-speed")
    w = w / 3.6 if s["wheels"]["unit"] == "km/h" else w
    tw = tw + offset
    report.append(checks.check_wheel_speed(wpath, tw, w, track))
    # truth: the device frame (the IMU's, `_pose_frame_check`) -> b, by the same [axes] convention
    R_dev_b = R_b_s.T
    q_e_b = frames.quat_from_dcm(frames.dcm_from_quat(q_dev) @ R_dev_b)
    q_e_b /= np.linalg.norm(q_e_b, axis=1, keepdims=True)
    report.append(f"global_pose: {t_p.size} poses -> truth.csv (the IMU point, lever camera -> IMU unknown, 0 assumed)")
    r_fix = frames.llh_to_ecef(np.column_stack([np.radians(fixes.lat_deg), np.radians(fixes.lon_deg), fixes.h_m]))
    truth_offset = _reference_clock(src, s, fixes.t_gps_s, r_fix, (t_p, r_p, v_p), report)
    boot_offset = _boot_clock(wpath, s, (tw, w), fixes.t_gps_s, r_fix, report)
    return _assemble(src, s, (t_imu, gyro_b, acc_b), (tw, w), fixes, (t_p, r_p, v_p, q_e_b), report, offset,
                     truth_offset, boot_offset)


def _boot_clock(path: Path, s: dict, wheels, t_fix, r_fix, report: list[str]) -> float | None:
    """``[imu]`` and ``[wheels] time_offset_s`` (None: not written) from the wheel speeds'
    lag against the fixes (module docstring)."""
    tw, w = wheels
    fit = speed_lag.fit_speed_lag(tw, w.mean(axis=1), t_fix, r_fix)
    if fit.lag_s is None:
        report.append(f"{path}: boot clock against the u-blox fixes not measured ({fit.why}): "
                      "[imu] and [wheels] time_offset_s 0")
        return None
    lim = s["clock"]["max_offset_s"]
    if abs(fit.lag_s) > lim:
        raise ImportInputError(path, None, f"clock check: the wheel speeds match the u-blox fixes' speed "
                               f"{fit.lag_s:+.3f} s later, more than [clock] max_offset_s = {lim:g} s: a time base "
                               "(boot offset, UTC) is wrong")
    applied = s["clock"]["align_boot"]
    report.append(f"{path}: the wheel speeds (mean of four) match the u-blox fixes' position-differenced speed "
                  f"{fit.lag_s:+.3f} s later (formal sigma {fit.sigma_s:.3f} s; speed RMS {fit.rms_before_mps:.3f} -> "
                  f"{fit.rms_after_mps:.3f} m/s, scale {fit.scale:.4f}; {fit.n_pairs} pairs of fixes): "
                  + ("[imu] and [wheels] time_offset_s put the boot-stamped IMU and wheels on the fixes' clock"
                     if applied else "not applied ([clock] align_boot = false)"))
    return -fit.lag_s if applied else None


def _reference_clock(src: Path, s: dict, t_fix, r_fix, pose, report: list[str]) -> float | None:
    """``[truth] time_offset_s`` (None: not written) from the fixes against global_pose."""
    fit = reference_clock.fit_clock_offset(t_fix, r_fix, *pose)
    path = src / "global_pose/frame_gps_times"
    if fit.delta_s is None:
        report.append(f"{path}: clock against the u-blox fixes not measured ({fit.why}): [truth] time_offset_s 0")
        return None
    lim = s["reference"]["max_clock_offset_s"]
    if abs(fit.delta_s) > lim:
        raise ImportInputError(path, None, f"clock check: the u-blox fixes match global_pose {fit.delta_s:+.3f} s later "
                               f"(horizontal RMS {fit.rms_before_m:.2f} -> {fit.rms_after_m:.2f} m), more than "
                               f"[reference] max_clock_offset_s = {lim:g} s: a time base (leap seconds, boot offset) is wrong")
    applied = s["reference"]["align_clock"]
    report.append(f"{path}: the u-blox fixes match global_pose {fit.delta_s:+.3f} s later (horizontal RMS of fix minus "
                  f"reference {fit.rms_before_m:.2f} m at the stamps, {fit.rms_after_m:.2f} m shifted; {fit.n_fixes} fixes): "
                  + ("[truth] time_offset_s puts the reference on the fixes' clock" if applied
                     else "not applied ([reference] align_clock = false)"))
    return -fit.delta_s if applied else None


def _assemble(src, s, imu, wheels, fixes, truth, report, offset, truth_offset=None, boot_offset=None) -> ImportedDrive:
    from vehnav.io.importers.imu_csv import imu_table

    zero = [0.0, 0.0, 0.0]
    tables = {
        "drive": [("name", s["drive"]["name"], ""), ("description", f"comma2k19 segment {src.name}", "")],
        "sensors": [("imu", True, ""), ("wheels", True, "CAN wheel speeds fl fr rl rr"),
                    ("gnss_fix", True, "u-blox fixes (no RINEX: no base station for this day)")],
        "imu": imu_table(s, median_rate_hz(imu[0]), boot_offset),
        "wheels": [("rate_hz", median_rate_hz(wheels[0]), "median of the data (CAN, irregular)"),
                   ("sigma_mps", s["wheels"]["sigma_mps"], "assumed"),
                   ("rear_axle_lever_b_m", zero, "unknown: 0 assumed"),
                   ("mount_deg", [3.0, 0.0, 0.0], "assumed: the device is 2-4 deg nose down (alpha = +3 deg, eq (1)); "
                    "heading misalignment unknown"),
                   ("mount_sigma_deg", [2.0, 3.0, 3.0], "assumed")]
                  + ([("time_offset_s", round(float(boot_offset), 4), "measured: the boot clock onto the u-blox fixes' "
                       "(the wheel speeds' lag against them), added to wheels.csv's stamps on reading")]
                     if boot_offset is not None else []),
        "gnss": [("antenna_lever_b_m", zero, "unknown: 0 assumed (u-blox antenna position not published)")],
        "estimator": estimator_rows(fixes),
    }
    if truth_offset is not None:
        tables["truth"] = [("time_offset_s", round(truth_offset, 4),
                            "measured: global_pose's stamps onto the u-blox fixes' clock (evaluation only; 0 compares "
                            "on the publisher's stamps)")]
    assumptions = [
        f"IMU axes \"{s['axes']['convention']}\" (device forward, right, down) rotated into b = X right, Y forward, Z up",
        f"boot time + {offset:.6f} s = GPST (measured from global_pose); u-blox UTC + leap seconds = GPST",
        "IMU samples taken as averages over the interval ending at their stamp (a phone IMU's are filtered samples)",
        f"IMU noise: {s['imu']['source']}",
        f"u-blox fixes: no sigmas in the data, assumed {s['ublox']['sigma_h_m']:g} m horizontal and "
        f"{s['ublox']['sigma_u_m']:g} m vertical per axis; quality single (5); "
        + (f"east/north velocity from speed and bearing, sigma {s['ublox']['sigma_vel_mps']:g} m/s assumed, no vertical "
           "velocity in the file (taken as the mean over the 0.1 s ending at the stamp: the u-blox speed lags the "
           "fixes' position-differenced speed by ~55 ms on segment 40)" if s["ublox"]["velocity"] else
           "no velocity written ([ublox] velocity = false)"),
        "lever arms IMU -> antenna and IMU -> rear axle unknown: 0 assumed",
        "the IMU and the wheel speeds share the boot clock, whose offset against the u-blox fixes' GPS time is the "
        "wheel speeds' lag against the fixes' position-differenced speed ([imu] / [wheels] time_offset_s; a CAN "
        "latency would be part of it; seen in accelerations, so a steady drive leaves it 0)",
        "the device is mounted 2-4 deg nose down against the direction of travel (data README)",
        "truth.csv is comma.ai's fused pose (GNSS + IMU + camera), not an independent truth; camera = IMU point",
        "the solutions are on the u-blox fixes' clock: truth.csv (global_pose's stamps) is compared on it "
        "([truth] time_offset_s, measured from the fixes; a constant lever arm along the car is part of it)",
    ]
    return ImportedDrive("comma2k19", src, tables, assumptions, report, imu=imu, wheels=wheels, fixes=fixes,
                         truth=truth, schema=SCHEMA, settings=s)
