"""Eq (16) for many GL/YRS intervals at once: the batch smoother's propagation expansion.

`vehnav.factors.glyrs.GlyrsPropagation` expands eq (16) about an estimate with one call of
`vehnav.models.glyrs.propagate_velocity_gy` (trapezoid, sample by sample, with Jacobians)
per interval: a Python loop over ~20 samples of 3x3 products, ~1.5 ms per interval, done
for every interval at the vehicle factors' build and at each refresh (30-min drive,
strategy 4: ~9 s of the batch solve). `propagate_trapezoid_many` runs the same recursion
for m intervals with the same sample count in lock step over (m, 3, 3) arrays (the loop
over samples stays, the one over intervals goes), with the same formulas in the same order
as the models' ``method="trapezoid"`` branch, so the results agree to round-off (the tests
compare them to 1e-12). Hand-written because the recursion is the models' own (eq (16)
discretized by the implicit trapezoid); `vehnav.models.glyrs` stays the reference.
"""

from __future__ import annotations

import numpy as np

from vehnav.models import glyrs as mgl


def propagate_trapezoid_many(V0_GY, f_gy, gamma_radps, b_gl_mps2, d_yaw_radps, g_gy, dt_s, vertical="hold"):
    """`vehnav.models.glyrs.propagate_velocity_gy` (``method="trapezoid"``,
    ``jacobians=True``) for m intervals of n samples each: ``V0_GY`` (m, 3), ``f_gy``
    (m, n, 3), ``gamma_radps`` (m, n), ``b_gl_mps2`` (m, 2), ``d_yaw_radps`` (m,),
    ``g_gy`` (m, 3), ``dt_s`` (m,). Returns ``V`` (m, 3) and the Jacobians ``V0_GY``
    (m, 3, 3), ``b_gl`` (m, 3, 2), ``d_yaw`` (m, 3), ``g_gy`` (m, 3, 3)."""
    V0 = np.asarray(V0_GY, float).reshape(-1, 3)
    m = V0.shape[0]
    f = np.asarray(f_gy, float).reshape(m, -1, 3)
    n = f.shape[1]
    gam = np.asarray(gamma_radps, float).reshape(m, n)
    b3 = np.einsum("ij,mj->mi", mgl._M_B, np.asarray(b_gl_mps2, float).reshape(m, 2))
    d = np.asarray(d_yaw_radps, float).reshape(m)
    g = np.asarray(g_gy, float).reshape(m, 3)
    dt = np.asarray(dt_s, float).reshape(m)
    keep = np.array([1.0, 1.0, 0.0 if vertical == "hold" else 1.0])
    Mk = keep[:, None] * mgl._M_B
    Ik = np.diag(keep)
    u = (np.einsum("ij,mnj->mni", mgl.M, f - b3[:, None, :]) + g[:, None, :]) * keep
    h = dt / n
    Jm = mgl.J
    eye = np.eye(3)
    V = V0.copy()
    dV0 = np.broadcast_to(eye, (m, 3, 3)).copy()
    db = np.zeros((m, 3, 2))
    dd = np.zeros((m, 3))
    dg = np.zeros((m, 3, 3))
    for j in range(n):
        a = 0.5 * h * (gam[:, j] - d)                                 # (m,)
        aJ = a[:, None, None] * Jm
        Binv = np.linalg.inv(eye - aJ)
        A = Binv @ (eye + aJ)
        V_new = np.einsum("mij,mj->mi", A, V) + h[:, None] * np.einsum("mij,mj->mi", Binv, u[:, j])
        dd = np.einsum("mij,mj->mi", A, dd) - np.einsum("mij,mj->mi", Binv,
                                                          (0.5 * h)[:, None] * ((V_new + V) @ Jm.T))
        Bh = h[:, None, None] * Binv
        dV0 = A @ dV0
        db = A @ db - Bh @ Mk
        dg = A @ dg + Bh @ Ik
        V = V_new
    return V, {"V0_GY": dV0, "b_gl": db, "d_yaw": dd, "g_gy": dg}


def propagate_grouped(V0_GY, f_list, gamma_list, b_gl_mps2, d_yaw_radps, g_gy, dt_s, vertical="hold"):
    """`propagate_trapezoid_many` for intervals of different sample counts (lists of
    (n_i, 3) and (n_i,) arrays): grouped by n_i; returns per-interval ``(V, Jacobian dict)``
    in input order."""
    V0 = np.asarray(V0_GY, float).reshape(-1, 3)
    b = np.asarray(b_gl_mps2, float).reshape(-1, 2)
    d = np.asarray(d_yaw_radps, float).reshape(-1)
    g = np.asarray(g_gy, float).reshape(-1, 3)
    dt = np.asarray(dt_s, float).reshape(-1)
    groups: dict[int, list[int]] = {}
    for i, fi in enumerate(f_list):
        groups.setdefault(np.atleast_2d(fi).shape[0], []).append(i)
    out: list = [None] * len(f_list)
    for n, idx in groups.items():
        ii = np.array(idx)
        V, J = propagate_trapezoid_many(V0[ii], np.array([np.atleast_2d(f_list[i]) for i in idx]),
                                        np.array([np.reshape(gamma_list[i], n) for i in idx]), b[ii], d[ii], g[ii],
                                        dt[ii], vertical)
        for r, i in enumerate(idx):
            out[i] = (V[r], {k: v[r] for k, v in J.items()})
    return out


__all__ = ["propagate_grouped", "propagate_trapezoid_many"]
