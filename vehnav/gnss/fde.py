"""Fault detection and exclusion (FDE) of DD code blunders, in the drive estimators' GNSS
preparation (`vehnav.gnss.frontend.load_gnss`), before any estimator sees an epoch.

Per DD epoch, the rover antenna position is fitted to the DD pseudoranges of every frequency
(3 unknowns, Gauss-Newton from the epoch's SPP position, the full DD code covariance of
`vehnav.gnss.dd_covariance.stacked_covariance`, no atmosphere: a short baseline). The
quadratic form of the whitened residuals is tested against ``chi2(CHI2_PROB, m - 3)``; when it
fails, the single-blunder hypothesis of each (satellite, frequency) -- a bias on that
satellite's pseudorange, which enters the DDs as the satellite's column of ``D`` -- gets the
w-test statistic of Baarda's data snooping, and the satellite with the largest ``|w|`` is
excluded from the epoch (code, phase and Doppler) if ``|w| > W_MAX``; then the epoch is
tested again, while at least `MIN_DD` DDs remain. A blunder on the reference satellite drops
the epoch (its DDs would need re-referencing). Counts go to the front end's report
(``GnssData.report``) and one warning.

The thresholds are far out in the tails (a false exclusion every ~1e9 epochs of Gaussian
noise; ``|w| > 6``): on the clean simulated drives no epoch is touched, so their solutions
are bit-identical with and without FDE (tests). The carrier phase is not screened here:
its slips are the cycle-slip detector's (`vehnav.gnss.slips`), and the filters gate the
phase innovations themselves.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
from scipy.stats import chi2

from vehnav.gnss.dd_covariance import stacked_covariance
from vehnav.gnss.ephemeris import geometric_range_m

log = logging.getLogger(__name__)

CHI2_PROB = 1.0 - 1e-9      # the epoch test's confidence
W_MAX = 6.0                 # a satellite is excluded only when its w-test exceeds 6 sigma
MIN_DD = 4                  # keep at least 4 DDs (3 unknowns + 1 redundancy)
MAX_EXCLUDED = 3            # at most 3 satellites excluded per epoch; more: the epoch is dropped


def _fit(ep, r0_e, base_r_e, freqs):
    """(residuals v, covariance S, design H) of the DD code at the least-squares position."""
    r = np.asarray(r0_e, float).copy()
    S = stacked_covariance(ep, "code", freqs)
    z = np.concatenate([ep.dd_code_m[f] for f in freqs])
    rho_b = geometric_range_m(ep.r_sat_base_e_tx, base_r_e)
    L = np.linalg.cholesky(S)
    for _ in range(4):
        d = ep.r_sat_rover_e_tx - r
        u = d / np.linalg.norm(d, axis=1, keepdims=True)
        model = ep.D @ (geometric_range_m(ep.r_sat_rover_e_tx, r) - rho_b)
        H = np.vstack([ep.D @ (-u)] * len(freqs))
        v = z - np.concatenate([model] * len(freqs))
        Hw, vw = np.linalg.solve(L, H), np.linalg.solve(L, v)
        dx = np.linalg.lstsq(Hw, vw, rcond=None)[0]
        r += dx
        if np.linalg.norm(dx) < 1e-3:
            break
    d = ep.r_sat_rover_e_tx - r
    model = ep.D @ (geometric_range_m(ep.r_sat_rover_e_tx, r) - rho_b)
    v = z - np.concatenate([model] * len(freqs))
    return v, S, H


def worst_satellite(ep, r0_e, base_r_e, freqs) -> tuple[float, int, float]:
    """(chi^2 of the epoch, the index in ``ep.all_sats`` of the satellite with the largest
    w-test, that ``|w|``); index -1 when the epoch passes."""
    v, S, H = _fit(ep, r0_e, base_r_e, freqs)
    Si = np.linalg.inv(S)
    T = float(v @ Si @ v)
    dof = v.size - 3
    if dof < 1 or T <= chi2.ppf(CHI2_PROB, dof):
        return T, -1, 0.0
    N = H.T @ Si @ H
    Qv = S - H @ np.linalg.solve(N, H.T)
    g = Si @ v
    M = Si @ Qv @ Si
    m, nf = ep.D.shape[0], len(freqs)
    best, w_best = -1, 0.0
    for s in range(ep.D.shape[1]):
        for a in range(nf):
            c = np.zeros(m * nf)
            c[a * m:(a + 1) * m] = ep.D[:, s]
            den = float(c @ M @ c)
            if den <= 0:
                continue
            w = abs(float(c @ g)) / np.sqrt(den)
            if w > w_best:
                best, w_best = s, w
    return T, best, w_best


def without_satellite(ep, s: int, why: str):
    """``ep`` without target satellite ``s`` (index in ``all_sats``, > 0)."""
    keep = np.ones(ep.all_sats.size, dtype=bool)
    keep[s] = False
    rows = keep[1:]
    ix = np.ix_(rows, rows)
    per_sat = {k: {f: v[keep] for f, v in getattr(ep, k).items()}
               for k in ("phase_rover_m", "phase_base_m", "code_rover_m", "code_base_m")}
    per_dd = {k: {f: v[rows] for f, v in getattr(ep, k).items()} for k in ("dd_phase_m", "dd_code_m", "dd_doppler_hz")}
    per_cov = {k: {f: v[ix] for f, v in getattr(ep, k).items()}
               for k in ("cov_phase_m2", "cov_code_m2", "cov_phase_cross_m2", "cov_code_cross_m2", "cov_doppler_hz2")}
    excluded = dict(ep.excluded)
    excluded[str(ep.all_sats[s])] = why
    return dataclasses.replace(
        ep, sats=ep.sats[rows], all_sats=ep.all_sats[keep], arc=ep.arc[keep], D=ep.D[rows][:, keep],
        elev_rover_rad=ep.elev_rover_rad[keep], elev_base_rad=ep.elev_base_rad[keep],
        r_sat_rover_e_tx=ep.r_sat_rover_e_tx[keep], r_sat_base_e_tx=ep.r_sat_base_e_tx[keep],
        v_sat_rover_e_tx=ep.v_sat_rover_e_tx[keep], excluded=excluded, **per_sat, **per_dd, **per_cov)


def screen_code(epochs, spp_t_s, spp_r_e, base_r_e, report: dict) -> list:
    """The epochs with code blunders excluded (module docstring); counts added to ``report``
    under "code blunders excluded (FDE)" and "epochs dropped (FDE)", and the epochs it could
    not test (no single-point position, fewer than `MIN_DD` DDs) under "epochs not screened
    (FDE)"."""
    base_r_e = np.asarray(base_r_e, float)
    t_index = {round(float(t), 3): i for i, t in enumerate(spp_t_s)}
    out, n_sat, n_drop, n_unscreened, first = [], 0, 0, 0, None
    for ep in epochs:
        i = t_index.get(round(ep.t_gps_s, 3))
        r0 = spp_r_e[i] if i is not None else None
        freqs = [f for f in ep.dd_code_m]
        if r0 is None or not np.all(np.isfinite(r0)) or ep.D.shape[0] < MIN_DD:
            n_unscreened += 1
            out.append(ep)
            continue
        dropped = False
        for k in range(MAX_EXCLUDED + 1):
            T, s, w = worst_satellite(ep, r0, base_r_e, freqs)
            if s < 0:
                break
            if w <= W_MAX or ep.D.shape[0] - 1 < MIN_DD or s == 0 or k == MAX_EXCLUDED:
                dropped = w > W_MAX or k == MAX_EXCLUDED
                break
            ep = without_satellite(ep, s, f"code blunder (FDE, |w| = {w:.1f})")
            n_sat += 1
            first = first or (ep.t_gps_s, str(list(ep.excluded)[-1]), w)
        if dropped:
            n_drop += 1
            first = first or (ep.t_gps_s, "the epoch", w)
            continue
        out.append(ep)
    if n_unscreened:
        report["epochs not screened (FDE)"] = n_unscreened
    if n_sat or n_drop:
        report["code blunders excluded (FDE)"] = n_sat
        report["epochs dropped (FDE)"] = n_drop
        log.warning("GNSS FDE: %d satellite-epoch(s) excluded and %d epoch(s) dropped for DD code residuals failing "
                    "the chi-square test (p = %.0e) with a w-test above %g (first at t_gps_s %.3f: %s, |w| = %.1f)",
                    n_sat, n_drop, 1.0 - CHI2_PROB, W_MAX, first[0], first[1], first[2])
    return out
