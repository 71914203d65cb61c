"""Batch smoothing: a damped Levenberg-Marquardt loop driven from Python.

Why not GTSAM's own optimizer: inside GTSAM's optimizers every Python `CustomFactor`
callback receives a full copy of the optimizer's `Values`, which makes an iteration
quadratic in the drive length (docs/gtsam-notes.md, section 1). Here the
`Values` is owned by Python and only handed to ``graph.linearize(values)`` /
``graph.error(values)``, which pass it by reference, so a Python factor costs the same
at 100 or 100,000 variables. The linear algebra stays native: the damped
`GaussianFactorGraph` is eliminated by GTSAM's multifrontal solver with a COLAMD
ordering computed once.

Factor blocks (``optimize(..., blocks=)``, `factor_blocks`): the vehicle factors (WSS,
GL/YRS; `vehnav.factors.vehicle_block.VehicleBlock`) and the per-epoch DD factors
(`vehnav.factors.gnss_dd_block.DDBlock`) are linearized all at once in numpy instead of
one Python callback each (~200 us of 3x3 arithmetic per vehicle factor, ~100 us per DD
epoch); replay factors with the originals' keys and noise models take their places in
the graph that is linearized, so the linear system, the accept test's ``F`` and the final
linearization (marginals, LAMBDA) are those of the CustomFactors (tested to 1e-9).
Each node's vehicle replays are merged into one factor (`VehicleBlock.solve_replacements`;
a block may map an index to None, covered by the merged factor at another index); the
damping priors come in groups of up to three keys that share a factor (`_damping_groups`:
the same ``lam I``). What this saved: docs/design.md, section "Batch smoother".

Algorithm (Nielsen's damping update, the gain ratio of Madsen, Nielsen & Tingleff,
"Methods for non-linear least squares problems", 2004, sec. 3.2): at ``x`` solve
``min_d ||A d - b||^2 + lambda ||D d||^2`` (``D = I``, or the square root of the
Gauss-Newton Hessian's diagonal with ``diagonal_damping``); accept ``x' = retract(x, d)``
when the gain ratio ``rho = (F(x) - F(x')) / (L(0) - L(d)) > 0`` and set
``lambda *= max(1/3, 1 - (2 rho - 1)^3)``, ``nu = 2``; otherwise ``lambda *= nu``,
``nu *= 2``. ``F`` is GTSAM's error (half the sum of squared whitened residuals), ``L``
the linear model's. Stops when the relative or absolute decrease of ``F`` falls below
the tolerances, when the step is negligible, or at ``max_iterations``.

Convergence: with the vehicle factors the problem is a large-residual one (Madsen, Nielsen
& Tingleff sec. 3.4): ``J^T J`` over-estimates the curvature along weakly observed
misalignment directions, and LM converges only linearly there (``rho`` well above 1 at
every step). The measurements, and what was tried: docs/design.md, section "Batch smoother".

Anderson acceleration (``LMParams.accel_depth``, default 3; Walker & Ni 2011): after an
accepted Gauss-Newton step with ``rho > accel_rho`` (the signature of that regime; near a
small-residual minimum ``rho ~ 1`` and it is never tried), the next trial point is the
Anderson extrapolation of the last steps (`_Anderson`), which captures the slow
direction(s) from successive steps. It is linearized as the plain trial point would be and
accepted only when it decreases ``F`` at least by the Gauss-Newton model's predicted
decrease; otherwise its history is dropped and the plain LM trial follows (one extra
linearization). The optimum is the same (the test is ``F`` itself; the stopping tests
unchanged), reached in fewer iterations (docs/design.md, section "Batch smoother"). No
library fits: GTSAM's optimizers cannot run here (the `Values` copies above) and scipy's
least-squares solvers are dense or lack the manifold retraction.

Lambda ladder: when lambda must climb by orders of magnitude before a step is accepted,
the first rungs of Nielsen's doubling leave the step unchanged (the damping is negligible
against the curvature), each costing an error evaluation; so a rejected trial whose model
decrease equals the previous trial's to 1e-3 raises lambda 100x at once (docs/design.md,
section "Batch smoother").

Marginal covariances come from the Bayes tree of the final linearization: every key's
in one sweep over the cliques (`vehnav.graph.bayes_tree_marginals`), joint ones from
`gtsam.Marginals` on the linear graph; no dense inverse.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import gtsam
import numpy as np

log = logging.getLogger(__name__)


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
    # Anderson acceleration of the accepted steps (module docstring); 0 turns it off
    accel_depth: int = 3
    accel_rho: float = 1.25          # try it after a Gauss-Newton step with rho above this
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
    accelerated: int = 0                                  # accepted Anderson-accelerated steps


def _damping_groups(graph: gtsam.NonlinearFactorGraph, keys_dims) -> list[list[tuple[int, int]]]:
    """The variables in groups of up to three keys that share a factor of ``graph`` (so a
    damping factor on a group adds no coupling the graph does not have); Python's
    `gtsam.JacobianFactor` takes at most three keys. First the keys of one factor with the
    same symbol index (e.g. ``X(k), V(k), B(k)`` of the IMU factor from k), largest sets
    first; then the remaining keys of each factor together; the rest alone."""
    dims = dict(keys_dims)
    factor_keys = [[k for k in graph.at(i).keys() if k in dims] for i in range(graph.size())
                   if graph.at(i) is not None]
    cands = []
    index_mask = (1 << 56) - 1                     # a gtsam.Symbol's index: the low 7 bytes
    for keys in factor_keys:
        by_index: dict[int, list[int]] = {}
        for k in keys:
            by_index.setdefault(k & index_mask, []).append(k)
        for ks in by_index.values():
            cands += [ks[j:j + 3] for j in range(0, len(ks), 3)]
    taken: set[int] = set()
    groups = []
    for grp in sorted(cands, key=len, reverse=True):
        if len(grp) > 1 and not taken.intersection(grp):
            taken.update(grp)
            groups.append([(k, dims[k]) for k in grp])
    for keys in factor_keys:
        free = [k for k in keys if k not in taken]
        for j in range(0, len(free), 3):
            grp = free[j:j + 3]
            taken.update(grp)
            groups.append([(k, dims[k]) for k in grp])
    groups += [[(k, d)] for k, d in keys_dims if k not in taken]
    return groups


def _damping_graph_grouped(groups, lam: float) -> gtsam.GaussianFactorGraph:
    """`_damping_graph` with ``D = I`` as one factor per group of `_damping_groups`: the
    same ``lam I`` on every variable (the zero off-diagonal blocks are exact), a third of
    the factors to build per trial (30-min drive: ~9000 -> ~3600, ~35 ms saved per trial)."""
    g = gtsam.GaussianFactorGraph()
    shared: dict[tuple, tuple] = {}
    for grp in groups:
        sig = tuple(d for _, d in grp)
        if sig not in shared:
            n = sum(sig)
            eye, mats, off = np.eye(n), [], 0
            for d in sig:
                mats.append(np.ascontiguousarray(eye[:, off:off + d]))
                off += d
            shared[sig] = (mats, np.zeros(n), gtsam.noiseModel.Isotropic.Precision(n, lam))
        mats, b, model = shared[sig]
        if len(grp) == 1:
            g.add(gtsam.JacobianFactor(grp[0][0], mats[0], b, model))
        elif len(grp) == 2:
            g.add(gtsam.JacobianFactor(grp[0][0], mats[0], grp[1][0], mats[1], b, model))
        else:
            g.add(gtsam.JacobianFactor(grp[0][0], mats[0], grp[1][0], mats[1], grp[2][0], mats[2], b, model))
    return g


def _damping_graph(keys_dims: list[tuple[int, int]], lam: float, diag: dict[int, np.ndarray] | None):
    """Prior factors ``sqrt(lam) D d = 0`` on every variable (added to the linear graph).
    With ``D = I`` the factors share one identity matrix and one isotropic noise model of
    precision ``lam`` per dimension (no per-key matrices)."""
    g = gtsam.GaussianFactorGraph()
    if diag is None:
        shared = {}
        for key, dim in keys_dims:
            if dim not in shared:
                shared[dim] = (np.eye(dim), np.zeros(dim), gtsam.noiseModel.Isotropic.Precision(dim, lam))
            A, b, model = shared[dim]
            g.add(gtsam.JacobianFactor(key, A, b, model))
        return g
    unit = {}
    for key, dim in keys_dims:
        if dim not in unit:
            unit[dim] = (np.zeros(dim), gtsam.noiseModel.Unit.Create(dim))
        A = np.diag(np.sqrt(lam * np.maximum(diag[key], 1e-12)))
        g.add(gtsam.JacobianFactor(key, A, unit[dim][0], unit[dim][1]))
    return g


def _hessian_diagonal(linear: gtsam.GaussianFactorGraph, keys_dims) -> dict[int, np.ndarray]:
    """Diagonal of the Gauss-Newton Hessian ``A^T A`` per key, from GTSAM's sparse
    (whitened) Jacobian of the whole linear graph: column sums of squares. The columns
    follow the keys in ascending order (GTSAM's natural ordering), the last is ``b``.
    (Factor by factor through ``jacobian()`` it took ~1.3 s per call on the 30-min drive;
    the tests keep that as the reference.)"""
    dims = dict(keys_dims)
    in_graph = sorted(linear.keys())          # the columns: keys with a factor, ascending
    ijs = linear.sparseJacobian_()
    n = sum(dims[k] for k in in_graph)
    cols = ijs[1].astype(np.int64) - 1
    keep = cols < n
    diag = np.bincount(cols[keep], weights=ijs[2][keep] ** 2, minlength=n)
    out, off = {key: np.zeros(dim) for key, dim in keys_dims}, 0
    for key in in_graph:
        out[key] = diag[off:off + dims[key]]
        off += dims[key]
    return out


def _linear_error(linear: gtsam.GaussianFactorGraph, values: gtsam.Values) -> float:
    """F at the linearization point: the linear graph's error at delta = 0."""
    return float(linear.error(values.zeroVectors()))


def _keys_dims(values: gtsam.Values) -> list[tuple[int, int]]:
    zero = values.zeroVectors()
    return [(k, zero.at(k).size) for k in values.keys()]


class _Anderson:
    """Anderson acceleration (type II, Walker & Ni 2011, "Anderson acceleration for
    fixed-point iterations", SIAM J. Numer. Anal. 49(4)) of the fixed-point map
    ``x -> retract(x, f(x))``, ``f`` the Gauss-Newton step: from the last ``depth`` steps
    ``s_j`` and step changes ``f_{j+1} - f_j``, the combination minimizing the
    (Hessian-diagonal scaled) norm of the extrapolated step. Tangent vectors of successive
    iterates are combined as if in one chart (the iterates move by a few milliradians;
    the result is only a trial point, accepted on the true ``F``)."""

    def __init__(self, depth: int):
        self.depth = depth
        self.f: list[np.ndarray] = []     # Gauss-Newton step at each accepted iterate
        self.s: list[np.ndarray] = []     # the step taken from it

    def reset(self) -> None:
        self.f.clear()
        self.s.clear()

    def push(self, f: np.ndarray, s: np.ndarray) -> None:
        self.f.append(f)
        self.s.append(s)
        del self.f[:-(self.depth + 1)], self.s[:-(self.depth + 1)]

    def step(self, f: np.ndarray, w: np.ndarray) -> np.ndarray | None:
        if not self.f:
            return None
        fs = self.f[-self.depth:] + [f]
        dF = np.column_stack([fs[j + 1] - fs[j] for j in range(len(fs) - 1)])
        dX = np.column_stack(self.s[-self.depth:])
        gamma = np.linalg.lstsq(w[:, None] * dF, w * f, rcond=1e-10)[0]
        d = f - (dX + dF) @ gamma
        if not np.all(np.isfinite(d)) or np.linalg.norm(w * d) > 20.0 * np.linalg.norm(w * f):
            return None
        return d


def _to_vector_values(x: np.ndarray, keys_dims) -> gtsam.VectorValues:
    out = gtsam.VectorValues()
    i = 0
    for key, dim in keys_dims:
        out.insert(key, x[i:i + dim])
        i += dim
    return out


def _evaluators(graph: gtsam.NonlinearFactorGraph, blocks):
    """``(linearize, error)`` of ``graph`` with the factors of ``blocks`` (objects with
    ``solve_replacements()``, ``prepare``, ``release``, ``error``: e.g.
    `vehnav.factors.vehicle_block.VehicleBlock`) evaluated by them: their replay factors
    take the originals' places (same factor order), the rest is GTSAM's."""
    if blocks is None:
        return graph.linearize, graph.error
    blocks = list(blocks) if isinstance(blocks, (list, tuple)) else [blocks]
    rep: dict[int, object] = {}
    for blk in blocks:
        # merged replays where the block has them (None: covered by another index's factor)
        rep.update(blk.solve_replacements())
    if any(not 0 <= i < graph.size() for i in rep):
        raise ValueError("optimize: a block replaces a factor index outside the graph")
    solve, native = gtsam.NonlinearFactorGraph(), gtsam.NonlinearFactorGraph()
    for i in range(graph.size()):
        f = graph.at(i)
        if f is None:
            continue
        if i in rep:
            if rep[i] is not None:
                solve.add(rep[i])
        else:
            solve.add(f)
            native.add(f)

    def linearize(values):
        for blk in blocks:
            blk.prepare(values)
        try:
            return solve.linearize(values)
        finally:
            for blk in blocks:
                blk.release()

    def error(values):
        return float(native.error(values)) + sum(blk.error(values) for blk in blocks)

    return linearize, error


@dataclass
class _LMState:
    """`optimize`'s moving parts: iterate, F, linearization, damping, Anderson memory and counters."""

    values: gtsam.Values
    err: float
    linear: gtsam.GaussianFactorGraph
    lam: float
    nu: float
    acc: _Anderson | None
    history: list
    n_lin: int = 1
    try_accel: bool = False
    scale: np.ndarray | None = None
    n_accel: int = 0


def _anderson_trial(s: _LMState, f, model_decrease, it, p: LMParams, kd, graph_linearize):
    """Anderson trial of step ``f``: ``(step, decrease)``, ``s`` moved, if it beats the GN model; else None."""
    if s.scale is None:
        hd = _hessian_diagonal(s.linear, kd)
        s.scale = np.sqrt(np.maximum(np.concatenate([hd[k] for k, _ in kd]), 1e-300))
    d_acc = s.acc.step(f, s.scale)
    if d_acc is not None and model_decrease > 0:
        cand = s.values.retract(_to_vector_values(d_acc, kd))
        cand_linear = graph_linearize(cand)
        s.n_lin += 1
        cand_err = _linear_error(cand_linear, cand)
        if p.verbose:
            print(f"  it {it:3d} accelerated F {s.err:.6e} -> {cand_err:.6e} "
                  f"(Gauss-Newton model: -{model_decrease:.3e})")
        # accepted when it decreases F at least as much as the GN model promises
        if s.err - cand_err >= model_decrease:
            s.n_accel += 1
            step = float(np.max(np.abs(d_acc)))
            decrease = s.err - cand_err
            s.acc.push(f, d_acc)
            s.lam = max(s.lam / 3.0, 1e-20)
            s.nu = 2.0
            s.values, s.err, s.linear = cand, cand_err, cand_linear
            s.history.append(s.err)
            return step, decrease
    return None


def _lm_iteration(s: _LMState, it, p: LMParams, ordering, kd, groups, n_dim, graph_linearize, graph_error):
    """One LM iteration on ``s`` in place: ``(True, step, decrease)``, or ``(False, None, None)``."""
    diag = _hessian_diagonal(s.linear, kd) if p.diagonal_damping else None
    l0 = s.err
    prev_md = None
    for trial in range(p.max_inner):
        damped = s.linear.clone()
        damped.push_back(_damping_graph(kd, s.lam, diag) if diag is not None
                         else _damping_graph_grouped(groups, s.lam))
        try:
            delta = damped.optimize(ordering)
        except RuntimeError:
            s.lam *= s.nu
            s.nu *= 2.0
            continue
        model_decrease = l0 - s.linear.error(delta)
        f = delta.vector() if s.acc is not None and trial == 0 else None
        if f is not None and f.size != n_dim:
            s.acc, f = None, None                     # a key without a step: no acceleration
        if f is not None and s.try_accel:
            hit = _anderson_trial(s, f, model_decrease, it, p, kd, graph_linearize)
            if hit is not None:
                return (True, *hit)
            s.acc.reset()
            s.try_accel = False
        new_values = s.values.retract(delta)
        if trial == 0:
            new_linear = graph_linearize(new_values)
            s.n_lin += 1
            new_err = _linear_error(new_linear, new_values)
        else:
            new_linear = None
            new_err = graph_error(new_values)
        rho = (s.err - new_err) / model_decrease if model_decrease > 0 else -1.0
        if p.verbose:
            print(f"  it {it:3d} lambda {s.lam:9.2e} F {s.err:.6e} -> {new_err:.6e} rho {rho:+.3f}")
        if rho > 0:
            step = float(np.max(np.abs(delta.vector()))) if delta.size() else 0.0
            s.lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            s.nu = 2.0
            decrease = s.err - new_err
            if s.acc is not None:
                if f is not None:
                    s.acc.push(f, f)
                    s.try_accel = rho > p.accel_rho
                else:
                    s.acc.reset()
                    s.try_accel = False
            if new_linear is None:
                new_linear = graph_linearize(new_values)
                s.n_lin += 1
            s.values, s.err, s.linear = new_values, new_err, new_linear
            s.history.append(s.err)
            return True, step, decrease
        # a rejected trial whose model decrease is that of the previous trial to 1e-3: lambda
        # is still negligible against the curvature, so raise it 100x at once (Nielsen's
        # doubling ladder spent 5 of 9 trials, each an error evaluation, on the 30-min
        # drive's strategy 3 at such lambdas); the accepted point is unchanged in kind
        if prev_md is not None and abs(model_decrease - prev_md) <= 1e-3 * abs(prev_md):
            s.lam *= 100.0
        prev_md = model_decrease
        s.lam *= s.nu
        s.nu *= 2.0
        if s.lam > p.lambda_max:
            break
    return False, None, None


def _stop_reason(p: LMParams, err, decrease, prev_err, step):
    """Why LM stops after an accepted step, or None to go on."""
    if err <= p.absolute_error_tol:
        return "absolute error tolerance"
    if decrease <= p.relative_error_tol * max(prev_err, 1e-300):
        return "relative decrease tolerance"
    if step <= p.step_tol:
        return "step tolerance"
    return None


def optimize(graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values,
             params: LMParams | None = None, ordering: gtsam.Ordering | None = None, blocks=None) -> LMResult:
    """Damped LM from ``initial``; returns the optimum (a new `Values`) and diagnostics.
    ``blocks``: factor blocks linearized vectorized in place of the graph's factors they
    cover (`vehnav.graph.vehicle.VehicleFactors.block`; same residuals, Jacobians and noise
    models, so the same optimum); the elimination ordering is still that of ``graph``."""
    p = params or LMParams()
    t_start = time.perf_counter()
    values = gtsam.Values(initial)
    if ordering is None:
        ordering = gtsam.Ordering.ColamdNonlinearFactorGraph(graph)
    graph_linearize, graph_error = _evaluators(graph, blocks)
    kd = _keys_dims(values)
    groups = _damping_groups(graph, kd)
    n_dim = sum(d for _, d in kd)
    # F from the linearization: for Gaussian noise models the linear graph's error at
    # delta = 0 is F(x) (0.5 |whitened residual|^2). The first trial point of each
    # iteration is linearized rather than only evaluated, so an accepted step (the usual
    # case) brings its own linearization for the next iteration: one evaluation of the
    # Python factors per iteration instead of two. Further trials of an iteration (lambda
    # raised after a rejection) evaluate the error only.
    linear = graph_linearize(values)
    err = _linear_error(linear, values)
    err0 = err
    s = _LMState(values=values, err=err, linear=linear, lam=p.lambda_initial, nu=2.0,
                 acc=_Anderson(p.accel_depth) if p.accel_depth > 0 else None, history=[err])
    reason, converged = "max_iterations", False
    it = 0
    while it < p.max_iterations:
        it += 1
        accepted, step, decrease = _lm_iteration(s, it, p, ordering, kd, groups, n_dim, graph_linearize,
                                                 graph_error)
        if not accepted:
            reason, converged = "no decrease (lambda exhausted): at a minimum to round-off", True
            break
        stop = _stop_reason(p, s.err, decrease, s.history[-2], step)
        if stop is not None:
            reason, converged = stop, True
            break
    final_linear = s.linear        # linearized at the returned values
    if not converged:
        log.warning("Levenberg-Marquardt stopped at max_iterations = %d before converging (F %.6g, last relative "
                    "decrease %.2g): the solution is not the optimum; raise [estimator.batch] max_iterations",
                    p.max_iterations, s.err, (s.history[-2] - s.err) / max(abs(s.history[-2]), 1e-300)
                    if len(s.history) > 1 else float("nan"))
    return LMResult(values=s.values, error=s.err, initial_error=err0, iterations=it, converged=converged,
                    reason=reason, history=s.history, linearizations=s.n_lin,
                    time_s=time.perf_counter() - t_start, linear=final_linear, accelerated=s.n_accel)


class MarginalCovariances:
    """Marginal covariances (tangent space of each variable) from the Bayes tree of a
    linearization; no dense inverse of the information. ``cov`` / ``sigma`` of single
    keys come from one top-down sweep over the cliques computing every key's marginal
    at the first query (`vehnav.graph.bayes_tree_marginals.block_marginals`: 30-min
    drive, 7199 keys, 6.4 s of per-key `gtsam.Marginals` queries -> ~1 s; equal to
    round-off, tests); ``per_key=True`` keeps GTSAM's per-key queries. ``joint`` always
    asks `gtsam.Marginals` (built on first use)."""

    def __init__(self, linear: gtsam.GaussianFactorGraph, values: gtsam.Values, per_key: bool = False):
        self._linear, self._values = linear, values
        self._m = None
        self._blocks: dict[int, np.ndarray] | None = None
        self._per_key = per_key

    def _marginals(self) -> gtsam.Marginals:
        if self._m is None:
            self._m = gtsam.Marginals(self._linear, self._values)
        return self._m

    def cov(self, key: int) -> np.ndarray:
        if self._per_key:
            return self._marginals().marginalCovariance(key)
        if self._blocks is None:
            from vehnav.graph.bayes_tree_marginals import block_marginals

            self._blocks = block_marginals(self._linear, dict(_keys_dims(self._values)))
        return self._blocks[key]

    def sigma(self, key: int) -> np.ndarray:
        return np.sqrt(np.diag(self.cov(key)))

    def joint(self, keys: list[int]) -> np.ndarray:
        """Joint marginal covariance of several keys, blocks in the order given: GTSAM's
        `gtsam.Marginals` (Cholesky); where that finds the system indeterminate, the same
        marginal by QR elimination (`vehnav.graph.bayes_tree_marginals.qr_joint_covariance`;
        a drive that never moves: docs/design.md, "A drive that never moves")."""
        from vehnav.graph.bayes_tree_marginals import is_indeterminant, qr_joint_covariance

        kv = gtsam.KeyVector(keys)
        try:
            return self._marginals().jointMarginalCovariance(kv).fullMatrix()
        except RuntimeError as exc:
            if not is_indeterminant(exc):
                raise
            return qr_joint_covariance(self._linear, keys)


def marginals(result: LMResult, per_key: bool = False) -> MarginalCovariances:
    """Marginals at the LM solution (reuses its final linearization)."""
    lin = result.linear if result.linear is not None else None
    if lin is None:
        raise ValueError("result has no final linearization")
    return MarginalCovariances(lin, result.values, per_key=per_key)


def factor_blocks(builder, vectorized: bool = True):
    """The ``blocks`` argument of `optimize` for a builder's graph: its vehicle factors
    (`vehnav.factors.vehicle_block.VehicleBlock`) and its per-epoch DD factors
    (`vehnav.factors.gnss_dd_block.DDBlock`), built anew (call after any refresh of the
    factors); None with ``vectorized=False`` (GTSAM linearizes the CustomFactors) or when
    the graph has neither."""
    if not vectorized:
        return None
    from vehnav.factors.gnss_dd_block import DDBlock

    blocks = []
    vf = getattr(builder, "vehicle_factors", None)
    if vf is not None and vf.specs:
        blocks.append(vf.block())
    dd = getattr(builder, "dd_models", None)
    if dd:
        blocks.append(DDBlock([(i, m, f) for i, (m, f) in sorted(dd.items())]))
    return blocks or None


def smooth(builder, params: LMParams | None = None, recompensations: int = 1, initial=None,
           vectorized: bool = True) -> LMResult:
    """Batch smoothing of a `vehnav.graph.builder.GraphBuilder`'s graph: LM from its
    initial values (or ``initial``), then ``recompensations`` times: rebuild the IMU
    compensation about the solution (`GraphBuilder.recompensate_imu`) and re-solve.
    ``vectorized``: the vehicle and DD factors through `factor_blocks` (the same optimum)."""
    res = optimize(builder.graph, builder.initial if initial is None else initial, params,
                   blocks=factor_blocks(builder, vectorized))
    for _ in range(recompensations):
        builder.recompensate_imu(res.values)
        res2 = optimize(builder.graph, res.values, params, blocks=factor_blocks(builder, vectorized))
        res2.initial_error = res.initial_error
        res2.iterations += res.iterations
        res2.time_s += res.time_s
        res = res2
    return res
