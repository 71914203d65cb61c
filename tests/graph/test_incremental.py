"""The incremental solver's newest estimate equals an exact Kalman filter on a linear
model, through marginalization (short lag) and with a persistent drive-wide variable."""

import numpy as np
import pytest

gtsam = pytest.importorskip("gtsam")
from gtsam.symbol_shorthand import B, X  # noqa: E402

from vehnav.graph.incremental import IncrementalParams, IncrementalSolver  # noqa: E402

DT, Q_ACC, SIGMA_Z = 1.0, 0.3, 0.5
F = np.array([[1.0, DT], [0.0, 1.0]])
Q = Q_ACC**2 * np.array([[DT**3 / 3, DT**2 / 2], [DT**2 / 2, DT]])
P0 = np.diag([4.0, 1.0])
SIGMA_B0 = 2.0


def _process_factor(k):
    def err(this, values, H):
        x0, x1 = values.atVector(this.keys()[0]), values.atVector(this.keys()[1])
        if H is not None:
            H[0], H[1] = -F, np.eye(2)
        return x1 - F @ x0
    return gtsam.CustomFactor(gtsam.noiseModel.Gaussian.Covariance(Q), [X(k - 1), X(k)], err)


def _meas_factor(k, z):
    def err(this, values, H):
        x, b = values.atVector(this.keys()[0]), values.atVector(this.keys()[1])
        if H is not None:
            H[0], H[1] = np.array([[1.0, 0.0]]), np.array([[1.0]])
        return np.array([x[0] + b[0] - z])
    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(1, SIGMA_Z), [X(k), B(0)], err)


def _simulate(n, seed):
    rng = np.random.default_rng(seed)
    x = np.array([0.0, 1.0])
    b = rng.normal() * SIGMA_B0
    zs = []
    for _ in range(n):
        x = F @ x + rng.multivariate_normal(np.zeros(2), Q)
        zs.append(x[0] + b + rng.normal() * SIGMA_Z)
    return zs


def _kalman(zs):
    """Exact KF on the augmented state [p, v, b]."""
    Fa = np.eye(3)
    Fa[:2, :2] = F
    Qa = np.zeros((3, 3))
    Qa[:2, :2] = Q
    H = np.array([[1.0, 0.0, 1.0]])
    x, P = np.zeros(3), np.diag([P0[0, 0], P0[1, 1], SIGMA_B0**2])
    out = []
    for k, z in enumerate(zs):
        if k > 0:
            x, P = Fa @ x, Fa @ P @ Fa.T + Qa
        S = H @ P @ H.T + SIGMA_Z**2
        K = P @ H.T / S
        x = x + (K * (z - H @ x)).ravel()
        P = (np.eye(3) - K @ H) @ P
        out.append((x.copy(), P.copy()))
    return out


@pytest.mark.parametrize("lag_s,threshold", [(3.0, 0.01), (50.0, 0.01), (3.0, {"x": [1e-3, 1e-3], "b": [1e9]})])
def test_newest_estimate_equals_kalman_filter(lag_s, threshold):
    zs = _simulate(80, seed=7)
    kf = _kalman(zs)
    solver = IncrementalSolver(IncrementalParams(lag_s=lag_s, relinearize_threshold=threshold))
    for k, z in enumerate(zs):
        g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
        v.insert(X(k), np.zeros(2))
        keys = [X(k)]
        if k == 0:
            v.insert(B(0), np.zeros(1))
            keys.append(B(0))
            g.add(gtsam.PriorFactorVector(X(0), np.zeros(2), gtsam.noiseModel.Gaussian.Covariance(P0)))
            g.add(gtsam.PriorFactorVector(B(0), np.zeros(1), gtsam.noiseModel.Isotropic.Sigma(1, SIGMA_B0)))
        else:
            g.add(_process_factor(k))
        g.add(_meas_factor(k, z))
        solver.step(float(k), g, v, keys_at_t=keys, persistent_keys=[B(0)] if k == 0 else ())
        est = solver.estimate()
        x_kf, P_kf = kf[k]
        np.testing.assert_allclose(est.atVector(X(k)), x_kf[:2], atol=1e-6)
        np.testing.assert_allclose(est.atVector(B(0)), x_kf[2:], atol=1e-6)
        if k % 10 == 9:
            np.testing.assert_allclose(solver.marginal_covariance(X(k)), P_kf[:2, :2], rtol=1e-6, atol=1e-9)
    # the window really is bounded: the first states were marginalized with the short lag
    assert solver.in_window(X(0)) == (lag_s > 80)
    assert solver.in_window(B(0))
    assert solver.timing.percentiles_ms()["p50_ms"] > 0


def test_threshold_vector_of_the_wrong_dimension_is_refused():
    solver = IncrementalSolver(IncrementalParams(relinearize_threshold={"x": [1e-3]}))   # X is 2-dimensional
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    v.insert(X(0), np.zeros(2))
    g.add(gtsam.PriorFactorVector(X(0), np.ones(2), gtsam.noiseModel.Isotropic.Sigma(2, 1.0)))
    with pytest.raises(ValueError, match="dimensionality"):
        solver.step(0.0, g, v)


def test_time_must_not_go_backwards():
    solver = IncrementalSolver()
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    v.insert(X(0), np.zeros(2))
    g.add(gtsam.PriorFactorVector(X(0), np.zeros(2), gtsam.noiseModel.Isotropic.Sigma(2, 1.0)))
    solver.step(5.0, g, v)
    with pytest.raises(ValueError, match="earlier than the previous step"):
        solver.step(4.0, gtsam.NonlinearFactorGraph(), gtsam.Values())
