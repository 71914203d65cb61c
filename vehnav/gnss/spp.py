"""Single-point positioning (code only): approximate receiver positions and clocks.

Iterated weighted least squares on C1 (or P1) pseudoranges, unknowns ``r_e`` and the
receiver clock ``c dt_r`` [m]; model ``P = rho + c dt_r - c (dt_sv - TGD)`` with the
Sagnac-corrected ``rho`` of ``ephemeris.geometric_range_m``; no ionosphere or
troposphere model, so the result is good to a few metres to tens of metres: it is used to
linearise, to place the receiver for elevations, and to seed RTK — never as an answer.
Weights ``sin^2(el)``; satellites below ``mask_rad`` dropped after the first iteration.

``spp_epoch`` solves one epoch; ``SppBatch`` runs the same iteration on many epochs at
once (numpy over epochs and satellites: a whole 30-min 1 Hz file in ~0.1 s instead of
~5 s epoch by epoch, where per-call overhead dominated). Satellites are placed from the
pseudorange (``t_tx = t_rx - P/c - dt_sv``), which does not depend on the receiver
position, so one ``transmit_time_and_position`` call serves every iteration of every
epoch. Hand-written because it is a few lines of Gauss-Newton whose exact steps (mask,
weights, stopping rule) must match ``spp_epoch``; no library offers that.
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


@dataclass(frozen=True)
class SppEpochs:
    """``spp_epoch`` results of many epochs (rows); NaN / 0 where ``ok`` is False."""

    r_e: np.ndarray          # (n, 3)
    clock_m: np.ndarray      # (n,)
    n_sats: np.ndarray       # (n,) satellites used in the last iteration
    rms_m: np.ndarray        # (n,)
    ok: np.ndarray           # (n,) bool
    why: list                # (n,) None or the reason an epoch failed (spp_epoch's log text)


class SppBatch:
    """SPP of many epochs of one receiver, each exactly ``spp_epoch``'s iteration.

    ``sats`` (s,), ``t_rx_gps_s`` (n,), ``pseudorange_m`` (n, s) with NaN where absent.
    The satellite states of every (epoch, satellite) with code and ephemeris are computed
    once here; ``solve(rows, r0_e)`` then iterates the chosen epochs together, each from
    its own start (a NaN row: the cold start at the Earth's centre, ``r0_e=None``).
    Epochs are padded to the ``s`` columns; absent satellites carry zero weight and are
    never "used", so each epoch's normal equations are its own (up to the summation order
    of the padded products: results equal ``spp_epoch``'s to rounding).
    """

    def __init__(self, eph: Ephemerides, sats, t_rx_gps_s, pseudorange_m,
                 mask_rad=np.radians(10.0), n_iter: int = 8):
        self.sats = np.asarray(sats).astype(str)
        self.t_rx_gps_s = np.asarray(t_rx_gps_s, dtype=float)
        p = np.array(pseudorange_m, dtype=float, ndmin=2)
        n, s = p.shape
        self.mask_rad, self.n_iter = mask_rad, n_iter
        sat = np.broadcast_to(self.sats, (n, s))
        t = np.broadcast_to(self.t_rx_gps_s[:, None], (n, s))
        valid = np.isfinite(p)
        valid[valid] = eph.available(sat[valid], t[valid])
        self.valid = valid
        # absent entries: a finite dummy satellite (zero weight, never used), so that no
        # NaN enters the padded sums
        self.r_tx = np.broadcast_to(np.array([2.6e7, 0.0, 0.0]), (n, s, 3)).copy()
        self.r_rx = self.r_tx.copy()
        self.clk_s = np.zeros((n, s))
        self.p_m = np.where(valid, p, 0.0)
        if valid.any():
            sol = transmit_time_and_position(eph, sat[valid], t[valid], np.zeros(3),
                                             pseudorange_m=p[valid])
            self.r_tx[valid], self.r_rx[valid] = sol.r_sat_e_tx, sol.r_sat_e_rx
            self.clk_s[valid] = sol.state.clock_for_signal_s("L1")

    def solve(self, rows, r0_e) -> SppEpochs:
        """Gauss-Newton of ``spp_epoch`` on epochs ``rows`` from starts ``r0_e`` (k, 3)."""
        rows = np.asarray(rows, dtype=np.int64)
        k = rows.size
        r0 = np.broadcast_to(np.asarray(r0_e, dtype=float), (k, 3))
        valid, rs, rr = self.valid[rows], self.r_tx[rows], self.r_rx[rows]
        p, clk = self.p_m[rows], self.clk_s[rows]
        t = self.t_rx_gps_s[rows]
        x = np.zeros((k, 4))
        x[:, :3] = np.where(np.isfinite(r0), r0, 0.0)
        why: list = [None] * k
        n_valid = valid.sum(axis=1)
        ok = n_valid >= 4
        for i in np.flatnonzero(~ok):
            why[i] = (f"SPP at t_gps_s={t[i]:.3f}: {n_valid[i]} satellites with code and "
                      "ephemeris (< 4)")
        use = valid.copy()
        active = ok.copy()
        for it in range(self.n_iter):
            a = np.flatnonzero(active)
            if a.size == 0:
                break
            xa = x[a]
            d = rs[a] - xa[:, None, :3]
            rho = np.linalg.norm(d, axis=2)
            res = p[a] - (geometric_range_m(rs[a], xa[:, None, :3]) + xa[:, 3:4] - C_MPS * clk[a])
            H = np.concatenate([-d / rho[..., None], np.ones(rho.shape + (1,))], axis=2)
            w = np.ones(rho.shape)
            far = np.linalg.norm(xa[:, :3], axis=1) > 1e6
            if far.any():
                el = elevation_rad(rr[a[far]], xa[far, None, :3])
                w[far] = np.sin(np.maximum(el, 0.05)) ** 2
                if it >= 1:
                    use[a[far]] = (el >= self.mask_rad) & valid[a[far]]
            n_use = use[a].sum(axis=1)
            short = n_use < 4
            for i, n_u in zip(a[short], n_use[short]):
                why[i] = f"SPP at t_gps_s={t[i]:.3f}: {n_u} satellites above the mask (< 4)"
            ok[a[short]] = active[a[short]] = False
            a, H, w, res = a[~short], H[~short], w[~short], res[~short]
            Hw = H * (w * use[a])[..., None]
            N = np.matmul(H.transpose(0, 2, 1), Hw)
            b = np.matmul(Hw.transpose(0, 2, 1), res[..., None])
            dx = np.linalg.solve(N, b)[..., 0]
            x[a] += dx
            active[a[np.linalg.norm(dx, axis=1) < 1e-4]] = False
        res = p - (geometric_range_m(rs, x[:, None, :3]) + x[:, 3:4] - C_MPS * clk)
        n_use = use.sum(axis=1)
        rms = np.sqrt(np.sum(np.where(use, res, 0.0) ** 2, axis=1) / np.maximum(n_use, 1))
        nan = np.where(ok, 1.0, np.nan)
        return SppEpochs(r_e=x[:, :3] * nan[:, None], clock_m=x[:, 3] * nan,
                         n_sats=np.where(ok, n_use, 0), rms_m=rms * nan, ok=ok, why=why)


def spp_epochs(eph: Ephemerides, sats, t_rx_gps_s, pseudorange_m, r0_e=None,
               mask_rad=np.radians(10.0), n_iter: int = 8) -> SppEpochs:
    """``spp_epoch`` on every row of ``pseudorange_m`` (n, s), all at once; ``r0_e``: None,
    (3,) or (n, 3) starts. Failed epochs are logged as ``spp_epoch`` logs them."""
    batch = SppBatch(eph, sats, t_rx_gps_s, pseudorange_m, mask_rad, n_iter)
    n = batch.t_rx_gps_s.size
    out = batch.solve(np.arange(n), np.full(3, np.nan) if r0_e is None else r0_e)
    for msg in out.why:
        if msg is not None:
            log.info("%s", msg)
    return out
