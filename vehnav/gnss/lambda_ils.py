"""Integer least squares for GNSS ambiguities: LAMBDA decorrelation + MLAMBDA search.

Problem: given float ambiguities ``a_hat`` with covariance ``Q``, find the integer
vectors minimising ``(a - a_hat)^T Q^{-1} (a - a_hat)``.

Algorithms (own implementation, from the papers):
* Teunissen, P.J.G. (1995), "The least-squares ambiguity decorrelation adjustment: a
  method for fast GPS integer ambiguity estimation", J. Geodesy 70:65-82 — the
  ``Q = L^T D L`` factorisation, integer Gauss transformations and permutations that
  make ``Z^T Q Z`` nearly diagonal with ``Z`` unimodular (reduction); de Jonge &
  Tiberius (1996), LGR-Series 12, for the ordering of the decomposition.
* Chang, X.-W., Yang, X., Zhou, T. (2005), "MLAMBDA: a modified LAMBDA method for
  integer least-squares estimation", J. Geodesy 79:552-565 — symmetric pivoting in the
  reduction (a permutation only when it lowers ``D``) and a depth-first
  Schnorr-Euchner search (zig-zag enumeration around the conditional estimate) whose
  ellipsoid shrinks to the current ``m``-th best candidate.

The ratio test (Euclid & Landau; Verhagen & Teunissen 2013 for its critique) accepts
the best candidate when ``ratio = q(second) / q(best) >= threshold``.

Partial ambiguity resolution (Teunissen, Joosten & Tiberius 2000, "A comparison of TCAR,
CIR and LAMBDA GNSS ambiguity resolution", and the "PAR" of LAMBDA 3.0): the decorrelated
ambiguities are fixed from the most precise end of the search order; the largest subset
whose bootstrapped success rate ``prod(2 Phi(1/(2 sqrt(d_i))) - 1)`` reaches ``p0`` and
which passes the ratio test is fixed. A subset is a set of integer combinations
``z_p = Z_p^T a`` (``Z_p`` integer); ``conditional_update`` applies them to any float
parameters correlated with the ambiguities.

Fix-and-hold: ``AmbiguityHold`` keeps integers fixed for ambiguity keys (e.g. (sat,
arc)) across epochs until an arc ends or a slip restarts it, and returns them as tight
pseudo-observations for the estimators.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.special import erf


def ltdl(Q: np.ndarray):
    """``Q = L^T diag(d) L`` with L unit lower triangular (factorisation from the last
    row, de Jonge & Tiberius 1996 section 3.3). Raises ValueError if Q is not PD."""
    A = np.array(Q, dtype=float, copy=True)
    n = A.shape[0]
    L = np.zeros((n, n))
    d = np.zeros(n)
    for i in range(n - 1, -1, -1):
        d[i] = A[i, i]
        if not d[i] > 0.0:
            raise ValueError("ambiguity covariance is not positive definite")
        L[i, : i + 1] = A[i, : i + 1] / np.sqrt(d[i])
        for j in range(i):
            A[j, : j + 1] -= L[i, : j + 1] * L[i, j]
        L[i, : i + 1] /= L[i, i]
    return L, d


def reduction(Q: np.ndarray):
    """LAMBDA/MLAMBDA decorrelation. Returns (Z, L, d) with ``Z^T Q Z = L^T diag(d) L``,
    Z unimodular (integer, |det| = 1), ``|L_ij| <= 1/2`` below the diagonal."""
    L, d = ltdl(Q)
    n = d.size
    Z = np.eye(n)
    j, k = n - 2, n - 2
    while j >= 0:
        if j <= k:
            for i in range(j + 1, n):               # integer Gauss transformations
                mu = np.round(L[i, j])
                if mu != 0.0:
                    L[i:, j] -= mu * L[i:, i]
                    Z[:, j] -= mu * Z[:, i]
        delta = d[j] + L[j + 1, j] ** 2 * d[j + 1]
        if delta + 1e-12 * d[j + 1] < d[j + 1]:     # symmetric pivoting (swap j, j+1)
            eta = d[j] / delta
            lam = d[j + 1] * L[j + 1, j] / delta
            d[j], d[j + 1] = eta * d[j + 1], delta
            if j > 0:
                a0 = L[j, :j].copy()
                a1 = L[j + 1, :j].copy()
                L[j, :j] = -L[j + 1, j] * a0 + a1
                L[j + 1, :j] = eta * a0 + lam * a1
            L[j + 1, j] = lam
            L[j + 2:, [j, j + 1]] = L[j + 2:, [j + 1, j]]
            Z[:, [j, j + 1]] = Z[:, [j + 1, j]]
            k, j = j, n - 2
        else:
            j -= 1
    return np.round(Z), L, d


def search(z_hat: np.ndarray, L: np.ndarray, d: np.ndarray, m: int = 2):
    """Best ``m`` integer vectors for ``q(z) = (z - z_hat)^T (L^T D L)^{-1} (z - z_hat)``.

    Depth-first Schnorr-Euchner enumeration from the last component (MLAMBDA, Chang et
    al. 2005, Algorithm 2) with the radius shrinking to the current m-th best. Returns
    (candidates (m, n) int, q (m,)) sorted by q.
    """
    n = z_hat.size
    z = np.zeros(n)
    zb = np.zeros(n)
    step = np.zeros(n)
    dist = np.zeros(n)
    cands = np.zeros((m, n))
    q = np.full(m, np.inf)
    n_found = 0
    maxdist = np.inf
    k = n - 1
    zb[k] = z_hat[k]
    z[k] = np.round(zb[k])
    y = zb[k] - z[k]
    step[k] = 1.0 if y > 0 else -1.0
    for _ in range(10_000_000):
        newdist = dist[k] + y * y / d[k]
        if newdist < maxdist:
            if k != 0:
                k -= 1
                dist[k] = newdist
                zb[k] = z_hat[k] - L[k + 1:, k] @ (zb[k + 1:] - z[k + 1:])
                z[k] = np.round(zb[k])
                y = zb[k] - z[k]
                step[k] = 1.0 if y > 0 else -1.0
            else:
                if n_found < m:
                    cands[n_found] = z
                    q[n_found] = newdist
                    n_found += 1
                    if n_found == m:
                        maxdist = q.max()
                else:
                    i = int(np.argmax(q))
                    cands[i] = z
                    q[i] = newdist
                    maxdist = q.max()
                z[0] += step[0]
                y = zb[0] - z[0]
                step[0] = -step[0] - np.sign(step[0])
        else:
            if k == n - 1:
                break
            k += 1
            z[k] += step[k]
            y = zb[k] - z[k]
            step[k] = -step[k] - np.sign(step[k])
    else:  # pragma: no cover - a PD problem terminates far sooner
        raise RuntimeError("ILS search did not terminate")
    order = np.argsort(q)
    return cands[order].astype(np.int64), q[order]


@dataclass(frozen=True)
class IlsResult:
    best: np.ndarray          # (n,) integers, original parametrisation
    second: np.ndarray
    q_best: float
    q_second: float
    ratio: float              # q_second / q_best


def ils(a_hat, Q, m: int = 2, _reduced=None) -> IlsResult:
    """Integer least-squares solution (LAMBDA reduction + MLAMBDA search).

    Integer parts are removed before the search (``a_hat - round(a_hat)``) for
    numerical safety with large ambiguities and added back.
    """
    a_hat = np.asarray(a_hat, dtype=float)
    Q = 0.5 * (np.asarray(Q, dtype=float) + np.asarray(Q, dtype=float).T)
    shift = np.round(a_hat)
    Z, L, d = reduction(Q) if _reduced is None else _reduced
    z_hat = Z.T @ (a_hat - shift)
    cz, q = search(z_hat, L, d, m=max(m, 2))
    Zinv_T = np.round(np.linalg.inv(Z.T))
    a = (Zinv_T @ cz.T).T.astype(np.int64) + shift.astype(np.int64)
    ratio = q[1] / q[0] if q[0] > 0 else np.inf
    return IlsResult(best=a[0], second=a[1], q_best=float(q[0]), q_second=float(q[1]),
                     ratio=float(ratio))


def bootstrap_success_rate(d: np.ndarray) -> float:
    """Bootstrapped success rate ``prod(2 Phi(1/(2 sqrt d_i)) - 1)`` (Teunissen 1998)."""
    return float(np.prod(erf(1.0 / (2.0 * np.sqrt(2.0 * np.asarray(d, float))))))


@dataclass(frozen=True)
class FixResult:
    """Outcome of (partial) ambiguity resolution; ``Zp^T a = zp`` are the fixed integer
    combinations (``Zp`` is n x p; identity columns when the full set is fixed)."""

    fixed: bool
    n_fixed: int
    ratio: float
    Zp: np.ndarray
    zp: np.ndarray
    a_fixed: np.ndarray | None      # (n,) integers when the full set is fixed, else None
    success_rate: float
    partial: bool = False
    note: str = ""


def resolve(a_hat, Q, ratio_threshold: float = 3.0, p0: float = 0.995, min_fixed: int = 4,
            partial: bool = True) -> FixResult:
    """Full ambiguity resolution with the ratio test; partial AR if the full set fails.

    Partial: in the decorrelated order, subsets ``z[n-p:]`` (most precise end) for p
    from n-1 down to ``min_fixed`` whose bootstrapped success rate is at least ``p0``
    are tried; the first that passes the ratio test is fixed.
    """
    a_hat = np.asarray(a_hat, dtype=float)
    Q = 0.5 * (np.asarray(Q, float) + np.asarray(Q, float).T)
    n = a_hat.size
    empty = FixResult(False, 0, 0.0, np.zeros((n, 0), int), np.zeros(0, int), None, 0.0)
    if n < 1:
        return empty
    Z, L, d = reduction(Q)
    full = ils(a_hat, Q, _reduced=(Z, L, d))
    sr_full = bootstrap_success_rate(d)
    if full.ratio >= ratio_threshold:
        return FixResult(True, n, full.ratio, np.eye(n, dtype=np.int64), full.best, full.best,
                         sr_full)
    best_ratio = full.ratio
    if partial and n > min_fixed:
        shift = np.round(a_hat)
        z_hat = Z.T @ (a_hat - shift)
        for p in range(n - 1, min_fixed - 1, -1):
            sr = bootstrap_success_rate(d[n - p:])
            if sr < p0:
                continue
            # marginal problem of the last p decorrelated ambiguities: its L^T D L is the
            # trailing block of the full one (conditioning runs from the last index)
            cz, q = search(z_hat[n - p:], L[n - p:, n - p:], d[n - p:], m=2)
            ratio = q[1] / q[0] if q[0] > 0 else np.inf
            if ratio >= ratio_threshold:
                Zp = np.round(Z[:, n - p:]).astype(np.int64)
                zp = cz[0] + (Zp.T @ shift).astype(np.int64)
                return FixResult(True, p, float(ratio), Zp, zp, None, sr, partial=True,
                                 note=f"partial: {p} of {n} (full-set ratio {full.ratio:.2f})")
            best_ratio = max(best_ratio, ratio)
    return FixResult(False, 0, float(full.ratio), np.zeros((n, 0), int), np.zeros(0, int), None,
                     sr_full, note=f"ratio {full.ratio:.2f} < {ratio_threshold} "
                                   f"(best subset ratio {best_ratio:.2f})")


def conditional_update(x_hat, a_hat, Q_xa, Q_aa, Zp, zp, Q_xx=None):
    """Condition float parameters on fixed integer combinations ``Zp^T a = zp``:

    ``x_check = x_hat - Q_xa Zp (Zp^T Q_aa Zp)^{-1} (Zp^T a_hat - zp)`` and, if ``Q_xx``
    is given, ``Q_check = Q_xx - Q_xa Zp (Zp^T Q_aa Zp)^{-1} Zp^T Q_ax`` (Teunissen 1995
    eq. for the fixed baseline). Returns (x_check, Q_check or None).
    """
    Zp = np.asarray(Zp, float)
    S = Zp.T @ Q_aa @ Zp
    K = np.linalg.solve(S, (np.asarray(Q_xa) @ Zp).T).T
    x = np.asarray(x_hat, float) - K @ (Zp.T @ np.asarray(a_hat, float) - np.asarray(zp, float))
    Qc = None if Q_xx is None else np.asarray(Q_xx) - K @ (Zp.T @ np.asarray(Q_xa).T)
    return x, Qc


@dataclass
class AmbiguityHold:
    """Fix-and-hold store: integer values held per ambiguity key (e.g. ``(sat, arc)``).

    ``hold(keys, values)`` records fixed integers; ``release(key)`` forgets one (call it
    on a slip / new arc: a new arc has a new key anyway); ``pseudo_obs(keys)`` gives the
    mask of held keys, their integers and the constraint sigma [cycles] for an estimator
    to add as priors/pseudo-measurements. Held values never change silently: holding a
    different integer for a held key raises unless ``replace=True``.
    """

    sigma_cycles: float = 1e-3
    held: dict = field(default_factory=dict)

    def hold(self, keys, values, replace: bool = False) -> None:
        for k, v in zip(keys, np.asarray(values, dtype=np.int64)):
            old = self.held.get(k)
            if old is not None and old != v and not replace:
                raise ValueError(f"ambiguity {k!r} is held at {old}, refusing {v}")
            self.held[k] = int(v)

    def release(self, key) -> None:
        self.held.pop(key, None)

    def pseudo_obs(self, keys):
        mask = np.array([k in self.held for k in keys], dtype=bool)
        vals = np.array([self.held.get(k, 0) for k in keys], dtype=np.int64)
        return mask, vals, self.sigma_cycles
