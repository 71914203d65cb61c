"""DD covariance model of `vehnav.gnss.dd` (see its module docstring for the model:
elevation-dependent white noise, Gauss-Markov inflation, residual ionosphere).

``dd_covariances`` is the model for any differencing matrix ``D``; ``RefFormCovariance``
evaluates the same arithmetic for the ``D = [1 | -I]`` that `form_dd` uses, batched over
the epochs of a drive (split from ``dd.py`` to keep modules small; ``dd`` re-exports the
public names).
"""

from __future__ import annotations

import numpy as np

from vehnav.models.ionosphere import gamma, thin_shell_obliquity  # noqa: F401  (thin_shell_obliquity re-exported)


def correlation_inflation(n_epochs: int, rho: float) -> float:
    """``f(N, rho) = 1 + (2/N) sum_{k=1}^{N-1} (N - k) rho^k``: the variance of the mean of
    ``N`` samples of a unit first-order Gauss-Markov sequence with lag-one correlation
    ``rho``, times ``N`` (Bayley & Hammersley 1946). ``f(1) = 1``; ``rho = 1``: ``N``."""
    n = max(int(n_epochs), 1)
    k = np.arange(1, n)
    return float(1.0 + 2.0 / n * np.sum((n - k) * rho ** k))


def _unit_weights(config: "DDConfig", s2_r, s2_b):
    """Per-satellite SD variance per unit zenith sigma^2 (white + inflated Gauss-Markov),
    and the part of it common to the two frequencies."""
    m = config.multipath_share
    n = max(int(round(config.averaging_window_s / config.epoch_interval_s)), 1)
    f_r = correlation_inflation(n, np.exp(-config.epoch_interval_s / config.multipath_tau_rover_s)) if m else 1.0
    f_b = correlation_inflation(n, np.exp(-config.epoch_interval_s / config.multipath_tau_base_s)) if m else 1.0
    gm = m * (s2_r * f_r + s2_b * f_b)
    return (1.0 - m) * (s2_r + s2_b) + gm, config.multipath_l1_l2_correlation * gm, n


def dd_covariances(config: "DDConfig", D, el_rover_rad, el_base_rad, baseline_m: float):
    """DD covariances of one epoch (module docstring): ``(phase, code, phase_cross,
    code_cross, doppler)``, the first two and the last ``freq -> (m, m)`` [m^2] / [Hz^2],
    the cross ones ``(freq_a, freq_b) -> (m, m)`` for each pair of ``config.freqs``.
    ``D`` (m, n) for satellites ``[ref, targets]`` with these elevations at rover and base."""
    D = np.asarray(D, float)
    s2_r = 1.0 / np.sin(np.asarray(el_rover_rad, float)) ** 2
    s2_b = 1.0 / np.sin(np.asarray(el_base_rad, float)) ** 2
    w2, w2_common, n_avg = _unit_weights(config, s2_r, s2_b)
    m = D.shape[0]
    ion = np.zeros((m, m))                      # L1, metres^2; L2: gamma (cross), gamma^2
    if config.iono_gradient_ppm > 0:
        s_ion = config.iono_gradient_ppm * 1e-6 * baseline_m
        DF = D @ thin_shell_obliquity(el_rover_rad)
        ion += n_avg * s_ion**2 * np.outer(DF, DF)
    if config.iono_zenith_l1_m > 0:
        dF = thin_shell_obliquity(el_rover_rad) - thin_shell_obliquity(el_base_rad)
        ion += n_avg * (D * (config.iono_zenith_l1_m * dF) ** 2) @ D.T

    def cov(sigma, w):
        return (D * (sigma**2 * w)) @ D.T

    phase = {f: cov(config.sigma_phase_zenith_m, w2) + gamma(f) ** 2 * ion for f in config.freqs}
    code = {f: cov(config.sigma_code_zenith_m, w2) + gamma(f) ** 2 * ion for f in config.freqs}
    doppler = {f: cov(config.sigma_doppler_zenith_hz, s2_r + s2_b) for f in config.freqs}
    # code: no cross-frequency block. With it (L1/L2 code multipath correlation 1, inflated)
    # the float graph of a 120-s simulated drive became numerically indeterminate in GTSAM's
    # marginals (tests/e2e/test_batch_solve_e2e.py, seed 3); without it the code, 100x less
    # precise than the phase, is over-weighted by at most (w/2 + m f) / ((w + m f) / 2) < 2.
    phase_x, code_x = {}, {}
    for i, fa in enumerate(config.freqs):
        for fb in config.freqs[i + 1:]:
            phase_x[(fa, fb)] = cov(config.sigma_phase_zenith_m, w2_common) + gamma(fa) * gamma(fb) * ion
    return phase, code, phase_x, code_x, doppler


