"""Batch smoothing: a damped Levenberg-Marquardt loop driven from Python.

Why not GTSAM's own optimizer: inside GTSAM's optimizers every Python `CustomFactor`
callback receives a full copy of the optimizer's `Values`, which makes an iteration
quadratic in the drive length (measured, ``/work/shared/NOTES-gtsam.md``). Here the
`Values` is owned by Python and only handed to ``graph.linearize(values)`` /
``graph.error(values)``, which pass it by reference, so a Python factor costs the same
at 100 or 100,000 variables. The linear algebra stays native: the damped
`GaussianFactorGraph` is eliminated by GTSAM's multifrontal solver with a COLAMD
ordering computed once.

Algorithm (Nielsen's damping update, the gain ratio of Madsen, Nielsen & Tingleff,
"Methods for non-linear least squares problems", 2004, sec. 3.2): at ``x`` solve
``min_d ||A d - b||^2 + lambda ||D d||^2`` (``D = I``, or the square root of the
Gauss-Newton Hessian's diagonal with ``diagonal_damping``); accept ``x' = retract(x, d)``
when the gain ratio ``rho = (F(x) - F(x')) / (L(0) - L(d)) > 0`` and set
``lambda *= max(1/3, 1 - (2 rho - 1)^3)``, ``nu = 2``; otherwise ``lambda *= nu``,
``nu *= 2``. ``F`` is GTSAM's error (half the sum of squared whitened residuals), ``L``
the linear model's. Stops when the relative or absolute decrease of ``F`` falls below
the tolerances, when the step is negligible, or at ``max_iterations``.

Convergence (measured on the simulated paper drive's first 560 s, strategy 4): with the
vehicle factors LM converges only linearly, ``rho ~ 1.9`` at every step and ``lambda -> 0``
(44 iterations, F approaching its minimum by a constant factor 0.78 per step; the
factors' Jacobians agree with central differences to 1e-9). That is the large-residual
case (Madsen, Nielsen & Tingleff sec. 3.4): ``J^T J`` over-estimates the curvature along a
direction where the residuals' second derivatives cancel most of it. The direction is
mostly ``M_BV``'s second and third angles (steps of 0.034 and 0.035 rad at iteration 15,
shrinking by ~0.9 per iteration), with the positions of the nodes near the drive's end:
a weakly observed misalignment, so where LM stops along it matters. Tried and not kept:
a line search to ``alpha = 1 / (2 - rho)`` along accepted steps (the minimum of the
quadratic through ``F(0)``, the model's slope and ``F(1)``) cut the iterations from 44 to
28 but not the time (the steps alternate between two modes; the extra error evaluations
cost what the iterations saved). The relative-decrease test therefore stops short of the
minimum along that direction; tighter tolerances cost iterations at this rate.

Marginal covariances come from the Bayes tree of the final linearization
(`gtsam.Marginals` on the linear graph), key by key: no dense inverse.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import gtsam
import numpy as np


@dataclass
class LMParams:
    lambda_initial: float = 1e-5
    lambda_max: float = 1e10
    max_iterations: int = 50
    relative_error_tol: float = 1e-10
    absolute_error_tol: float = 1e-12
    step_tol: float = 1e-12          # stop when max |delta| (tangent units) is below this
    diagonal_damping: bool = False
    max_inner: int = 20              # lambda increases tried per iteration before giving up
    verbose: bool = False


@dataclass
class LMResult:
    values: gtsam.Values
    error: float                     # final F = 0.5 * sum of squared whitened residuals
    initial_error: float
    iterations: int
    converged: bool
    reason: str
    history: list[float] = field(default_factory=list)   # F after each accepted step
    linearizations: int = 0
    time_s: float = 0.0
    linear: gtsam.GaussianFactorGraph | None = None       # linearization at the solution


def _damping_graph(keys_dims: list[tuple[int, int]], lam: float, diag: dict[int, np.ndarray] | None):
    """Prior factors ``sqrt(lam) D d = 0`` on every variable (added to the linear graph)."""
    g = gtsam.GaussianFactorGraph()
    unit = {}
    for key, dim in keys_dims:
        if dim not in unit:
            unit[dim] = gtsam.noiseModel.Unit.Create(dim)
        if diag is None:
            A = np.sqrt(lam) * np.eye(dim)
        else:
            A = np.diag(np.sqrt(lam * np.maximum(diag[key], 1e-12)))
        g.add(gtsam.JacobianFactor(key, A, np.zeros(dim), unit[dim]))
    return g


def _hessian_diagonal(linear: gtsam.GaussianFactorGraph, keys_dims) -> dict[int, np.ndarray]:
    out = {key: np.zeros(dim) for key, dim in keys_dims}
    for i in range(linear.size()):
        f = linear.at(i)
        if f is None:
            continue
        A, _ = f.jacobian()
        col = 0
        for key in f.keys():
            dim = out[key].size
            out[key] += np.sum(A[:, col:col + dim] ** 2, axis=0)
            col += dim
    return out


def _linear_error(linear: gtsam.GaussianFactorGraph, values: gtsam.Values) -> float:
    """F at the linearization point: the linear graph's error at delta = 0."""
    return float(linear.error(values.zeroVectors()))


