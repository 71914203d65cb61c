"""Integer ambiguity resolution for the batch graph: float solve -> LAMBDA -> re-solve.

The graph's SD ambiguities are pinned by one prior per connected set of arcs
(`vehnav.graph.builder.AmbiguityBook`), so every other SD ambiguity equals its DD with
respect to its set's pinned arc plus the pin value: an integer (plus that value) at the
truth. The float estimates of the non-pinned keys, minus their set's pin value, and
their joint marginal covariance (Bayes tree) go to `vehnav.gnss.lambda_ils.resolve`
(LAMBDA decorrelation, MLAMBDA search, ratio test, partial fixing). The fixed integer
combinations ``Zp^T a = zp`` enter the graph as one linear factor with a tight sigma,
and LM re-solves from the float solution.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import gtsam
import numpy as np

from vehnav.gnss.lambda_ils import FixResult, resolve
from vehnav.graph import batch


@dataclass
class AmbiguityFix:
    keys: list                 # the non-pinned SD ambiguity keys, in the order of a_hat
    offset: np.ndarray         # pin value of each key's arc set (subtracted before LAMBDA)
    a_hat: np.ndarray
    result: FixResult
    factor_index: int | None   # index of the integer constraint in the graph, or None
    Q: np.ndarray | None = None    # the float joint covariance of ``keys`` given to LAMBDA

    @cached_property
    def _conditional(self) -> tuple[np.ndarray, dict]:
        """(covariance of ``keys`` given the fixed combinations, key -> index)."""
        Zp = np.asarray(self.result.Zp, float)
        QZ = self.Q @ Zp
        return self.Q - QZ @ np.linalg.solve(Zp.T @ QZ, QZ.T), {k: i for i, k in enumerate(self.keys)}

    def epoch_fixed(self, ep, freqs, fixed_sigma_cyc: float) -> bool:
        """Whether every DD ambiguity of epoch ``ep`` is fixed: its sigma, conditioned on the
        fixed combinations ``Zp^T a = zp`` (``Q - Q Zp (Zp^T Q Zp)^-1 Zp^T Q``), below
        ``fixed_sigma_cyc`` for each frequency in ``freqs`` (the filter's rule,
        `vehnav.ekf.dd_updates.DDProcessor.fix`). Pinned keys are constants here."""
        from vehnav.factors import keys as K

        if not self.result.fixed:
            return False
        if not self.result.partial or self.Q is None:
            return True
        Qc, index = self._conditional
        for f in freqs:
            if f not in ep.dd_phase_m:
                continue
            cols = [index.get(K.N(int(a), f)) for a in ep.arc]
            A = np.zeros((ep.D.shape[0], len(self.keys)))
            for j, c in enumerate(cols):
                if c is not None:
                    A[:, c] += ep.D[:, j]
            sig = np.sqrt(np.clip(np.diag(A @ Qc @ A.T), 0.0, None))
            if np.any(sig >= fixed_sigma_cyc):
                return False
        return True


def integer_constraint_factor(keys, Zp, zp_plus_offset, sigma_cyc: float = 1e-3) -> gtsam.CustomFactor:
    """``Zp^T a = zp`` (+ pin offsets) on the ambiguity keys, as one multi-row factor."""
    Zp = np.asarray(Zp, dtype=float)
    target = np.asarray(zp_plus_offset, dtype=float)
    cols = [Zp[i].reshape(-1, 1) for i in range(len(keys))]   # d residual / d a_i  (p x 1)
    keys = [int(k) for k in keys]

    def error(this, values, H):
        a = np.array([values.atDouble(k) for k in keys])
        if H is not None:
            for i, c in enumerate(cols):
                H[i] = c
        return Zp.T @ a - target

    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(Zp.shape[1], sigma_cyc), keys, error)


def fix_and_resolve(builder, float_result: batch.LMResult, ratio_threshold: float = 3.0,
                    params: batch.LMParams | None = None, sigma_cyc: float = 1e-3, blocks=None,
                    min_fixed: int = 4):
    """LAMBDA on the float solution, add the fixed combinations, re-solve (``blocks``:
    `vehnav.graph.batch.optimize`'s). Returns ``(LMResult, AmbiguityFix)``; the float
    result is returned unchanged when no subset passes the ratio test; ``min_fixed``: partial
    fixing keeps at least this many (`vehnav.gnss.lambda_ils.resolve`)."""
    book = builder.amb
    keys = [k for k in book.value if k not in book.pinned]
    if not keys:
        return float_result, None
    pin_of = book.pin_of
    offset = np.array([book.value[pin_of[k]] for k in keys])
    a_hat = np.array([float_result.values.atDouble(k) for k in keys]) - offset
    m = batch.marginals(float_result)
    Q = m.joint(keys)
    fr = resolve(a_hat, Q, ratio_threshold=ratio_threshold, min_fixed=min_fixed)
    if not fr.fixed:
        return float_result, AmbiguityFix(keys, offset, a_hat, fr, None, Q)
    Zp = np.asarray(fr.Zp, dtype=float)
    target = np.asarray(fr.zp, dtype=float) + Zp.T @ offset
    builder.graph.add(integer_constraint_factor(keys, Zp, target, sigma_cyc))
    idx = builder.graph.size() - 1
    start = gtsam.Values(float_result.values)
    if fr.a_fixed is not None:
        for k, a, off in zip(keys, fr.a_fixed, offset):
            start.update(k, float(a + off))
    res = batch.optimize(builder.graph, start, params, blocks=blocks)
    return res, AmbiguityFix(keys, offset, a_hat, fr, idx, Q)
