"""LAMBDA/MLAMBDA: known integers, brute-force optimality, reduction properties, PAR, hold."""

import itertools

import numpy as np
import pytest

from vehnav.gnss import lambda_ils as la


def _q(a, Q, x):
    e = np.asarray(x, float) - a
    return float(e @ np.linalg.solve(Q, e))


def _random_spd(rng, n, cond):
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    ev = np.geomspace(1.0, 1.0 / cond, n)
    return (U * ev) @ U.T


def _gnss_like_q(rng, n, sigma_cyc=0.02, scale_m=1.0):
    """Ill-conditioned, strongly correlated covariance like short-baseline float DDs:
    ambiguities tied to 3 position unknowns that are poorly determined."""
    G = rng.standard_normal((n, 3)) * 5.0
    return sigma_cyc**2 * np.eye(n) + scale_m**2 * G @ G.T / 25.0


def test_ltdl_and_reduction_identities():
    rng = np.random.default_rng(1)
    Q = _gnss_like_q(rng, 7)
    L, d = la.ltdl(Q)
    np.testing.assert_allclose(L.T @ np.diag(d) @ L, Q, rtol=1e-10, atol=1e-12)
    assert np.allclose(np.diag(L), 1.0) and np.allclose(np.triu(L, 1), 0.0)
    Z, L2, d2 = la.reduction(Q)
    assert np.all(Z == np.round(Z)) and abs(round(np.linalg.det(Z))) == 1
    np.testing.assert_allclose(Z.T @ Q @ Z, L2.T @ np.diag(d2) @ L2, rtol=1e-9, atol=1e-10)
    assert np.max(np.abs(np.tril(L2, -1))) <= 0.5 + 1e-9
    # decorrelation: the correlation after is far lower than before
    def max_corr(M):
        s = np.sqrt(np.diag(M))
        C = M / np.outer(s, s)
        return np.max(np.abs(C - np.eye(len(s))))
    assert max_corr(Q) > 0.9 and max_corr(Z.T @ Q @ Z) < 0.6
    with pytest.raises(ValueError, match="positive definite"):
        la.ltdl(np.array([[1.0, 2.0], [2.0, 1.0]]))


@pytest.mark.parametrize("kind", ["well", "ill"])
def test_known_integers_recovered(kind):
    rng = np.random.default_rng(7 if kind == "well" else 8)
    n = 8
    for trial in range(20):
        Q = (0.01 * _random_spd(rng, n, 10.0) if kind == "well"
             else _gnss_like_q(rng, n, sigma_cyc=0.01))
        a_true = rng.integers(-10**6, 10**6, n)
        noise = np.linalg.cholesky(Q) @ rng.standard_normal(n)
        a_hat = a_true + noise
        res = la.ils(a_hat, Q)
        assert np.array_equal(res.best, a_true), trial
        assert res.q_second >= res.q_best and res.ratio >= 1.0
        assert not np.array_equal(res.second, res.best)


def test_ill_conditioned_case_defeats_rounding_but_not_ils():
    rng = np.random.default_rng(8)
    n, fails_round, fails_ils = 8, 0, 0
    for _ in range(20):
        Q = _gnss_like_q(rng, n, sigma_cyc=0.01)
        a_true = rng.integers(-100, 100, n)
        a_hat = a_true + np.linalg.cholesky(Q) @ rng.standard_normal(n)
        fails_round += not np.array_equal(np.round(a_hat), a_true)
        fails_ils += not np.array_equal(la.ils(a_hat, Q).best, a_true)
    assert fails_round >= 15 and fails_ils == 0


def test_best_and_second_are_the_two_smallest_by_brute_force():
    rng = np.random.default_rng(3)
    for trial in range(25):
        n = 4
        Q = _gnss_like_q(rng, n, sigma_cyc=0.1, scale_m=0.5) if trial % 2 else \
            0.3 * _random_spd(rng, n, 50.0)
        a_hat = rng.uniform(-50, 50, n)
        res = la.ils(a_hat, Q)
        assert res.q_best == pytest.approx(_q(a_hat, Q, res.best), rel=1e-8)
        assert res.q_second == pytest.approx(_q(a_hat, Q, res.second), rel=1e-8)
        # property: no integer vector in a neighbourhood of the best beats it, and none
        # except the best beats the second
        r = 3
        grid = np.array(list(itertools.product(range(-r, r + 1), repeat=n)))
        Qi = np.linalg.inv(Q)
        # neighbourhood around both the best and the rounded float
        for centre in (res.best, np.round(a_hat)):
            cand = centre + grid
            e = cand - a_hat
            qs = np.einsum("ij,jk,ik->i", e, Qi, e)
            assert qs.min() >= res.q_best * (1 - 1e-9)
            others = qs[np.any(cand != res.best, axis=1)]
            assert others.min() >= res.q_second * (1 - 1e-9)


def test_resolve_full_partial_and_reject():
    rng = np.random.default_rng(11)
    n = 8
    a_true = rng.integers(-1000, 1000, n)
    # precise: full fix
    Q = 0.0004 * _random_spd(rng, n, 5.0)
    fr = la.resolve(a_true + np.linalg.cholesky(Q) @ rng.standard_normal(n), Q)
    assert fr.fixed and fr.n_fixed == n and np.array_equal(fr.a_fixed, a_true)
    # 6 precise ambiguities and 2 hopeless ones (sigma 2 cycles): full set fails the
    # ratio test, partial AR fixes integer combinations that are all correct
    sig = np.r_[np.full(6, 0.02), 2.0, 2.0]
    Q = np.diag(sig**2)
    a_hat = a_true + sig * np.array([0.3, -0.5, 0.2, 0.1, -0.4, 0.6, 0.45, -0.3])
    full = la.ils(a_hat, Q)
    assert full.ratio < 3.0
    fr = la.resolve(a_hat, Q)
    assert fr.fixed and fr.partial and 4 <= fr.n_fixed <= 6
    np.testing.assert_array_equal(fr.Zp.T @ a_true, fr.zp)
    # conditional update of the ambiguities themselves: fixed combos become exact
    a_check, Qc = la.conditional_update(a_hat, a_hat, Q, Q, fr.Zp, fr.zp, Q_xx=Q)
    np.testing.assert_allclose(fr.Zp.T @ a_check, fr.zp, atol=1e-9)
    assert np.all(np.diag(Qc) <= np.diag(Q) + 1e-15)
    # nothing precise: no fix at all, and it says why
    Q = np.eye(n) * 0.5
    fr = la.resolve(a_true + 0.5 * rng.standard_normal(n) * 0.7, Q)
    assert not fr.fixed and fr.n_fixed == 0 and "ratio" in fr.note


def test_ambiguity_hold():
    h = la.AmbiguityHold(sigma_cycles=1e-3)
    h.hold([("G05", 0), ("G07", 0)], [12, -3])
    mask, vals, s = h.pseudo_obs([("G05", 0), ("G07", 1), ("G07", 0)])
    assert mask.tolist() == [True, False, True] and vals[[0, 2]].tolist() == [12, -3]
    with pytest.raises(ValueError, match="held at 12"):
        h.hold([("G05", 0)], [13])
    h.release(("G05", 0))
    assert not h.pseudo_obs([("G05", 0)])[0][0]
    assert la.bootstrap_success_rate([0.01]) == pytest.approx(0.99999943, abs=1e-7)
