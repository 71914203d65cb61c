"""`vehnav.graph.linearization_cache.cached_linearization`: the same linearization as the wrapped factor,
recomputed exactly when a variable changes, and reused bit-identically otherwise."""

import gtsam
import numpy as np

from vehnav.factors import keys as K
from vehnav.graph.linearization_cache import cached_linearization


def _counting_factor(calls):
    """A Python factor on Pose3, velocity, double and bias keys (every reader type)."""
    keys = [K.X(0), K.V(0), K.S, K.B(0)]
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.1, 0.2, 0.3]))

    def error(this, values, H):
        calls.append(1)
        T, v, s = values.atPose3(K.X(0)), values.atVector(K.V(0)), values.atDouble(K.S)
        b = values.atConstantBias(K.B(0)).vector()
        z = T.rotation().matrix().T @ v * s + np.asarray(T.translation()) + b[:3] * b[3]
        if H is not None:
            R = T.rotation().matrix()
            H[0] = np.hstack([gtsam.SO3.Hat(R.T @ v * s), R.T @ R])  # any fixed-shape blocks do
            H[1] = R.T * s
            H[2] = (R.T @ v).reshape(3, 1)
            H[3] = np.hstack([np.eye(3) * b[3], b[:3].reshape(3, 1), np.zeros((3, 2))])
        return z

    return gtsam.CustomFactor(noise, keys, error)


def _values(rng):
    v = gtsam.Values()
    v.insert(K.X(0), gtsam.Pose3(gtsam.Rot3.Expmap(rng.normal(size=3)), rng.normal(size=3)))
    v.insert(K.V(0), rng.normal(size=3))
    v.insert(K.S, 1.0 + 0.01 * rng.normal())
    v.insert(K.B(0), gtsam.imuBias.ConstantBias(rng.normal(size=3), rng.normal(size=3)))
    return v


def test_cached_linearization_same_result_recomputed_only_when_a_variable_changes():
    rng = np.random.default_rng(5)
    calls = []
    f = _counting_factor(calls)
    c = cached_linearization(f)
    v = _values(rng)
    for _ in range(3):
        A, b = c.linearize(v).jacobian()
        A0, b0 = f.linearize(v).jacobian()
        np.testing.assert_array_equal(A, A0)
        np.testing.assert_array_equal(b, b0)
    assert len(calls) == 1 + 3          # the cached factor called the wrapped one once
    np.testing.assert_allclose(c.error(v), f.error(v), rtol=1e-14)
    # any single key moved by a tiny amount (one that a tolerance compare would miss):
    # recomputed, and equal to the wrapped factor there
    moves = [
        lambda w: w.update(K.X(0), w.atPose3(K.X(0)).retract(np.r_[0.0, 0.0, 1e-15, 0.0, 0.0, 0.0])),
        lambda w: w.update(K.V(0), w.atVector(K.V(0)) + np.array([0.0, 1e-13, 0.0])),
        lambda w: w.update(K.S, np.nextafter(w.atDouble(K.S), 2.0)),
        lambda w: w.update(K.B(0), gtsam.imuBias.ConstantBias(w.atConstantBias(K.B(0)).accelerometer(),
                                                              w.atConstantBias(K.B(0)).gyroscope() + 1e-12)),
    ]
    for move in moves:
        w = gtsam.Values(v)
        move(w)
        n = len(calls)
        A, b = c.linearize(w).jacobian()
        assert len(calls) == n + 1
        A0, b0 = f.linearize(w).jacobian()
        np.testing.assert_array_equal(A, A0)
        np.testing.assert_array_equal(b, b0)
        c.linearize(w)
        assert len(calls) == n + 2      # the second call at w: from the cache


def _bilinear_factor():
    """``z = k[0] * a[1] * v - v0`` on V(0), M_BV (a) and SLIP (k): the Jacobian in each
    variable depends on the other (the slip row's roll-through-k_lat coupling)."""
    keys = [K.V(0), K.M_BV, K.SLIP, K.S]
    noise = gtsam.noiseModel.Isotropic.Sigma(1, 0.5)

    def error(this, values, H):
        v, a, k, s = values.atVector(K.V(0)), values.atVector(K.M_BV), values.atVector(K.SLIP), values.atDouble(K.S)
        z = np.array([k[0] * a[1] * v[1] * s - v[0]])
        if H is not None:
            H[0] = np.array([[-1.0, k[0] * a[1] * s, 0.0]])
            H[1] = np.array([[0.0, k[0] * v[1] * s, 0.0]])
            H[2] = np.array([[a[1] * v[1] * s, 0.0, 0.0]])
            H[3] = np.array([[k[0] * a[1] * v[1]]])
        return z

    return gtsam.CustomFactor(noise, keys, error)


def test_anchored_linearization_takes_the_jacobians_at_the_anchor():
    """Anchored at the wide keys' estimate: Jacobians there (not at theta), the residual
    shifted back to theta to first order; anchored at theta itself: the factor's own."""
    from vehnav.graph.linearization_cache import anchored_linearization

    f = _bilinear_factor()
    theta = gtsam.Values()
    theta.insert(K.V(0), np.array([0.1, 15.0, 0.0]))
    theta.insert(K.M_BV, np.array([0.0, 0.0, 0.04]))          # roll 0: the first marginalization's
    theta.insert(K.SLIP, np.array([0.0, 0.01, 0.0]))           # k_lat 0
    theta.insert(K.S, 1.0)
    est = gtsam.Values()
    est.insert(K.M_BV, np.array([0.01, -0.02, 0.044]))
    est.insert(K.SLIP, np.array([-0.0045, 0.011, 0.004]))
    est.insert(K.S, 0.985)
    A0, b0 = f.linearize(theta).jacobian()
    A1, b1 = anchored_linearization(f, _theta_only(theta)).linearize(theta).jacobian()
    np.testing.assert_allclose(A1, A0, atol=1e-14)
    np.testing.assert_allclose(b1, b0, atol=1e-14)
    A, b = anchored_linearization(f, est).linearize(theta).jacobian()
    x = gtsam.Values()
    x.insert(K.V(0), theta.atVector(K.V(0)))
    for key in (K.M_BV, K.SLIP):
        x.insert(key, est.atVector(key))
    x.insert(K.S, est.atDouble(K.S))
    Ax, bx = f.linearize(x).jacobian()
    np.testing.assert_allclose(A, Ax, atol=1e-14)                   # the roll column is k_lat v, not 0
    assert abs(A[0, 4]) > 0.1 and abs(A0[0, 4]) == 0.0
    d = np.r_[theta.atVector(K.M_BV) - est.atVector(K.M_BV), theta.atVector(K.SLIP) - est.atVector(K.SLIP),
              theta.atDouble(K.S) - est.atDouble(K.S)]
    np.testing.assert_allclose(-b, -bx + Ax[:, 3:] @ d, atol=1e-14)


def _theta_only(theta):
    """The wide keys of ``theta`` as an anchor (anchored where it already is)."""
    a = gtsam.Values()
    for key in (K.M_BV, K.SLIP):
        a.insert(key, theta.atVector(key))
    a.insert(K.S, theta.atDouble(K.S))
    return a
