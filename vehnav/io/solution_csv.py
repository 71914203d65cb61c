"""Solution CSV and GeoJSON track writers (and the CSV reader, for `vehnav evaluate`).

Solution CSV columns, in this order (absent groups are left out):

=====================  ==============================================================
t_gps_s                GPS seconds
x_m, y_m, z_m          ECEF position of the IMU point
lat_deg, lon_deg, h_m  the same, geodetic (WGS84)
ve_mps, vn_mps, vu_mps velocity in local ENU
roll_deg, pitch_deg, azimuth_deg   attitude of b relative to ENU (package conventions)
sigma_e_m .. sigma_u_m             1-sigma position, ENU
sigma_ve_mps .. sigma_vu_mps       1-sigma velocity, ENU
sigma_roll_deg .. sigma_azimuth_deg  1-sigma attitude
<calibration>, sigma_<calibration>   e.g. wss_scale, bv_alpha_deg, gl1_bias_mps2
<status>                           e.g. fix (0 none, 1 float, 2 fixed), ratio, n_sat
=====================  ==============================================================

Angles are degrees in the file (columns ending ``_deg`` / ``_degps``), radians inside.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vehnav import frames
from vehnav.io.csvtable import DriveFormatError, read_table, write_table
from vehnav.solution import Solution

_POS = ("x_m", "y_m", "z_m")
_LLH = ("lat_deg", "lon_deg", "h_m")
_VEL = ("ve_mps", "vn_mps", "vu_mps")
_ATT = ("roll_deg", "pitch_deg", "azimuth_deg")
_SPOS = ("sigma_e_m", "sigma_n_m", "sigma_u_m")
_SVEL = ("sigma_ve_mps", "sigma_vn_mps", "sigma_vu_mps")
_SATT = ("sigma_roll_deg", "sigma_pitch_deg", "sigma_azimuth_deg")


def _file_name(si_name: str) -> tuple[str, float]:
    """SI key -> (CSV column, factor SI -> file)."""
    if si_name.endswith("_radps"):
        return si_name[: -len("_radps")] + "_degps", 180.0 / np.pi
    if si_name.endswith("_rad"):
        return si_name[: -len("_rad")] + "_deg", 180.0 / np.pi
    return si_name, 1.0


def _si_name(col: str) -> tuple[str, float]:
    if col.endswith("_degps"):
        return col[: -len("_degps")] + "_radps", np.pi / 180.0
    if col.endswith("_deg"):
        return col[: -len("_deg")] + "_rad", np.pi / 180.0
    return col, 1.0


def write_solution_csv(sol: Solution, path: str | Path) -> Path:
    """Write a `Solution` with the documented columns; returns the path."""
    path = Path(path)
    llh = sol.llh
    cols: list[str] = ["t_gps_s", *_POS, *_LLH, *_VEL]
    arrs: list[np.ndarray] = [sol.t_gps_s, *sol.r_e.T, np.degrees(llh[:, 0]), np.degrees(llh[:, 1]), llh[:, 2],
                              *sol.v_enu().T]
    rpa = sol.rpa()
    if rpa is not None:
        cols += _ATT
        arrs += list(np.degrees(rpa).T)
    for names, a, factor in ((_SPOS, sol.sigma_pos_enu_m, 1.0), (_SVEL, sol.sigma_vel_enu_mps, 1.0),
                             (_SATT, sol.sigma_rpa_rad, 180.0 / np.pi)):
        if a is not None:
            cols += names
            arrs += list(a.T * factor)
    for k in sorted(sol.calibration):
        name, f = _file_name(k)
        cols.append(name)
        arrs.append(sol.calibration[k] * f)
        if k in sol.calibration_sigma:
            cols.append("sigma_" + name)
            arrs.append(sol.calibration_sigma[k] * f)
    for k in sorted(sol.status):
        cols.append(k)
        arrs.append(np.asarray(sol.status[k], dtype=float))
    write_table(path, cols, arrs)
    return path


def read_solution_csv(path: str | Path, label: str = "") -> Solution:
    """Read a solution CSV written by `write_solution_csv` (position from x_m, y_m, z_m)."""
    path = Path(path)
    tab = read_table(path, ("t_gps_s", *_POS, *_LLH, *_VEL), allow_extra=True)
    r_e = np.column_stack([tab[c] for c in _POS])
    llh = frames.ecef_to_llh(r_e)
    Ren = frames.R_e_n(llh[:, 0], llh[:, 1])
    v_e = np.einsum("nij,nj->ni", Ren, np.column_stack([tab[c] for c in _VEL]))
    q = None
    if all(c in tab for c in _ATT):
        rpa = np.radians(np.column_stack([tab[c] for c in _ATT]))
        q = frames.quat_from_dcm(Ren @ frames.R_n_b_from_rpa(rpa[:, 0], rpa[:, 1], rpa[:, 2]))
    def group(names, factor=1.0):
        return np.column_stack([tab[c] for c in names]) * factor if all(c in tab for c in names) else None
    known = {"t_gps_s", *_POS, *_LLH, *_VEL, *_ATT, *_SPOS, *_SVEL, *_SATT}
    rest = [c for c in tab if c not in known]
    cal, cal_sig, status = {}, {}, {}
    for c in rest:
        if c.startswith("sigma_"):
            continue
        si, f = _si_name(c)
        if "sigma_" + c in tab:
            cal[si] = tab[c] * f
            cal_sig[si] = tab["sigma_" + c] * f
        else:
            status[c] = tab[c]
    orphans = [c for c in rest if c.startswith("sigma_") and c[len("sigma_"):] not in tab]
    if orphans:
        raise DriveFormatError(path, 1, f"column(s) {', '.join(orphans)} have no matching value column")
    return Solution(tab["t_gps_s"], r_e, v_e, q, group(_SPOS), group(_SVEL), group(_SATT, np.pi / 180.0),
                    cal, cal_sig, status, label=label)


def write_geojson_track(path: str | Path, tracks: dict[str, np.ndarray], properties: dict | None = None,
                        max_points: int = 20000) -> Path:
    """Write ECEF tracks as a GeoJSON FeatureCollection of LineStrings (lon, lat, h), one
    feature per named track (e.g. the solution and the outage windows), so a track opens
    in any map tool. Tracks longer than ``max_points`` are decimated evenly (endpoints kept)."""
    path = Path(path)
    feats = []
    for name, r_e in tracks.items():
        r_e = np.asarray(r_e, dtype=float)
        if r_e.ndim != 2 or r_e.shape[1] != 3 or r_e.shape[0] < 2:
            raise ValueError(f"track {name!r}: expected (n >= 2, 3) ECEF positions, got {r_e.shape}")
        idx = np.unique(np.linspace(0, len(r_e) - 1, min(len(r_e), max_points)).round().astype(int))
        llh = frames.ecef_to_llh(r_e[idx])
        coords = np.column_stack([np.degrees(llh[:, 1]), np.degrees(llh[:, 0]), llh[:, 2]])
        feats.append({"type": "Feature",
                      "properties": {"name": name, "n_points": int(len(r_e)), **(properties or {})},
                      "geometry": {"type": "LineString", "coordinates": np.round(coords, 9).tolist()}})
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}), encoding="utf-8")
    return path
