"""Eq (16) for many GL/YRS intervals at once: the batch smoother's propagation expansion.

`vehnav.factors.glyrs.GlyrsPropagation` expands eq (16) about an estimate with one call of
`vehnav.models.glyrs.propagate_velocity_gy` per interval, done for every interval at the
vehicle factors' build and at each refresh. `propagate_grouped` groups the intervals by
their sample count and calls the models' batched form,
`vehnav.models.glyrs.propagate_velocity_gy_many` (the physics lives there; the tests
compare it with the per-interval function to 1e-12).
"""

from __future__ import annotations

import numpy as np

from vehnav.models import glyrs as mgl


def propagate_grouped(V0_GY, f_list, gamma_list, b_gl_mps2, d_yaw_radps, g_gy, dt_s, vertical="hold"):
    """`vehnav.models.glyrs.propagate_velocity_gy_many` (trapezoid) for intervals of different
    sample counts (lists of (n_i, 3) and (n_i,) arrays): grouped by n_i; returns per-interval
    ``(V, Jacobian dict)`` in input order."""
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
        V, J = mgl.propagate_velocity_gy_many(V0[ii], np.array([np.atleast_2d(f_list[i]) for i in idx]),
                                              np.array([np.reshape(gamma_list[i], n) for i in idx]), b[ii], d[ii],
                                              g[ii], dt[ii], "trapezoid", vertical)
        for r, i in enumerate(idx):
            out[i] = (V[r], {k: v[r] for k, v in J.items()})
    return out


__all__ = ["propagate_grouped"]
