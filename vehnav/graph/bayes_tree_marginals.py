"""Every variable's marginal covariance from one elimination: a top-down Bayes-tree sweep.

`gtsam.Marginals.marginalCovariance(key)` answers one key at a time (the marginal of its
clique through the cached shortcuts, ~0.9 ms per key from Python); the batch solution's
output needs all of them (30-min drive: 7199 keys, 6.4 s). `block_marginals` computes
them all in one pass over the cliques of the Bayes tree of the linearization, root first.
Each clique is a conditional ``R x_F + T x_S = d`` (frontal ``F``, separator ``S``;
unit noise after GTSAM's Cholesky/QR elimination), and the separator of a clique lies in
its parent's frontal and separator variables. With ``Sigma_SS`` taken from the parent's
joint covariance (the recursion of the sparse inverse subset, Golub & Plemmons 1980,
"Large-scale geodetic least-squares adjustment by dissection and orthogonal
decomposition", Linear Algebra Appl. 34; Kaess & Dellaert 2009, "Covariance recovery from
a square root information matrix for data association", sec. 3)::

    X = R^-1 T,   Sigma_FS = -X Sigma_SS,   Sigma_FF = R^-1 R^-T + X Sigma_SS X^T

and the clique's joint over ``F u S`` is kept until its children have used it. The
result equals the per-key queries to round-off (tests). Hand-written: GTSAM's Python
wrapper exposes the per-key and joint queries only; the cliques, their conditionals and
parents are exposed, which is all the sweep needs.

**The sweep is checked.** Covariance propagation down a deep tree (a navigation graph's
is a chain as long as the drive) can lose every digit when its root is poorly determined
(a measured case: docs/design.md, batch mode). So `block_marginals` compares the deepest
clique's first frontal key with its marginal from an elimination that ends on it (that
key's clique is then the root: ``R^-1 R^-T``, no propagation). Within
``CHECK_TOLERANCE`` the sweep stands; otherwise it is repeated on that second tree (its
root where the first tree's deepest leaf was) and checked the same way, and if that fails
too every key is asked of `gtsam.Marginals` (logged). The check costs one elimination.
"""

from __future__ import annotations

import logging

import gtsam
import numpy as np
from scipy.linalg import lapack

log = logging.getLogger(__name__)

CHECK_TOLERANCE = 1e-6   # |sweep - reference| / (sigma sigma^T), largest element, at the deepest key


def is_indeterminant(exc: BaseException) -> bool:
    """True for GTSAM's IndeterminantLinearSystemException (a RuntimeError in Python)."""
    return "ndetermin" in str(exc)


def qr_joint_covariance(linear: gtsam.GaussianFactorGraph, keys) -> np.ndarray:
    """Joint marginal covariance of ``keys`` (in that order) by QR elimination of every
    other variable: ``R`` of the marginal Bayes net, covariance ``R^-1 R^-T``. For systems
    whose Cholesky pivots fail (condition ~1e15) but whose marginal is well defined."""
    from scipy.linalg import solve_triangular

    ordering = gtsam.Ordering()
    for k in keys:
        ordering.push_back(int(k))
    R, _ = linear.marginalMultifrontalBayesNet(ordering, gtsam.EliminateQR).matrix()
    Rinv = solve_triangular(R, np.eye(R.shape[0]))
    return Rinv @ Rinv.T


def _eliminate(linear: gtsam.GaussianFactorGraph, ordering: gtsam.Ordering | None):
    """The Bayes tree of ``linear`` (COLAMD if ``ordering`` is None); by QR where Cholesky's
    pivots are too small."""
    try:
        return linear.eliminateMultifrontal(ordering) if ordering is not None else linear.eliminateMultifrontal()
    except RuntimeError as exc:
        if not is_indeterminant(exc):
            raise
        if ordering is None:
            ordering = gtsam.Ordering.ColamdGaussianFactorGraph(linear)
        return linear.eliminateMultifrontal(ordering, gtsam.EliminateQR)


def block_marginals(linear: gtsam.GaussianFactorGraph, dims: dict[int, int],
                    ordering: gtsam.Ordering | None = None) -> dict[int, np.ndarray]:
    """Marginal covariance (dim x dim, tangent space) of every key of ``linear``;
    ``dims``: key -> dimension; ``ordering``: the elimination order (COLAMD if None). The
    sweep is checked at its deepest key and redone on a second tree when it lost precision
    (module docstring)."""
    out, deep = _sweep(_eliminate(linear, ordering), dims)
    ok, tree = _check(linear, dims, out, deep)
    if ok:
        return out
    out2, deep2 = _sweep(tree, dims)
    ok2, _ = _check(linear, dims, out2, deep2)
    if ok2:
        log.info("marginal covariances: the Bayes-tree sweep lost precision at %s; repeated on a tree rooted "
                 "there", gtsam.DefaultKeyFormatter(deep))
        return out2
    log.warning("marginal covariances: the Bayes-tree sweep lost precision on two elimination orders (at %s and "
                "%s); every key asked of gtsam.Marginals (slower)", gtsam.DefaultKeyFormatter(deep),
                gtsam.DefaultKeyFormatter(deep2))
    values = gtsam.VectorValues()
    for k, n in dims.items():
        values.insert(k, np.zeros(n))
    m = gtsam.Marginals(linear, values)
    out = {}
    for k in dims:
        try:
            out[k] = m.marginalCovariance(k)
        except RuntimeError as exc:         # Cholesky's pivots too small here: this key by QR
            if not is_indeterminant(exc):
                raise
            out[k] = qr_joint_covariance(linear, [k])
    return out


