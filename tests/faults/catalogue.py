"""The faults of the fault table: each a function that corrupts a copy of the fault drive
(`tests.faults.harness`) in one way, as a user's data or typing could."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np

from tests.faults.harness import edit_csv, edit_toml, set_toml_vector, toml_vector

C_MPS = 299_792_458.0
F_L1_HZ, F_L2_HZ = 1575.42e6, 1227.60e6


def t0_of(root: Path) -> float:
    """The drive's first IMU stamp [GPS s]."""
    with open(root / "imu.csv") as f:
        f.readline()
        return float(f.readline().split(",")[0])


# --- drive.toml --------------------------------------------------------------------------------------
def base_km(root: Path) -> None:
    """[gnss] base_ecef_m 2 km off (east-west), still on the Earth's surface."""
    b = toml_vector(root / "drive.toml", "base_ecef_m")
    lon = math.atan2(b[1], b[0])
    east = np.array([-math.sin(lon), math.cos(lon), 0.0])
    set_toml_vector(root / "drive.toml", "base_ecef_m", b + 2000.0 * east)


def lever_100m(root: Path) -> None:
    """[gnss] antenna_lever_b_m of 100 m (cm written as m)."""
    set_toml_vector(root / "drive.toml", "antenna_lever_b_m", [0.0, 100.0, 0.25])


def lever_2m(root: Path) -> None:
    """[gnss] antenna_lever_b_m 2 m off forward (a plausible length, the wrong value)."""
    v = toml_vector(root / "drive.toml", "antenna_lever_b_m")
    set_toml_vector(root / "drive.toml", "antenna_lever_b_m", v + [0.0, 2.0, 0.0])


def negative_sigma(root: Path) -> None:
    edit_toml(root / "drive.toml", r"^phase_sigma_m = .*$", "phase_sigma_m = -0.003")


def zero_gyro_arw(root: Path) -> None:
    edit_toml(root / "drive.toml", r"^gyro_arw_deg_per_sqrt_h = .*$", "gyro_arw_deg_per_sqrt_h = 0.0")


def zero_phase_sigma(root: Path) -> None:
    edit_toml(root / "drive.toml", r"^phase_sigma_m = .*$", "phase_sigma_m = 0.0")


def imu_rate_wrong(root: Path) -> None:
    """[imu] rate_hz = 200 for 100-Hz data."""
    edit_toml(root / "drive.toml", r"^rate_hz = 100\.0$", "rate_hz = 200.0")


# --- the CSV streams ---------------------------------------------------------------------------------------
def imu_gap_2s(root: Path) -> None:
    """2 s of imu.csv missing while driving (60-62 s into the drive)."""
    t0 = t0_of(root)

    def cut(tab):
        keep = ~((tab["t_gps_s"] > t0 + 60.0) & (tab["t_gps_s"] <= t0 + 62.0))
        return {k: v[keep] for k, v in tab.items()}
    edit_csv(root / "imu.csv", cut)


def gyro_degps(root: Path) -> None:
    def f(tab):
        for a in "xyz":
            tab[f"gyro_{a}_radps"] = np.degrees(tab[f"gyro_{a}_radps"])
    edit_csv(root / "imu.csv", f)


def acc_in_g(root: Path) -> None:
    def f(tab):
        for a in "xyz":
            tab[f"acc_{a}_mps2"] = tab[f"acc_{a}_mps2"] / 9.80665
    edit_csv(root / "imu.csv", f)


def gyro_x_sign(root: Path) -> None:
    """The gyro's Z axis with the wrong sign (a left-handed or upside-down mounting)."""
    def f(tab):
        tab["gyro_z_radps"] = -tab["gyro_z_radps"]
    edit_csv(root / "imu.csv", f)


def csv_in_utc(root: Path) -> None:
    """imu.csv, wheels.csv and glyrs.csv stamped in UTC (GPS - 18 s), the RINEX in GPS time."""
    for name in ("imu.csv", "wheels.csv", "glyrs.csv"):
        def f(tab):
            tab["t_gps_s"] = tab["t_gps_s"] - 18.0
        edit_csv(root / name, f)


def imu_offset_2s(root: Path) -> None:
    """imu.csv, wheels.csv and glyrs.csv 2 s late against the RINEX (a logger's latency)."""
    for name in ("imu.csv", "wheels.csv", "glyrs.csv"):
        def f(tab):
            tab["t_gps_s"] = tab["t_gps_s"] + 2.0
        edit_csv(root / name, f)


def imu_duplicated_rows(root: Path) -> None:
    """Every 50th imu.csv row written twice (a logger's retransmission)."""
    def f(tab):
        idx = np.sort(np.r_[np.arange(tab["t_gps_s"].size), np.arange(0, tab["t_gps_s"].size, 50)])
        return {k: v[idx] for k, v in tab.items()}
    edit_csv(root / "imu.csv", f)


def stuck_rear_wheel(root: Path) -> None:
    """rl_mps reads 0 for the whole drive (a dead wheel-speed sensor)."""
    def f(tab):
        tab["rl_mps"] = 0.0 * tab["rl_mps"]
    edit_csv(root / "wheels.csv", f)


def wheels_all_zero(root: Path) -> None:
    def f(tab):
        for c in ("fl_mps", "fr_mps", "rl_mps", "rr_mps"):
            tab[c] = 0.0 * tab[c]
    edit_csv(root / "wheels.csv", f)


def wheels_kmh(root: Path) -> None:
    """wheels.csv in km/h (x 3.6), below the 100-m/s range check on this drive."""
    def f(tab):
        for c in ("fl_mps", "fr_mps", "rl_mps", "rr_mps"):
            tab[c] = 3.6 * tab[c]
    edit_csv(root / "wheels.csv", f)