def _keys_dims(values: gtsam.Values) -> list[tuple[int, int]]:
    zero = values.zeroVectors()
    return [(k, zero.at(k).size) for k in values.keys()]


def optimize(graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values,
             params: LMParams | None = None, ordering: gtsam.Ordering | None = None) -> LMResult:
    """Damped LM from ``initial``; returns the optimum (a new `Values`) and diagnostics."""
    p = params or LMParams()
    t_start = time.perf_counter()
    values = gtsam.Values(initial)
    if ordering is None:
        ordering = gtsam.Ordering.ColamdNonlinearFactorGraph(graph)
    kd = _keys_dims(values)
    lam, nu = p.lambda_initial, 2.0
    # F from the linearization: for Gaussian noise models the linear graph's error at
    # delta = 0 is F(x) (0.5 |whitened residual|^2). The first trial point of each
    # iteration is linearized rather than only evaluated, so an accepted step (the usual
    # case) brings its own linearization for the next iteration: one evaluation of the
    # Python factors per iteration instead of two. Further trials of an iteration (lambda
    # raised after a rejection) evaluate the error only.
    linear = graph.linearize(values)
    n_lin = 1
    err = _linear_error(linear, values)
    err0 = err
    history = [err]
    reason, converged = "max_iterations", False
    it = 0
    while it < p.max_iterations:
        it += 1
        diag = _hessian_diagonal(linear, kd) if p.diagonal_damping else None
        l0 = err
        accepted = False
        for trial in range(p.max_inner):
            damped = linear.clone()
            damped.push_back(_damping_graph(kd, lam, diag))
            try:
                delta = damped.optimize(ordering)
            except RuntimeError:
                lam *= nu
                nu *= 2.0
                continue
            model_decrease = l0 - linear.error(delta)
            new_values = values.retract(delta)
            if trial == 0:
                new_linear = graph.linearize(new_values)
                n_lin += 1
                new_err = _linear_error(new_linear, new_values)
            else:
                new_linear = None
                new_err = graph.error(new_values)
            rho = (err - new_err) / model_decrease if model_decrease > 0 else -1.0
            if p.verbose:
                print(f"  it {it:3d} lambda {lam:9.2e} F {err:.6e} -> {new_err:.6e} rho {rho:+.3f}")
            if rho > 0:
                accepted = True
                step = float(np.max(np.abs(delta.vector()))) if delta.size() else 0.0
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                decrease = err - new_err
                if new_linear is None:
                    new_linear = graph.linearize(new_values)
                    n_lin += 1
                values, err, linear = new_values, new_err, new_linear
                history.append(err)
                break
            lam *= nu
            nu *= 2.0
            if lam > p.lambda_max:
                break
        if not accepted:
            reason, converged = "no decrease (lambda exhausted): at a minimum to round-off", True
            break
        if err <= p.absolute_error_tol:
            reason, converged = "absolute error tolerance", True
            break
        if decrease <= p.relative_error_tol * max(history[-2], 1e-300):
            reason, converged = "relative decrease tolerance", True
            break
        if step <= p.step_tol:
            reason, converged = "step tolerance", True
            break
    final_linear = linear          # linearized at the returned values
    return LMResult(values=values, error=err, initial_error=err0, iterations=it, converged=converged,
                    reason=reason, history=history, linearizations=n_lin,
                    time_s=time.perf_counter() - t_start, linear=final_linear)


class MarginalCovariances:
    """Marginal covariances (tangent space of each variable) from the Bayes tree of a
    linearization, computed per key on demand; no dense inverse of the information."""

    def __init__(self, linear: gtsam.GaussianFactorGraph, values: gtsam.Values):
        self._m = gtsam.Marginals(linear, values)

    def cov(self, key: int) -> np.ndarray:
        return self._m.marginalCovariance(key)

    def sigma(self, key: int) -> np.ndarray:
        return np.sqrt(np.diag(self._m.marginalCovariance(key)))

    def joint(self, keys: list[int]) -> np.ndarray:
        """Joint marginal covariance of several keys, blocks in the order given."""
        kv = gtsam.KeyVector(keys)
        return self._m.jointMarginalCovariance(kv).fullMatrix()


def marginals(result: LMResult) -> MarginalCovariances:
    """Marginals at the LM solution (reuses its final linearization)."""
    lin = result.linear if result.linear is not None else None
    if lin is None:
        raise ValueError("result has no final linearization")
    return MarginalCovariances(lin, result.values)


def smooth(builder, params: LMParams | None = None, recompensations: int = 1, initial=None) -> LMResult:
    """Batch smoothing of a `vehnav.graph.builder.GraphBuilder`'s graph: LM from its
    initial values (or ``initial``), then ``recompensations`` times: rebuild the IMU
    compensation about the solution (`GraphBuilder.recompensate_imu`) and re-solve."""
    res = optimize(builder.graph, builder.initial if initial is None else initial, params)
    for _ in range(recompensations):
        builder.recompensate_imu(res.values)
        res2 = optimize(builder.graph, res.values, params)
        res2.initial_error = res.initial_error
        res2.iterations += res.iterations
        res2.time_s += res.time_s
        res = res2
    return res