def _check(linear, dims, out, key) -> tuple[bool, object]:
    """``(ok, tree)``: whether ``out[key]`` equals the marginal of ``key`` from the tree
    ``linear`` eliminates last on ``key`` (its root: ``R^-1 R^-T``, no propagation) to
    `CHECK_TOLERANCE`, every block of ``out`` finite with a positive diagonal; that tree."""
    tree = _eliminate(linear, gtsam.Ordering.ColamdConstrainedLastGaussianFactorGraph(linear, [key]))
    cond = tree[key].conditional()
    keys = list(cond.keys())
    Rinv, info = lapack.dtrtri(cond.R(), lower=0)
    if info != 0:
        return False, tree
    off = sum(dims[k] for k in keys[:keys.index(key)])
    ref = (Rinv @ Rinv.T)[off:off + dims[key], off:off + dims[key]]
    s = np.sqrt(np.diag(ref))
    diags = np.concatenate([np.diag(P) for P in out.values()])
    ok = (bool(np.all(np.isfinite(diags)) and np.all(diags > 0))
          and float(np.max(np.abs(out[key] - ref) / np.outer(s, s))) < CHECK_TOLERANCE)
    return ok, tree


def _sweep(bt, dims: dict[int, int]) -> tuple[dict[int, np.ndarray], int]:
    """Every key's marginal from the Bayes tree ``bt`` (module docstring), and the first
    frontal key of its deepest clique."""
    cliques: dict[int, object] = {}
    for key in dims:
        c = bt[key]
        cliques.setdefault(c.conditional().firstFrontalKey(), c)
    parent_of: dict[int, int | None] = {}
    children_left: dict[int, int] = {}
    for fk, c in cliques.items():
        parent_of[fk] = None if c.isRoot() else c.parent().conditional().firstFrontalKey()
        children_left[fk] = c.nrChildren()
    depth: dict[int, int] = {}

    def depth_of(fk):
        chain = []
        while fk is not None and fk not in depth:
            chain.append(fk)
            fk = parent_of[fk]
        d = -1 if fk is None else depth[fk]
        for x in reversed(chain):
            d += 1
            depth[x] = d
        return depth[chain[0]] if chain else d

    for fk in cliques:
        depth_of(fk)
    deepest = max(cliques, key=depth.__getitem__)
    joint: dict[int, tuple[dict[int, slice], np.ndarray]] = {}
    out: dict[int, np.ndarray] = {}
    for fk in sorted(cliques, key=depth.__getitem__):
        cond = cliques[fk].conditional()
        keys = list(cond.keys())
        R = cond.R()
        nf = R.shape[0]
        model = cond.get_model()
        if model is not None and not np.allclose(model.sigmas(), 1.0):
            raise ValueError("block_marginals: a conditional with a non-unit noise model")
        off, start, n_front = 0, {}, 0
        for k in keys:
            start[k] = off
            off += dims[k]
            if off <= nf:
                n_front += 1
        # LAPACK's triangular inverse (scipy's solve_triangular took ~2 ms per 9x9 here)
        Rinv, info = lapack.dtrtri(R, lower=0)
        if info != 0:
            raise np.linalg.LinAlgError(f"block_marginals: singular conditional (dtrtri info {info})")
        par = parent_of[fk]
        sep = keys[n_front:]
        keep = children_left[fk] > 0          # a leaf needs its frontal block only
        cov = np.empty((off, off) if keep else (nf, nf))
        if sep:
            p_start, p_cov = joint[par]
            idx = np.array([i for k in sep for i in range(p_start[k], p_start[k] + dims[k])])
            S_ss = p_cov[np.ix_(idx, idx)]
            X = Rinv @ cond.S()
            S_fs = -X @ S_ss
            cov[:nf, :nf] = Rinv @ Rinv.T - S_fs @ X.T
            if keep:
                cov[:nf, nf:] = S_fs
                cov[nf:, :nf] = S_fs.T
                cov[nf:, nf:] = S_ss
        else:
            cov[:nf, :nf] = Rinv @ Rinv.T
        for k in keys[:n_front]:
            a = start[k]
            P = cov[a:a + dims[k], a:a + dims[k]]
            out[k] = 0.5 * (P + P.T)
        if keep:
            joint[fk] = (start, cov)
        if par is not None:
            children_left[par] -= 1
            if children_left[par] == 0:
                del joint[par]
    return out, deepest


__all__ = ["block_marginals"]
