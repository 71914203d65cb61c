"""Single-point positioning (code only): approximate receiver positions and clocks.

Iterated weighted least squares on C1 (or P1) pseudoranges, unknowns ``r_e`` and the
receiver clock ``c dt_r`` [m]; model ``P = rho + c dt_r - c (dt_sv - TGD)`` with the
Sagnac-corrected ``rho`` of ``ephemeris.geometric_range_m``; no ionosphere or
troposphere model, so the result is good to a few metres to tens of metres: it is used to
linearise, to place the receiver for elevations, and to seed RTK — never as an answer.
Weights ``sin^2(el)``; satellites below ``mask_rad`` dropped after the first iteration.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from vehnav.frames import C_MPS, R_e_n, ecef_to_llh
from vehnav.gnss.ephemeris import Ephemerides, geometric_range_m, transmit_time_and_position

log = logging.getLogger(__name__)


def elevation_rad(r_sat_e, r_rx_e) -> np.ndarray:
    """Elevation of satellites seen from ``r_rx_e`` (rows broadcast), local ENU up axis."""
    r_rx_e = np.asarray(r_rx_e, dtype=float)
    llh = ecef_to_llh(r_rx_e)
    up_e = R_e_n(llh[..., 0], llh[..., 1])[..., :, 2]
    los = np.asarray(r_sat_e, dtype=float) - r_rx_e
    los = los / np.linalg.norm(los, axis=-1, keepdims=True)
    return np.arcsin(np.clip(np.sum(los * up_e, axis=-1), -1.0, 1.0))


@dataclass(frozen=True)
class SppFix:
    r_e: np.ndarray
    clock_m: float
    n_sats: int
    rms_m: float


def spp_epoch(eph: Ephemerides, sats, t_rx_gps_s, pseudorange_m, r0_e=None,
              mask_rad=np.radians(10.0), n_iter: int = 8) -> SppFix | None:
    """One epoch of SPP; ``None`` (logged) with fewer than 4 usable satellites."""
    sats = np.asarray(sats).astype(str)
    p = np.asarray(pseudorange_m, dtype=float)
    ok = np.isfinite(p) & eph.available(sats, t_rx_gps_s)
    sats, p = sats[ok], p[ok]
    if sats.size < 4:
        log.info("SPP at t_gps_s=%.3f: %d satellites with code and ephemeris (< 4)",
                 t_rx_gps_s, sats.size)
        return None
    x = np.zeros(4) if r0_e is None else np.r_[np.asarray(r0_e, float), 0.0]
    sol = transmit_time_and_position(eph, sats, t_rx_gps_s, x[:3], pseudorange_m=p)
    clk = sol.state.clock_for_signal_s("L1")
    use = np.ones(sats.size, dtype=bool)
    for it in range(n_iter):
        rho = np.linalg.norm(sol.r_sat_e_tx - x[:3], axis=1)
        res = p - (geometric_range_m(sol.r_sat_e_tx, x[:3]) + x[3] - C_MPS * clk)
        u = -(sol.r_sat_e_tx - x[:3]) / rho[:, None]
        H = np.c_[u, np.ones(sats.size)]
        if np.linalg.norm(x[:3]) > 1e6:
            el = elevation_rad(sol.r_sat_e_rx, x[:3])
            w = np.sin(np.maximum(el, 0.05)) ** 2
            if it >= 1:
                use = el >= mask_rad
        else:
            w = np.ones(sats.size)
        if use.sum() < 4:
            log.info("SPP at t_gps_s=%.3f: %d satellites above the mask (< 4)", t_rx_gps_s,
                     int(use.sum()))
            return None
        Hw = H[use] * w[use, None]
        dx = np.linalg.solve(H[use].T @ Hw, Hw.T @ res[use])
        x = x + dx
        if np.linalg.norm(dx) < 1e-4:
            break
    res = p - (geometric_range_m(sol.r_sat_e_tx, x[:3]) + x[3] - C_MPS * clk)
    return SppFix(r_e=x[:3].copy(), clock_m=float(x[3]), n_sats=int(use.sum()),
                  rms_m=float(np.sqrt(np.mean(res[use] ** 2))))
