"""Vectorized linearization of the per-epoch DD factors for the batch smoother.

`vehnav.factors.gnss_dd.DDEpochModel` (all DD carrier phases and pseudoranges of one
epoch, full DD covariance, ``DD = D (rho_rover - rho_base) + lambda D N``, Sagnac-corrected
ranges, antenna lever arm) is one Python callback per epoch and linearization (~100 us:
a quarter of the batch LM's linearization time on the 30-min drive once the vehicle
factors were vectorized). `DDBlock` evaluates all epochs with the same number of
satellites, frequency blocks and ambiguities at once over (E, n, 3) arrays, from the
models' own constants (``geo``, ``amb_M``, ``obs_all``), in the order of operations of
`_DDGeometry.dd_range` so the round-off of the ~2e7 m ranges is the same (the tests
compare A and b with the CustomFactors').

Why hand-written: as `vehnav.factors.vehicle_block` (GTSAM's Python `JacobianFactor`
takes at most three keys; the whitening must be GTSAM's): a replay `CustomFactor` per
epoch, with the model's keys and noise model, copies its rows of the precomputed arrays;
the ambiguity columns ``lambda D`` and, where the residual ionosphere is estimated, its
columns ``iono_M`` are constants of the model.
"""

from __future__ import annotations

import gtsam
import numpy as np

from vehnav import frames
from vehnav.factors.replay_block import ReplayBlock
from vehnav.factors.values_read import read_poses

_W_OVER_C = frames.OMEGA_IE_RADPS / frames.C_MPS


class _Group:
    """Epochs of one shape: n satellites, ``n_blocks`` frequency/kind blocks, n_amb ambiguities."""

    def __init__(self, models, amb_row):
        g = [m.geo for m in models]
        self.sat = np.array([x.sat_rover for x in g])                 # (E, n, 3)
        self.D = np.array([x.D for x in g])                            # (E, m, n)
        self.lever = np.array([x.lever_b for x in g])                  # (E, 3)
        self.mskew = np.array([x.minus_skew_lever for x in g])         # (E, 3, 3)
        self.dd_base = np.array([x.dd_base for x in g])                # (E, m)
        self.sagnac = np.array([x.sagnac_grad for x in g])             # (E, n, 3)
        self.amb_M = np.array([m.amb_M for m in models])               # (E, rows, n_amb)
        self.obs = np.array([m.obs_all for m in models])               # (E, rows)
        self.nb = models[0].n_blocks
        self.amb_idx = np.array([[amb_row[k] for k in m.amb_keys] for m in models], dtype=int).reshape(len(models), -1)
        self.pose_keys = [m.pose_key for m in models]
        self.W = np.array([m.noise.R() for m in models])               # (E, rows, rows)
        # the residual ionosphere's columns (`DDEpochModel` ``iono``), constants; None: not estimated
        self.iono_M = None if models[0].iono_key is None else np.array([m.iono_M for m in models])  # (E, rows, 3)

    def evaluate(self, R, t, N_all, jacobians, p_iono=None):
        """``z`` (E, rows) and the pose Jacobian (E, rows, 6), as `DDEpochModel.error`."""
        r = t + np.einsum("eij,ej->ei", R, self.lever)
        s = self.sat
        d = s - r[:, None, :]
        L = np.sqrt(np.einsum("enj,enj->en", d, d))
        rho = L + _W_OVER_C * (s[:, :, 0] * r[:, None, 1] - s[:, :, 1] * r[:, None, 0])
        dd = np.einsum("emn,en->em", self.D, rho) - self.dd_base
        pred = np.tile(dd, (1, self.nb))
        if self.amb_idx.shape[1]:
            pred = pred + np.einsum("erk,ek->er", self.amb_M, N_all[self.amb_idx])
        if self.iono_M is not None:
            pred = pred + self.iono_M @ p_iono
        z = pred - self.obs
        if not jacobians:
            return z, None
        U = self.sagnac - d / L[:, :, None]
        DU = self.D @ U
        J = np.empty(dd.shape + (6,))
        J[:, :, :3] = DU @ (R @ self.mskew)
        J[:, :, 3:] = DU @ R
        return z, np.tile(J, (1, self.nb, 1))


class DDBlock(ReplayBlock):
    """The DD epoch factors of a graph, linearized together; the interface of
    `vehnav.factors.vehicle_block.VehicleBlock` (``replacements``, ``prepare``, ``release``,
    ``linearize``, ``error``). ``entries``: ``(graph index, DDEpochModel, its CustomFactor)``."""

    def __init__(self, entries):
        self.entries = list(entries)
        amb = sorted({k for _, m, _ in self.entries for k in m.amb_keys})
        self._amb_keys = amb
        amb_row = {k: i for i, k in enumerate(amb)}
        shapes: dict[tuple, list] = {}
        for e in self.entries:
            m = e[1]
            shapes.setdefault((m.geo.D.shape, m.n_blocks, len(m.amb_keys), m.iono_key), []).append(e)
        self._groups = [(_Group([e[1] for e in es], amb_row), es) for es in shapes.values()]
        self._group_iono = [shape[3] for shape in shapes]
        self._iono_keys = sorted({k for k in self._group_iono if k is not None})
        self._pose_keys = sorted({m.pose_key for _, m, _ in self.entries})
        self._prow = {k: i for i, k in enumerate(self._pose_keys)}
        self._z = self._H = None
        self._replay = {}
        for gi, (_, es) in enumerate(self._groups):
            for row, (index, model, factor) in enumerate(es):
                self._replay[int(index)] = self._replay_factor(gi, row, model, factor)

    def _replay_factor(self, gi, row, model, factor):
        block = self
        amb_H = list(model.amb_H) + ([] if model.iono_key is None else [model.iono_M])

        def rows():
            return None if block._z is None else (block._z[gi][row], [block._H[gi][row]] + amb_H)

        return self._replay_factor_of(factor.noiseModel(), list(factor.keys()), rows)

    def _evaluate(self, values, jacobians):
        R_all, t_all = read_poses(values, self._pose_keys)
        N_all = np.array([values.atDouble(k) for k in self._amb_keys])
        p_iono = {k: values.atVector(k) for k in self._iono_keys}
        out = []
        for (grp, _), key in zip(self._groups, self._group_iono):
            i = [self._prow[k] for k in grp.pose_keys]
            out.append(grp.evaluate(R_all[i], t_all[i], N_all, jacobians, p_iono.get(key)))
        return out

    def prepare(self, values) -> None:
        out = self._evaluate(values, True)
        self._z = [np.ascontiguousarray(z) for z, _ in out]
        self._H = [np.ascontiguousarray(h) for _, h in out]

    def release(self) -> None:
        self._z = self._H = None

    def error(self, values) -> float:
        out = self._evaluate(values, False)
        return float(sum(0.5 * np.sum(np.einsum("eij,ej->ei", grp.W, z) ** 2)
                         for (grp, _), (z, _) in zip(self._groups, out)))


__all__ = ["DDBlock"]