class RefFormCovariance:
    """``dd_covariances`` for the ``D = [1 | -I]`` of `form_dd`, all epochs of one config.

    ``D diag(x) D^T`` is then ``x_ref 1 1^T + diag(x_targets)`` (and ``D F = F_ref -
    F_targets``): every entry is one addition of exact products (the +-1 of ``D``), the
    same arithmetic as the two matrix products of ``dd_covariances``. The per-satellite
    terms (``x``: unit weights times sigma^2, obliquities) are computed once for the
    whole (epoch x satellite) grid, the inflation factors, which depend on the
    configuration only, once, and the matrices of all epochs with the same number of
    satellites together (`batch`) instead of ~10 small matrix products per epoch.
    """

    def __init__(self, config: "DDConfig", el_rover_rad, el_base_rad):
        self.config = c = config
        m = c.multipath_share
        n = max(int(round(c.averaging_window_s / c.epoch_interval_s)), 1)
        f_r = correlation_inflation(n, np.exp(-c.epoch_interval_s / c.multipath_tau_rover_s)) if m else 1.0
        f_b = correlation_inflation(n, np.exp(-c.epoch_interval_s / c.multipath_tau_base_s)) if m else 1.0
        self.n_avg = n
        with np.errstate(invalid="ignore", divide="ignore"):     # NaN where no satellite
            s2_r = 1.0 / np.sin(el_rover_rad) ** 2
            s2_b = 1.0 / np.sin(el_base_rad) ** 2
            gm = m * (s2_r * f_r + s2_b * f_b)
            w2 = (1.0 - m) * (s2_r + s2_b) + gm
            self.x_phase = c.sigma_phase_zenith_m**2 * w2
            self.x_code = c.sigma_code_zenith_m**2 * w2
            self.x_cross = c.sigma_phase_zenith_m**2 * (c.multipath_l1_l2_correlation * gm)
            self.x_doppler = c.sigma_doppler_zenith_hz**2 * (s2_r + s2_b)
            if c.iono_gradient_ppm > 0 or c.iono_zenith_l1_m > 0:
                self.F_r = thin_shell_obliquity(el_rover_rad)
                self.x_iono = n * (c.iono_zenith_l1_m * (self.F_r - thin_shell_obliquity(el_base_rad))) ** 2

    @staticmethod
    def _ddt(x):
        """``D diag(x) D^T`` for ``D = [1 | -I]``, batched: ``x`` (E, n) ref first."""
        m = x.shape[1] - 1
        out = np.broadcast_to(x[:, :1, None], (x.shape[0], m, m)).copy()
        d = np.arange(m)
        out[:, d, d] = x[:, :1] + x[:, 1:]
        return out

    def batch(self, k, sats, baseline_m):
        """``(phase, code, phase_cross, code_cross, doppler)`` of epochs ``k`` (E,) with the
        same number of satellites, columns ``sats`` (E, n) ref first, as ``dd_covariances``
        of each epoch; each value a stack (E, m, m) over the epochs."""
        c = self.config
        kk = np.asarray(k)[:, None]
        m = sats.shape[1] - 1
        ion = np.zeros((kk.size, m, m))
        if c.iono_gradient_ppm > 0:
            s_ion = c.iono_gradient_ppm * 1e-6 * np.asarray(baseline_m, float)
            F = self.F_r[kk, sats]
            DF = F[:, :1] - F[:, 1:]
            ion += (self.n_avg * s_ion**2)[:, None, None] * (DF[:, :, None] * DF[:, None, :])
        if c.iono_zenith_l1_m > 0:
            ion += self._ddt(self.x_iono[kk, sats])
        cp = self._ddt(self.x_phase[kk, sats])
        cc = self._ddt(self.x_code[kk, sats])
        phase = {f: cp + gamma(f) ** 2 * ion for f in c.freqs}
        code = {f: cc + gamma(f) ** 2 * ion for f in c.freqs}
        cd = self._ddt(self.x_doppler[kk, sats])
        doppler = {f: cd.copy() for f in c.freqs}
        phase_x = {}
        if len(c.freqs) > 1:
            cx = self._ddt(self.x_cross[kk, sats])
            for i, fa in enumerate(c.freqs):
                for fb in c.freqs[i + 1:]:
                    phase_x[(fa, fb)] = cx + gamma(fa) * gamma(fb) * ion
        return phase, code, phase_x, {}, doppler


def stacked_covariance(ep, kind: str, freqs) -> np.ndarray:
    """Covariance of the DDs of ``freqs`` stacked in that order (``kind``: "phase" or
    "code"), with the cross-frequency blocks (`DDEpoch.cov_phase_cross_m2`)."""
    cov = getattr(ep, f"cov_{kind}_m2")
    cross = getattr(ep, f"cov_{kind}_cross_m2", None) or {}      # none: independent frequencies
    m = ep.D.shape[0]
    out = np.zeros((m * len(freqs), m * len(freqs)))
    for a, fa in enumerate(freqs):
        for b, fb in enumerate(freqs):
            blk = cov[fa] if a == b else cross.get((fa, fb), cross[(fb, fa)].T if (fb, fa) in cross else None)
            if blk is not None:
                out[a * m:(a + 1) * m, b * m:(b + 1) * m] = blk
    return out
