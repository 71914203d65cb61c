"""The agreed ``gnss_fix.csv`` columns and the fixes container the importers fill.

Required (every file): ``t_gps_s, lat_deg, lon_deg, h_m, sigma_e_m, sigma_n_m, sigma_u_m``
(the antenna's position, WGS84 ellipsoidal height, 1-sigma per ENU axis). Optional:
``quality`` (RTKLIB Q: 1 fixed, 2 float, 3 sbas, 4 dgps, 5 single, 6 ppp), ``n_sat``, and
the velocity block ``vel_e_mps, vel_n_mps, vel_u_mps, sigma_vel_e_mps, sigma_vel_n_mps,
sigma_vel_u_mps`` (all six, or the four east/north ones when the source has no vertical
velocity, or none). The reader is `vehnav.io.drive_dir.read_gnss_fix`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vehnav.io.csvtable import write_table
from vehnav.io.drive_dir import GNSS_FIX_COLUMNS, GNSS_FIX_HVEL_COLUMNS, GNSS_FIX_VEL_COLUMNS

REQUIRED = GNSS_FIX_COLUMNS          # the reader's names (`vehnav.io.drive_dir`), written once there
QUALITY = ("quality",)
N_SAT = ("n_sat",)
VELOCITY = GNSS_FIX_VEL_COLUMNS
HVELOCITY = GNSS_FIX_HVEL_COLUMNS    # (n, 2) velocity: no vertical
QUALITY_NAMES = {1: "fixed", 2: "float", 3: "sbas", 4: "dgps", 5: "single", 6: "ppp"}


@dataclass(frozen=True, eq=False)
class Fixes:
    """GNSS fixes of the antenna: times [GPS s], geodetic position, ENU sigmas (n, 3) [m],
    optional quality (int), satellite count, ENU velocity and its sigmas (n, 3) [m/s] (or
    (n, 2): east and north only)."""

    t_gps_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    h_m: np.ndarray
    sigma_enu_m: np.ndarray
    quality: np.ndarray | None = None
    n_sat: np.ndarray | None = None
    vel_enu_mps: np.ndarray | None = None
    sigma_vel_enu_mps: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t_gps_s.size)

    def quality_counts(self) -> dict[str, int]:
        """Number of fixes per quality name (empty without a quality column)."""
        if self.quality is None:
            return {}
        return {QUALITY_NAMES.get(int(q), f"Q{int(q)}"): int(np.count_nonzero(self.quality == q))
                for q in sorted(set(self.quality.tolist()))}

    def columns(self) -> tuple[tuple[str, ...], list[np.ndarray]]:
        """The gnss_fix.csv header and column arrays of these fixes."""
        names = list(REQUIRED)
        cols = [self.t_gps_s, self.lat_deg, self.lon_deg, self.h_m, *self.sigma_enu_m.T]
        if self.quality is not None:
            names += QUALITY
            cols.append(np.asarray(self.quality, dtype=float))
        if self.n_sat is not None:
            names += N_SAT
            cols.append(np.asarray(self.n_sat, dtype=float))
        if self.vel_enu_mps is not None:
            names += HVELOCITY if self.vel_enu_mps.shape[1] == 2 else VELOCITY
            cols += [*self.vel_enu_mps.T, *self.sigma_vel_enu_mps.T]
        return tuple(names), cols


def write_fixes(path: str | Path, fixes: Fixes) -> None:
    """Write ``gnss_fix.csv`` (exact floats; `vehnav.io.csvtable.write_table`)."""
    names, cols = fixes.columns()
    write_table(path, names, cols)


RTK_FIXED_SHARE = 0.9        # a drive whose fixes are >= 90 % RTK-fixed gets one node per fix
MAX_NODE_RATE_HZ = 10.0


def estimator_rows(fixes: Fixes) -> list:
    """drive.toml ``[estimator] node_rate_hz`` for a drive with these fixes: the fix rate
    (at most `MAX_NODE_RATE_HZ`) when they are mostly RTK-fixed -- centimetre errors close
    to white, so every fix adds information -- else 1 Hz: float and single-point errors are
    correlated over tens of seconds, more of them per second add confidence, not information
    (measured on the RAV4 segment: at 5 Hz its sigmas are 2x too small, `docs/importers.md`)."""
    dt = np.diff(fixes.t_gps_s)
    rate_hz = float(f"{1.0 / np.median(dt):.3g}") if dt.size else 1.0
    fixed = float(np.mean(fixes.quality == 1)) if fixes.quality is not None and len(fixes) else 0.0
    if fixed >= RTK_FIXED_SHARE and rate_hz > 1.0:
        r = min(rate_hz, MAX_NODE_RATE_HZ)
        return [("node_rate_hz", r, f"one graph node / filter update per fix: {100 * fixed:.0f} % of the fixes are "
                 f"RTK-fixed at {rate_hz:g} Hz (1 Hz would use one fix in {rate_hz:g})")]
    why = (f"{100 * fixed:.0f} % RTK-fixed" if fixes.quality is not None else "fix quality unknown")
    return [("node_rate_hz", 1.0, f"one fix per second of the {rate_hz:g}-Hz fixes ({why}: errors correlated over "
             "seconds, more fixes per second would make the sigmas too small)")]

