"""Read and write the drive directory (README, "Bring your own data")::

    drive.toml        configuration (`vehnav.config`)
    imu.csv           t_gps_s, gyro_{x,y,z}_radps, acc_{x,y,z}_mps2
    wheels.csv        t_gps_s, fl_mps, fr_mps, rl_mps, rr_mps
    speed.csv         t_gps_s, speed_mps (one vehicle speed; its spec is [wheels])
    glyrs.csv         t_gps_s, gl1_mps2, gl2_mps2, yaw_rate_radps
    rover.obs base.obs nav.nav   RINEX (paths only; `vehnav.gnss` reads them)
    gnss_fix.csv      t_gps_s, lat_deg, lon_deg, h_m, sigma_e_m, sigma_n_m, sigma_u_m,
                      optional: quality (RTKLIB Q), n_sat, vel_{e,n,u}_mps with sigma_vel_{e,n,u}_mps
    truth.csv         t_gps_s, x_m, y_m, z_m, vx_mps, vy_mps, vz_mps, qw, qx, qy, qz, [extras]

File names can be changed in ``[files]``; which streams exist is ``[sensors]``. Every
problem is a `DriveFormatError` naming the file, the line and what was expected; `read_drive`
then checks the streams' plausibility against drive.toml (`vehnav.io.plausibility`).
`write_drive` then `read_drive` returns identical arrays.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np

from vehnav.config import DriveConfig, load_config, save_config
from vehnav.drive import Drive, GlyrsStream, GnssFixStream, ImuStream, Truth, WheelStream
from vehnav.io.csvtable import DriveFormatError, check_strictly_increasing, read_table, write_table
from vehnav.io.plausibility import check_drive

IMU_COLUMNS = ("t_gps_s", "gyro_x_radps", "gyro_y_radps", "gyro_z_radps", "acc_x_mps2", "acc_y_mps2", "acc_z_mps2")
WHEEL_COLUMNS = ("t_gps_s", "fl_mps", "fr_mps", "rl_mps", "rr_mps")
GLYRS_COLUMNS = ("t_gps_s", "gl1_mps2", "gl2_mps2", "yaw_rate_radps")
SPEED_COLUMNS = ("t_gps_s", "speed_mps")
GNSS_FIX_COLUMNS = ("t_gps_s", "lat_deg", "lon_deg", "h_m", "sigma_e_m", "sigma_n_m", "sigma_u_m")
GNSS_FIX_VEL_COLUMNS = ("vel_e_mps", "vel_n_mps", "vel_u_mps", "sigma_vel_e_mps", "sigma_vel_n_mps", "sigma_vel_u_mps")
GNSS_FIX_HVEL_COLUMNS = ("vel_e_mps", "vel_n_mps", "sigma_vel_e_mps", "sigma_vel_n_mps")   # no vertical velocity
GNSS_FIX_OPTIONAL = ("quality", "n_sat", *GNSS_FIX_VEL_COLUMNS)
TRUTH_COLUMNS = ("t_gps_s", "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps", "qw", "qx", "qy", "qz")
CONFIG_NAME = "drive.toml"


def _read(path: Path, columns, allow_extra=False) -> dict[str, np.ndarray]:
    tab = read_table(path, columns, allow_extra=allow_extra)
    check_strictly_increasing(path, tab["t_gps_s"])
    return tab


def read_imu(path) -> ImuStream:
    t = _read(Path(path), IMU_COLUMNS)
    return ImuStream(t["t_gps_s"], np.column_stack([t[c] for c in IMU_COLUMNS[1:4]]),
                     np.column_stack([t[c] for c in IMU_COLUMNS[4:7]]))


def read_wheels(path) -> WheelStream:
    t = _read(Path(path), WHEEL_COLUMNS)
    return WheelStream(t["t_gps_s"], np.column_stack([t[c] for c in WHEEL_COLUMNS[1:]]))


def read_speed(path) -> WheelStream:
    """speed.csv, one vehicle speed [m/s] (CAN or odometer; the average over the interval
    ending at the stamp), as a `WheelStream` whose four wheels read it."""
    t = _read(Path(path), SPEED_COLUMNS)
    return WheelStream(t["t_gps_s"], np.repeat(t["speed_mps"][:, None], 4, axis=1))


def read_glyrs(path) -> GlyrsStream:
    t = _read(Path(path), GLYRS_COLUMNS)
    return GlyrsStream(t["t_gps_s"], t["gl1_mps2"], t["gl2_mps2"], t["yaw_rate_radps"])


def read_gnss_fix(path) -> GnssFixStream:
    """gnss_fix.csv: the required columns in order, then any of `GNSS_FIX_OPTIONAL` (the
    velocity columns all or none); an old file with the required columns only is read as before."""
    path = Path(path)
    t = _read(path, GNSS_FIX_COLUMNS, allow_extra=True)
    cols = list(t)
    if cols[:len(GNSS_FIX_COLUMNS)] != list(GNSS_FIX_COLUMNS):
        raise DriveFormatError(path, 1, f"columns out of order: expected '{','.join(GNSS_FIX_COLUMNS)}' first")
    extra = [c for c in cols if c not in GNSS_FIX_COLUMNS and c not in GNSS_FIX_OPTIONAL]
    if extra:
        raise DriveFormatError(path, 1, f"unexpected column(s) {', '.join(extra)}; optional columns are "
                               f"{', '.join(GNSS_FIX_OPTIONAL)}")
    vel = [c for c in GNSS_FIX_VEL_COLUMNS if c in t]
    if vel and set(vel) != set(GNSS_FIX_VEL_COLUMNS) and set(vel) != set(GNSS_FIX_HVEL_COLUMNS):
        missing = [c for c in (GNSS_FIX_HVEL_COLUMNS if "vel_u_mps" not in vel and "sigma_vel_u_mps" not in vel
                               else GNSS_FIX_VEL_COLUMNS) if c not in t]
        raise DriveFormatError(path, 1, f"velocity columns come as all six, as the four horizontal ones "
                               f"({', '.join(GNSS_FIX_HVEL_COLUMNS)}) or none: missing {', '.join(missing)}")
    vcols = (GNSS_FIX_VEL_COLUMNS if len(vel) == 6 else GNSS_FIX_HVEL_COLUMNS) if vel else ()
    nv = len(vcols) // 2
    sigmas = ["sigma_e_m", "sigma_n_m", "sigma_u_m"] + list(vcols[nv:])
    for c in sigmas:
        bad = np.nonzero(~(t[c] > 0))[0]
        if bad.size:
            raise DriveFormatError(path, int(bad[0]) + 2, f"{c} must be > 0, got {float(t[c][bad[0]])!r}")
    bad = np.nonzero(np.abs(t["lat_deg"]) > 90)[0]
    if bad.size:
        raise DriveFormatError(path, int(bad[0]) + 2, f"lat_deg must be within [-90, 90], got {t['lat_deg'][bad[0]]!r}")
    for c, lo, hi in (("quality", 1, 6), ("n_sat", 0, 200)):
        if c in t:
            bad = np.nonzero((t[c] != np.round(t[c])) | (t[c] < lo) | (t[c] > hi))[0]
            if bad.size:
                raise DriveFormatError(path, int(bad[0]) + 2,
                                       f"{c} must be an integer within [{lo}, {hi}], got {float(t[c][bad[0]])!r}")
    return GnssFixStream(t["t_gps_s"], t["lat_deg"], t["lon_deg"], t["h_m"],
                         np.column_stack([t["sigma_e_m"], t["sigma_n_m"], t["sigma_u_m"]]),
                         t.get("quality"), t.get("n_sat"),
                         np.column_stack([t[c] for c in vcols[:nv]]) if vel else None,
                         np.column_stack([t[c] for c in vcols[nv:]]) if vel else None)


def write_gnss_fix(fix: GnssFixStream, path) -> None:
    """gnss_fix.csv with the required columns and whichever optional ones ``fix`` holds."""
    cols, arrs = list(GNSS_FIX_COLUMNS), [fix.t_gps_s, fix.lat_deg, fix.lon_deg, fix.h_m, *fix.sigma_enu_m.T]
    for name in ("quality", "n_sat"):
        if getattr(fix, name) is not None:
            cols.append(name)
            arrs.append(getattr(fix, name))
    if fix.vel_enu_mps is not None:
        cols += GNSS_FIX_HVEL_COLUMNS if fix.horizontal_velocity_only else GNSS_FIX_VEL_COLUMNS
        arrs += [*fix.vel_enu_mps.T, *fix.sigma_vel_enu_mps.T]
    write_table(path, cols, arrs)


def read_truth(path) -> Truth:
    path = Path(path)
    t = _read(path, TRUTH_COLUMNS, allow_extra=True)
    q = np.column_stack([t[c] for c in ("qw", "qx", "qy", "qz")])
    norm = np.linalg.norm(q, axis=1)
    bad = np.nonzero(np.abs(norm - 1.0) > 1e-6)[0]
    if bad.size:
        raise DriveFormatError(path, int(bad[0]) + 2, f"quaternion qw,qx,qy,qz has norm {norm[bad[0]]:.9f}, expected 1")
    extras = {k: v for k, v in t.items() if k not in TRUTH_COLUMNS}
    return Truth(t["t_gps_s"], np.column_stack([t["x_m"], t["y_m"], t["z_m"]]),
                 np.column_stack([t["vx_mps"], t["vy_mps"], t["vz_mps"]]), q, extras)


def read_drive(root: str | Path, *, with_truth: bool = True, imu_gaps: str = "refuse") -> Drive:
    """Read and validate a drive directory.

    A stream declared in ``[sensors]`` must exist; ``truth.csv`` is read when present and
    ``with_truth`` (estimators are given drives read with ``with_truth=False``); an IMU gap
    is an error unless ``imu_gaps="allow"`` (`vehnav.api.solve` then splits the drive).
    """
    root = Path(root)
    if not root.is_dir():
        raise DriveFormatError(root, None, "not a directory (expected a drive directory with drive.toml)")
    cfg = load_config(root / CONFIG_NAME)  # ConfigError names file, line and key
    s, f = cfg.sensors, cfg.files

    def need(name: str, fname: str) -> Path:
        p = root / fname
        if not p.is_file():
            raise DriveFormatError(p, None, f"missing: {CONFIG_NAME} declares [sensors] {name} = true "
                                   f"but the drive directory has no {fname}")
        return p

    kw: dict[str, object] = {}
    paths: dict[str, Path] = {}
    for name, fname, reader in (("imu", f.imu, read_imu), ("wheels", f.wheels, read_wheels),
                                ("glyrs", f.glyrs, read_glyrs), ("gnss_fix", f.gnss_fix, read_gnss_fix),
                                ("speed", f.speed, read_speed)):
        if getattr(s, name):
            paths[name] = need(name, fname)
            kw[name] = reader(paths[name])
    if s.gnss:
        kw["rover_obs"] = need("gnss", f.rover_obs)
        kw["base_obs"] = need("gnss", f.base_obs)
        kw["nav"] = need("gnss", f.nav)
    if with_truth and (root / f.truth).is_file():
        kw["truth"] = read_truth(root / f.truth)
    for name, dt in time_offsets(cfg).items():   # the streams' stamps onto GNSS (the fixes') time
        if dt != 0.0 and name in kw:
            kw[name] = dataclasses.replace(kw[name], t_gps_s=kw[name].t_gps_s + dt)
    drive = Drive(config=cfg, root=root, **kw)
    check_drive(drive, paths, imu_gaps)   # rates, IMU gaps and units, wheel speeds, outage windows (`vehnav.io.plausibility`)
    return drive


def time_offsets(cfg: DriveConfig) -> dict[str, float]:
    """drive.toml's time offsets [s] by stream, added to the file's stamps on reading
    (`read_drive`) and taken off on writing (`write_drive`, so the files keep the logged
    stamps): ``[imu]`` for imu.csv, ``[wheels]`` for wheels.csv and speed.csv, ``[truth]``
    for truth.csv (evaluation only). A missing table is 0."""
    def dt(spec) -> float:
        return spec.time_offset_s if spec is not None else 0.0

    return {"imu": dt(cfg.imu), "wheels": dt(cfg.wheels), "speed": dt(cfg.wheels), "truth": dt(cfg.truth)}


def write_drive(drive: Drive, root: str | Path) -> Path:
    """Write a `Drive` as a drive directory (creating it); RINEX files are copied in when
    they live elsewhere. Returns the directory."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    cfg: DriveConfig = drive.config
    f = cfg.files
    dt = time_offsets(cfg)               # undone: the files keep the logged stamps
    save_config(cfg, root / CONFIG_NAME)
    if drive.imu is not None:
        i = drive.imu
        write_table(root / f.imu, IMU_COLUMNS, [i.t_gps_s - dt["imu"], *i.gyro_radps.T, *i.acc_mps2.T])
    if drive.wheels is not None:
        w = drive.wheels
        write_table(root / f.wheels, WHEEL_COLUMNS, [w.t_gps_s - dt["wheels"], *w.speed_mps.T])
    if drive.speed is not None:
        write_table(root / f.speed, SPEED_COLUMNS, [drive.speed.t_gps_s - dt["speed"], drive.speed.speed_mps[:, 2]])
    if drive.glyrs is not None:
        g = drive.glyrs
        write_table(root / f.glyrs, GLYRS_COLUMNS, [g.t_gps_s, g.gl1_mps2, g.gl2_mps2, g.yaw_rate_radps])
    if drive.gnss_fix is not None:
        write_gnss_fix(drive.gnss_fix, root / f.gnss_fix)
    if drive.truth is not None:
        t = drive.truth
        extra = sorted(t.extras)
        write_table(root / f.truth, TRUTH_COLUMNS + tuple(extra),
                    [t.t_gps_s - dt["truth"], *t.r_e.T, *t.v_e.T, *t.q_e_b.T, *(t.extras[k] for k in extra)])
    for attr, fname in (("rover_obs", f.rover_obs), ("base_obs", f.base_obs), ("nav", f.nav)):
        src = getattr(drive, attr)
        if src is not None and Path(src).resolve() != (root / fname).resolve():
            shutil.copyfile(src, root / fname)
    return root