def wheel_spike(root: Path) -> None:
    """One rl_mps sample reads 40 m/s while cruising at 12 (65 s into the drive)."""
    t0 = t0_of(root)

    def f(tab):
        k = int(np.searchsorted(tab["t_gps_s"], t0 + 65.0))
        tab["rl_mps"][k] = 40.0
    edit_csv(root / "wheels.csv", f)


# --- the RINEX --------------------------------------------------------------------------------------
def _edit_obs(path: Path, fn) -> None:
    from vehnav.io.rinex import read_obs
    from vehnav.io.rinex_write import write_obs

    obs = read_obs(path)
    grids = {k: np.array(v, float) for k, v in obs.obs.items()}
    t = np.array(obs.t_gps_s, float)
    lli1, lli2 = np.array(obs.lli1), np.array(obs.lli2)
    out = fn(t, list(obs.sats), grids, lli1, lli2)
    if out is not None:
        t, grids, lli1, lli2 = out
    write_obs(path, t, list(obs.sats), grids, lli1, lli2, obs.approx_r_e, obs.marker,
              obs.interval_s or float(np.median(np.diff(t))))


def swap_rinex(root: Path) -> None:
    """rover.obs and base.obs exchanged."""
    tmp = root / "swap.tmp"
    shutil.move(root / "rover.obs", tmp)
    shutil.move(root / "base.obs", root / "rover.obs")
    shutil.move(tmp, root / "base.obs")


def _visible(grids, k):
    return np.flatnonzero(np.isfinite(grids["l1_cyc"][k]) & np.isfinite(grids["c1_m"][k]))


def cycle_slips(root: Path) -> None:
    """Unflagged cycle slips on four satellites at once (L1 +7, L2 +5 cycles, and L1 -3 / L2 -2 on
    two of them), 70 s into the drive."""
    t0 = t0_of(root)

    def f(t, sats, g, l1, l2):
        k = int(np.searchsorted(t, t0 + 70.0))
        js = _visible(g, k)[:4]
        for i, j in enumerate(js):
            d1, d2 = (7, 5) if i % 2 == 0 else (-3, -2)
            g["l1_cyc"][k:, j] += d1
            g["l2_cyc"][k:, j] += d2
    _edit_obs(root / "rover.obs", f)


def code_blunder_100m(root: Path) -> None:
    """A 100-m pseudorange blunder (C1, P1, P2) on one satellite for 3 epochs, 50 s into the drive."""
    t0 = t0_of(root)

    def f(t, sats, g, l1, l2):
        k = int(np.searchsorted(t, t0 + 50.0))
        j = _visible(g, k)[2]
        for q in ("c1_m", "p1_m", "p2_m"):
            g[q][k:k + 3, j] += 100.0
    _edit_obs(root / "rover.obs", f)


def code_blunders_launch(root: Path) -> None:
    """100-m pseudorange blunders (C1, P1, P2) on three satellites in turn, 5 epochs each, while
    the car launches (24, 30 and 36 s into the drive)."""
    t0 = t0_of(root)

    def f(t, sats, g, l1, l2):
        for t_rel, which in ((24.0, 1), (30.0, 3), (36.0, 2)):
            k = int(np.searchsorted(t, t0 + t_rel))
            j = _visible(g, k)[which]
            for q in ("c1_m", "p1_m", "p2_m"):
                g[q][k:k + 5, j] += 100.0
    _edit_obs(root / "rover.obs", f)


def rover_clock_jump(root: Path) -> None:
    """The rover receiver's clock jumps by +1 ms, 55 s into the drive, its epochs still stamped on
    whole seconds of that clock (a clock-steering receiver's reset): from then on every
    observation is that of 1 ms earlier (``rho(T - 1 ms) = rho(T) + lambda D 1 ms``) plus the
    clock: every pseudorange +299.79 km, every carrier phase the same range in cycles."""
    t0 = t0_of(root)

    def f(t, sats, g, l1, l2):
        k = int(np.searchsorted(t, t0 + 55.0))
        dt = 1e-3
        for q, dq, lam in (("c1_m", "d1_hz", C_MPS / F_L1_HZ), ("p1_m", "d1_hz", C_MPS / F_L1_HZ),
                           ("p2_m", "d2_hz", C_MPS / F_L2_HZ)):
            g[q][k:] += C_MPS * dt + lam * g[dq][k:] * dt
        g["l1_cyc"][k:] += (C_MPS * dt) * F_L1_HZ / C_MPS + g["d1_hz"][k:] * dt
        g["l2_cyc"][k:] += (C_MPS * dt) * F_L2_HZ / C_MPS + g["d2_hz"][k:] * dt
    _edit_obs(root / "rover.obs", f)


def gnss_gap_2s(root: Path) -> None:
    """2 rover epochs missing while driving (40-41 s into the drive)."""
    t0 = t0_of(root)

    def f(t, sats, g, l1, l2):
        keep = ~((t >= t0 + 39.5) & (t < t0 + 41.5))
        return t[keep], {k: v[keep] for k, v in g.items()}, l1[keep], l2[keep]
    _edit_obs(root / "rover.obs", f)


FAULTS = {f.__name__: f for f in (
    base_km, swap_rinex, imu_gap_2s, gyro_degps, acc_in_g, csv_in_utc, imu_offset_2s, stuck_rear_wheel,
    wheels_all_zero, wheels_kmh, lever_100m, lever_2m, negative_sigma, imu_rate_wrong, cycle_slips,
    code_blunder_100m, code_blunders_launch, rover_clock_jump, gnss_gap_2s, wheel_spike, imu_duplicated_rows, zero_gyro_arw,
    zero_phase_sigma, gyro_x_sign)}
