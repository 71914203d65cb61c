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
"""

from __future__ import annotations

import gtsam
import numpy as np
from scipy.linalg import lapack


def block_marginals(linear: gtsam.GaussianFactorGraph, dims: dict[int, int],
                    ordering: gtsam.Ordering | None = None) -> dict[int, np.ndarray]:
    """Marginal covariance (dim x dim, tangent space) of every key of ``linear``;
    ``dims``: key -> dimension; ``ordering``: the elimination order (COLAMD if None)."""
    try:
        bt = linear.eliminateMultifrontal(ordering) if ordering is not None else linear.eliminateMultifrontal()
    except RuntimeError:
        # Cholesky refused a poorly conditioned system (metre-level loose fixes, MEMS bias
        # processes): QR, slower but stable (the same marginals where both work)
        ordering = ordering if ordering is not None else gtsam.Ordering.ColamdGaussianFactorGraph(linear)
        bt = linear.eliminateMultifrontal(ordering, gtsam.EliminateQR)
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
    return out


__all__ = ["block_marginals"]
