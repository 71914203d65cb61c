"""Vectorized linearization of the vehicle factor families for the batch smoother.

The batch LM linearizes every factor at every iteration. As `CustomFactor`s, the WSS
factors (eq (24): `vehnav.factors.wss.wss_factor`, ``zupt_factor``, ``wss_factor_gy``)
and the GL/YRS between factors (eqs (16)/(17): `vehnav.factors.glyrs.glyrs_factor_interval`)
cost ~200 us of Python per node and linearization for 3x3 arithmetic (30-min drive,
strategy 4: ~3600 callbacks, most of the LM time), and eq (16)'s interval velocity
(`GlyrsInterval.velocity`) is computed twice per interval, by the GL/YRS factor and by the
case II/III WSS factor at its end node. `VehicleBlock` computes all residuals and
Jacobians of those factors at once with numpy over (N, 3, 3) arrays, eq (16) once per
interval, from the *same* per-node constants (the `FactorSpec` arguments the graph's
factors were built from: `GlyrsInterval` objects, ``V_WSS``, lever arms, gyro samples,
noise models), with the same formulas as the factor modules (the tests compare both, A
blocks and b, to 1e-9).

Why hand-written and how: GTSAM's Python `JacobianFactor` takes at most three keys (the
GL/YRS factor has six, the case II/III WSS factor eight), and the whitening must be GTSAM's
own to give the same linear system. So each factor gets a *replay* `CustomFactor` with the
original's keys and noise model whose callback only copies its row of the precomputed
arrays (~12 us instead of ~200 us): `prepare(values)` computes the arrays, the replay
factors are linearized by GTSAM (whitening ``A = W H``, ``b = -W z``, as
`NoiseModelFactor::linearize`), `release()` drops the arrays so a replay factor called at
any other point raises instead of answering stale. `error(values)` is ``0.5 sum |W z|^2``
with ``W`` each noise model's ``R``. `vehnav.graph.batch.optimize` (``blocks=``) swaps the
replay factors in for the originals at the same graph indices (same elimination order and
factor order); the incremental solvers keep the original factors. For the LM,
`VehicleBlock.solve_replacements` merges each node's GL/YRS and WSS replays into one factor
(their rows stacked over the union of their keys, block-diagonal ``R``: the same
information, gradient and error; one callback and ~10 fewer key blocks per node). A
callback hands its blocks over with one ``JacobianVector.extend`` (measured: 104 -> 77 us
for a 17-key factor, against one assignment per key).
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from vehnav import frames
from vehnav.factors import glyrs as fgl
from vehnav.factors import slip_wss as fslip
from vehnav.factors import wss as fwss
from vehnav.factors.replay_block import ReplayBlock
from vehnav.factors.values_read import read_poses, read_vectors
from vehnav.models import misalignment

_W_IE_E = frames.earth_rate_e()

_BUILDERS = {"wss": fwss.wss_factor, "zupt": fwss.zupt_factor, "wss_gy": fwss.wss_factor_gy,
             "glyrs": fgl.glyrs_factor_interval}
# built from specs but linearized by GTSAM one by one (not in the vectorized block)
_NATIVE_BUILDERS = {"slip_wss": fslip.slip_wss_factor}


@dataclass
class FactorSpec:
    """One vehicle factor as its constructor's name (``kind``: ``"wss"``, ``"zupt"``,
    ``"wss_gy"``, ``"glyrs"``) and keyword arguments; `build` makes the `CustomFactor`
    (the incremental solvers' and the reference), `VehicleBlock` the vectorized one,
    from the same arguments."""

    kind: str
    kwargs: dict

    def build(self) -> gtsam.CustomFactor:
        return (_BUILDERS.get(self.kind) or _NATIVE_BUILDERS[self.kind])(**self.kwargs)


def _skew_n(x):
    """(n, 3) -> (n, 3, 3) cross-product matrices."""
    S = np.zeros(x.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -x[..., 2], x[..., 1], -x[..., 0]
    S[..., 1, 0], S[..., 2, 0], S[..., 2, 1] = x[..., 2], -x[..., 1], x[..., 0]
    return S


def _mv(A, x):
    """Batched ``A @ x``: (n, r, c) or (r, c) with (n, c)."""
    return np.einsum("...ij,...j->...i", A, x)


def _mtv(A, x):
    """Batched ``A^T @ x``."""
    return np.einsum("...ji,...j->...i", A, x)


def _rotate_jac(dR, x):
    """``(dR @ x).T`` of `misalignment.dcm_and_jacobian_single` for (n, 3) ``x``: (n, 3, 3)
    with column a = ``dR[a] @ x``."""
    return np.einsum("aij,nj->nia", dR, x)


def _point_velocity(R, v, gyro, lever, S_lever):
    """``(x, dx/dtheta_b)`` of ``R^T v + w_eb_b x lever`` with ``w_eb_b = w_ib_b - R^T w_ie``
    for n nodes (`GlyrsInterval.gy_point`, `_RearAxle.residual` of `vehnav.factors.wss`)."""
    u = _mtv(R, v)
    W = _mtv(R, _W_IE_E)
    x = u + np.cross(gyro - W, lever)
    dx = _skew_n(u) + S_lever @ _skew_n(W)
    return x, dx


def _rear_axle(R, v_e, S, Rv, dRv, V_WSS, gyro, lever, wheel, form):
    """Eqs (22)/(24) for n nodes, `_RearAxle.residual` of `vehnav.factors.wss`: ``z`` and
    ``(dz/dtheta_b, dz/dv_e, dz/dS (n,3), dz/dM_BV or None, dz/dV_WSS (n,3) diagonal)``;
    ``Rv`` (3, 3) or (n, 3, 3), ``wheel`` (3,) (1 where the row is a wheel speed)."""
    x, dx = _point_velocity(R, v_e, gyro, lever, _skew_n(lever))
    pred = _mv(Rv, x)
    RvRt = Rv @ np.swapaxes(R, 1, 2)
    Rvdx = Rv @ dx
    dM = None if dRv is None else _rotate_jac(dRv, x)
    n = R.shape[0]
    if form == "divided":
        c = wheel * (1.0 / S) + (1.0 - wheel)
        z = V_WSS - c * pred
        cc = -c[:, None]
        return z, (cc * Rvdx, cc * RvRt, wheel * pred * (1.0 / (S * S)), None if dM is None else cc * dM,
                   np.ones((n, 3)))
    s = wheel * S + (1.0 - wheel)
    z = s * V_WSS - pred
    return z, (-Rvdx, -RvRt, wheel * V_WSS, None if dM is None else -dM, np.broadcast_to(s, (n, 3)))


class _Intervals:
    """The `GlyrsInterval` constants of m intervals stacked; `velocity` is eq (16) and its
    (m, 3, 15) Jacobian, `GlyrsInterval.velocity` for all of them."""

    def __init__(self, intervals):
        self.c = np.array([iv.c for iv in intervals])
        self.JV = np.array([iv.JV for iv in intervals])
        self.Jbias = np.array([iv.Jbias for iv in intervals])
        self.JgH = np.array([iv.JgH for iv in intervals])
        self.ge_i = np.array([iv.ge_i for iv in intervals])
        self.ge_j = np.array([iv.ge_j for iv in intervals])
        z3 = np.zeros(3)
        # no lever arm: a zero lever gives the same numbers (w x 0 = 0, [0 x] = 0)
        self.lever = np.array([iv.lever if iv.use_lever else z3 for iv in intervals])
        self.gyro_i = np.array([iv.gyro_i if iv.use_lever else z3 for iv in intervals])
        self.gyro_j = np.array([iv.gyro_j if iv.use_lever else z3 for iv in intervals])
        self.S_lever = _skew_n(self.lever)

    def velocity(self, R0, v0, R1, bias, Rg, dRg):
        x0, dx0 = _point_velocity(R0, v0, self.gyro_i, self.lever, self.S_lever)
        gb0, gb1 = _mtv(R0, self.ge_i), _mtv(R1, self.ge_j)
        gs = gb0 + gb1
        JVRg = self.JV @ Rg
        JgRg = self.JgH @ Rg
        V16 = self.c + _mv(JVRg, x0) + _mv(self.Jbias, bias) + _mv(JgRg, gs)
        H = np.concatenate((JVRg @ dx0 + JgRg @ _skew_n(gb0), JVRg @ np.swapaxes(R0, 1, 2), JgRg @ _skew_n(gb1),
                            self.Jbias, self.JV @ _rotate_jac(dRg, x0) + self.JgH @ _rotate_jac(dRg, gs)), axis=2)
        return V16, H


def _single_key(specs, name):
    keys = {int(s.kwargs[name]) for s in specs}
    if len(keys) != 1:
        raise ValueError(f"VehicleBlock: the factors' {name} must be one drive-wide key, got {len(keys)}")
    return keys.pop()


def _whitening(factors):
    """(n, d, d) ``R`` of the factors' noise models (``W`` with ``W^T W`` = information)."""
    return np.array([f.noiseModel().R() for f in factors])


def _glyrs_family(g, interval_row) -> dict:
    """`VehicleBlock`'s arrays of its GL/YRS factors (interval rows by ``interval_row``)."""
    kw = [e[1].kwargs for e in g]
    rows = [interval_row(k["interval"], (k["X_i"], k["V_i"], k["X_j"], k["G_i"])) for k in kw]
    return dict(iv=np.array(rows), Xj=[k["X_j"] for k in kw], Vj=[k["V_j"] for k in kw],
                mgy=_single_key([e[1] for e in g], "mount_key"), W=_whitening([e[2] for e in g]))


def _wss_gy_family(g, interval_row) -> dict:
    """`VehicleBlock`'s arrays of its case II/III WSS factors (common settings, else ``ValueError``)."""
    sp = [e[1] for e in g]
    kw = [s.kwargs for s in sp]
    rows = [interval_row(k["interval"], (k["prev_pose_key"], k["prev_vel_key"], k["pose_key"],
                                         k["glyrs_bias_key"])) for k in kw]
    for name in ("case", "form", "hold_bv_heading_rad", "slow_mps", "L_r_m"):
        if len({None if k.get(name) is None else float(k[name]) if name != "form" else k[name]
                for k in kw}) > 1:
            raise ValueError(f"VehicleBlock: wss_factor_gy's {name} must be the same for all nodes")
    k0 = kw[0]
    return dict(
        iv=np.array(rows), X=[k["pose_key"] for k in kw], V=[k["vel_key"] for k in kw],
        scale=_single_key(sp, "scale_key"), mbv=_single_key(sp, "mount_key"),
        mgy=_single_key(sp, "mount_gy_key"), case=int(k0["case"]), form=k0.get("form", "divided"),
        hold=None if k0.get("hold_bv_heading_rad") is None else float(k0["hold_bv_heading_rad"]),
        slow=float(k0.get("slow_mps", 0.0)), L_r=float(k0["L_r_m"]),
        v=np.array([float(k["v_wss_mps"]) for k in kw]),
        gam=np.array([float(k["gamma_mean_radps"]) for k in kw]),
        lever=np.array([np.reshape(k["lever_b"], 3) for k in kw], float),
        gyro=np.array([np.reshape(k["gyro_radps"], 3) for k in kw], float),
        W=_whitening([e[2] for e in g]))


def _wheel_family(kind: str, g) -> dict:
    """`VehicleBlock`'s arrays of its case I WSS (``kind='wss'``) or ZUPT factors."""
    kw = [e[1].kwargs for e in g]
    if any((k.get("lever_b") is None) != (k.get("gyro_radps") is None) for k in kw):
        raise ValueError("give both lever_b and gyro_radps, or neither")
    fam = dict(X=[k["pose_key"] for k in kw], V=[k["vel_key"] for k in kw], W=_whitening([e[2] for e in g]),
               lever=np.array([np.zeros(3) if k.get("lever_b") is None else np.reshape(k["lever_b"], 3)
                               for k in kw], float),
               gyro=np.array([np.zeros(3) if k.get("gyro_radps") is None else np.reshape(k["gyro_radps"], 3)
                              for k in kw], float))
    if kind == "wss":
        sp = [e[1] for e in g]
        cr = {tuple(k.get("constraint_rows", ())) for k in kw}
        forms = {k.get("form", "divided") for k in kw}
        if len(cr) > 1 or len(forms) > 1:
            raise ValueError("VehicleBlock: wss_factor's form and constraint_rows must be the same for all")
        rows_c = cr.pop()
        fam.update(scale=_single_key(sp, "scale_key"), mbv=_single_key(sp, "mount_key"),
                   form=forms.pop(), V_WSS=np.array([np.reshape(k["V_WSS"], 3) for k in kw], float),
                   wheel=np.array([0.0 if 0 in rows_c else 1.0, 1.0, 0.0 if 2 in rows_c else 1.0]))
    else:
        fam.update(Rv=np.array([misalignment.dcm_and_jacobian_single(np.asarray(k["angles_bv_rad"], float))[0]
                                for k in kw]))
    return fam


class VehicleBlock(ReplayBlock):
    """The vehicle factors of a graph, linearized together (module docstring).

    ``entries``: ``(graph index, FactorSpec, CustomFactor built from it)``. Use
    `replacements` (graph index -> replay factor), then per linearization point
    `prepare(values)`, GTSAM's ``linearize`` of the replay factors, `release()`;
    `linearize` does the three for the block's factors alone; `error` needs no prepare."""

    def __init__(self, entries):
        self.entries = list(entries)
        by_kind = {k: [e for e in self.entries if e[1].kind == k] for k in _BUILDERS}
        self._rows: dict[str, list] = {}
        self._replay: dict[int, gtsam.CustomFactor] = {}
        self._H: dict[str, list] | None = None
        self._z: dict[str, np.ndarray] | None = None
        pose_keys, vec_keys = set(), set()
        # intervals of eq (16), shared by GL/YRS and case II/III WSS factors (by object)
        iv_of: dict[int, int] = {}
        iv_list, iv_keys = [], []

        def interval_row(iv, keys):
            j = iv_of.get(id(iv))
            if j is None:
                j = iv_of[id(iv)] = len(iv_list)
                iv_list.append(iv)
                iv_keys.append(keys)
            elif iv_keys[j] != keys:
                raise ValueError("VehicleBlock: one GlyrsInterval used with different keys")
            return j

        self._fam = {}
        if by_kind["glyrs"]:
            fam = self._fam["glyrs"] = _glyrs_family(by_kind["glyrs"], interval_row)
            pose_keys.update(fam["Xj"])
            vec_keys.update(fam["Vj"])
        if by_kind["wss_gy"]:
            fam = self._fam["wss_gy"] = _wss_gy_family(by_kind["wss_gy"], interval_row)
            pose_keys.update(fam["X"])
            vec_keys.update(fam["V"])
        for kind in ("wss", "zupt"):
            if by_kind[kind]:
                fam = self._fam[kind] = _wheel_family(kind, by_kind[kind])
                pose_keys.update(fam["X"])
                vec_keys.update(fam["V"])
        if iv_list:
            self._iv = _Intervals(iv_list)
            self._iv_keys = iv_keys
            pose_keys.update(k[0] for k in iv_keys)
            pose_keys.update(k[2] for k in iv_keys)
            vec_keys.update(k[1] for k in iv_keys)
            vec_keys.update(k[3] for k in iv_keys)
        self._pose_keys = sorted(pose_keys)
        self._vec_keys = sorted(vec_keys)
        self._prow = {k: i for i, k in enumerate(self._pose_keys)}
        self._vrow = {k: i for i, k in enumerate(self._vec_keys)}
        for kind in _BUILDERS:
            for row, (index, _spec, factor) in enumerate(by_kind[kind]):
                self._replay[int(index)] = self._replay_factor(kind, row, factor)
        self._merge_nodes(by_kind)

    # ------------------------------------------------------------------ merged replay factors
    def _merge_nodes(self, by_kind) -> None:
        """One replay factor per node for the GL/YRS factor ending at ``X(k)`` and the WSS
        factor at ``X(k)``: their rows stacked over the union of their keys (zero blocks
        where a factor lacks a key), noise ``R`` block-diagonal. The same rows, so the same
        information and error; ~10 fewer key blocks handed over per node (each ~3 us) and
        one callback instead of two. Groups of nodes with the same key pattern share the
        stacking (done vectorized in `prepare`)."""
        self._mgroups: list[dict] = []
        self._merged_replay: dict[int, gtsam.CustomFactor | None] = {}
        self._mH = self._mz = None
        g = by_kind["glyrs"]
        if not g:
            return
        by_xj = {list(e[2].keys())[2]: row for row, e in enumerate(g)}
        for kind in ("wss_gy", "wss", "zupt"):
            groups: dict[tuple, list] = {}
            for rb, (_, _, fb) in enumerate(by_kind[kind]):
                kb = list(fb.keys())
                ra = by_xj.get(kb[0])
                if ra is None:
                    continue
                ka = list(g[ra][2].keys())
                union = ka + [k for k in kb if k not in ka]
                pattern = (tuple(ka.index(k) if k in ka else -1 for k in union),
                           tuple(kb.index(k) if k in kb else -1 for k in union))
                groups.setdefault(pattern, []).append((ra, rb, union))
            for pattern, pairs in groups.items():
                gi = len(self._mgroups)
                self._mgroups.append(dict(kind=kind, pattern=pattern, ra=np.array([p[0] for p in pairs]),
                                          rb=np.array([p[1] for p in pairs])))
                for m, (ra, rb, union) in enumerate(pairs):
                    fa, fb = g[ra][2], by_kind[kind][rb][2]
                    Ra, Rb = fa.noiseModel().R(), fb.noiseModel().R()
                    R = np.zeros((Ra.shape[0] + Rb.shape[0],) * 2)
                    R[:Ra.shape[0], :Ra.shape[0]], R[Ra.shape[0]:, Ra.shape[0]:] = Ra, Rb
                    noise = gtsam.noiseModel.Gaussian.SqrtInformation(R)
                    self._merged_replay[int(g[ra][0])] = self._merged_factor(gi, m, noise, union)
                    self._merged_replay[int(by_kind[kind][rb][0])] = None

    def _merged_factor(self, gi, row, noise, keys):
        block = self

        def rows():
            return None if block._mz is None else (block._mz[gi][row], [h[row] for h in block._mH[gi]])

        return self._replay_factor_of(noise, keys, rows)

    def _stack_merged(self) -> None:
        self._mH, self._mz = [], []
        for grp in self._mgroups:
            Ha, Hb = self._H["glyrs"], self._H[grp["kind"]]
            za, zb = self._z["glyrs"][grp["ra"]], self._z[grp["kind"]][grp["rb"]]
            n = za.shape[0]
            Hm = []
            for ia, ib in zip(*grp["pattern"]):
                top = Ha[ia][grp["ra"]] if ia >= 0 else None
                bot = Hb[ib][grp["rb"]] if ib >= 0 else None
                d = (top if top is not None else bot).shape[2]
                top = np.zeros((n, za.shape[1], d)) if top is None else top
                bot = np.zeros((n, zb.shape[1], d)) if bot is None else bot
                Hm.append(np.ascontiguousarray(np.concatenate((top, bot), axis=1)))
            self._mH.append(Hm)
            self._mz.append(np.ascontiguousarray(np.concatenate((za, zb), axis=1)))

    def solve_replacements(self) -> dict[int, gtsam.CustomFactor | None]:
        """`replacements` with each node's GL/YRS and WSS replays merged (`_merge_nodes`):
        graph index -> factor, or None where the merged factor at the other index covers
        it (`vehnav.graph.batch.optimize` leaves that index out of the linearized graph)."""
        out = dict(self._replay)
        out.update(self._merged_replay)
        return out

    # ------------------------------------------------------------------ replay factors
    def _replay_factor(self, kind, row, factor):
        block = self

        def rows():
            return None if block._z is None else (block._z[kind][row], [h[row] for h in block._H[kind]])

        return self._replay_factor_of(factor.noiseModel(), list(factor.keys()), rows)

    # ------------------------------------------------------------------ evaluation
    def _read(self, values):
        # all at once (`vehnav.factors.values_read`; key by key ~3 us each)
        P, _ = read_poses(values, self._pose_keys)
        return P, read_vectors(values, self._vec_keys, 3)

    def _evaluate(self, values, jacobians: bool):
        """Residuals (and Jacobian arrays per key slot) of every family."""
        P, Vv = self._read(values)
        pr, vr = self._prow, self._vrow
        z, H = {}, {}
        fam = self._fam
        Rg = dRg = None
        mgy = fam.get("glyrs", fam.get("wss_gy", {})).get("mgy")
        if mgy is not None:
            Rg, dRg = misalignment.dcm_and_jacobian_single(values.atVector(mgy))
        if "glyrs" in fam and "wss_gy" in fam and fam["glyrs"]["mgy"] != fam["wss_gy"]["mgy"]:
            raise ValueError("VehicleBlock: GL/YRS and WSS factors with different M_BGY keys")
        V16 = J16 = bias = None
        if hasattr(self, "_iv"):
            ik = self._iv_keys
            R0 = P[[pr[k[0]] for k in ik]]
            R1 = P[[pr[k[2]] for k in ik]]
            v0 = Vv[[vr[k[1]] for k in ik]]
            bias = Vv[[vr[k[3]] for k in ik]]
            V16, J16 = self._iv.velocity(R0, v0, R1, bias, Rg, dRg)
        if "glyrs" in fam:
            f = fam["glyrs"]
            i = f["iv"]
            R1 = P[[pr[k] for k in f["Xj"]]]
            v1 = Vv[[vr[k] for k in f["Vj"]]]
            iv = self._iv
            x1, dx1 = _point_velocity(R1, v1, iv.gyro_j[i], iv.lever[i], iv.S_lever[i])
            J = J16[i]
            z["glyrs"] = V16[i] - _mv(Rg, x1)
            if jacobians:
                n = len(i)
                zeros = np.zeros((n, 3, 3))
                H["glyrs"] = [np.concatenate((J[:, :, 0:3], zeros), axis=2), J[:, :, 3:6],
                              np.concatenate((J[:, :, 6:9] - Rg @ dx1, zeros), axis=2),
                              -Rg @ np.swapaxes(R1, 1, 2), J[:, :, 9:12], J[:, :, 12:15] - _rotate_jac(dRg, x1)]
        if "wss_gy" in fam:
            z["wss_gy"], H["wss_gy"] = self._wss_gy(values, fam["wss_gy"], P, Vv, V16, J16, bias, Rg, dRg, jacobians)
        for kind in ("wss", "zupt"):
            if kind not in fam:
                continue
            f = fam[kind]
            R = P[[pr[k] for k in f["X"]]]
            v_e = Vv[[vr[k] for k in f["V"]]]
            if kind == "wss":
                Rv, dRv = misalignment.dcm_and_jacobian_single(values.atVector(f["mbv"]))
                zz, J = _rear_axle(R, v_e, values.atDouble(f["scale"]), Rv, dRv, f["V_WSS"], f["gyro"],
                                   f["lever"], f["wheel"], f["form"])
            else:
                # zupt_factor: "paper" form, S = 1, V_WSS = 0, R_v_b a constant
                zz, J = _rear_axle(R, v_e, 1.0, f["Rv"], None, np.zeros_like(v_e), f["gyro"], f["lever"],
                                   np.array([0.0, 1.0, 0.0]), "paper")
            z[kind] = zz
            if jacobians:
                n = R.shape[0]
                Hk = [np.concatenate((J[0], np.zeros((n, 3, 3))), axis=2), J[1]]
                if kind == "wss":
                    Hk += [J[2][:, :, None], J[3]]
                H[kind] = Hk
        return z, H

    def _wss_gy(self, values, f, P, Vv, V16_all, J16_all, bias_all, Rg, dRg, jacobians):
        """`vehnav.factors.wss.wss_factor_gy` for all its nodes: eqs (10), (11), (13)/(14), (24)."""
        i = f["iv"]
        V16, J16, bias = V16_all[i], J16_all[i], bias_all[i]
        R = P[[self._prow[k] for k in f["X"]]]
        v_e = Vv[[self._vrow[k] for k in f["V"]]]
        S = values.atDouble(f["scale"])
        ang = np.array(values.atVector(f["mbv"]), float)
        if f["hold"] is not None:
            ang[2] = f["hold"]
        Rv, dRv = misalignment.dcm_and_jacobian_single(ang)
        if f["hold"] is not None:
            dRv[2] = 0.0
        y = _mtv(Rg, V16)
        V_v = _mv(Rv, y)                                                     # eq (10)
        u = V_v[:, 0] - f["L_r"] * (f["gam"] - bias[:, 2])
        v = f["v"]
        n = v.size
        case = f["case"]
        if case == 2:
            V_WSS = np.stack((u, v, np.zeros(n)), axis=1)                    # eq (13)
            wheel = np.array([0.0, 1.0, 0.0])
        else:
            slow = np.abs(V_v[:, 1]) < f["slow"]
            with np.errstate(divide="ignore", invalid="ignore"):
                beta = np.where(slow, 0.0, np.arctan(u / np.where(slow, 1.0, V_v[:, 1])))   # eq (11)
            sb, cb = np.sin(beta), np.cos(beta)
            V_WSS = np.stack((v * sb, v * cb, np.zeros(n)), axis=1)          # eq (14)
            wheel = np.array([1.0, 1.0, 0.0])
        z, J = _rear_axle(R, v_e, S, Rv, dRv, V_WSS, f["gyro"], f["lever"], wheel, f["form"])
        if not jacobians:
            return z, None
        # rows x, y of d V_v / d(theta_{k-1}, v_{k-1}, theta_k, G(k-1), M_BGY | M_BV), (n, 2, 18)
        D = np.concatenate(((Rv[:2] @ Rg.T) @ J16, np.einsum("aij,nj->nia", dRv[:, :2, :], y)), axis=2)
        D[:, :, 12:15] += Rv[:2] @ np.einsum("aji,nj->nia", dRg, V16)
        if case == 2:
            g = D[:, 0].copy()
            g[:, 11] += f["L_r"]
            col = np.zeros((n, 3))
            col[:, 0] = J[4][:, 0]
        else:
            den = u * u + V_v[:, 1] ** 2
            with np.errstate(divide="ignore", invalid="ignore"):
                g = (V_v[:, 1] / den)[:, None] * D[:, 0] - (u / den)[:, None] * D[:, 1]
                g[:, 11] += f["L_r"] * V_v[:, 1] / den
            g[slow] = 0.0
            col = J[4] * np.stack((v * cb, -v * sb, np.zeros(n)), axis=1)
        dz = col[:, :, None] * g[:, None, :]
        zeros = np.zeros((n, 3, 3))
        return z, [np.concatenate((J[0] + dz[:, :, 6:9], zeros), axis=2), J[1], J[2][:, :, None],
                   J[3] + dz[:, :, 15:18], np.concatenate((dz[:, :, 0:3], zeros), axis=2), dz[:, :, 3:6],
                   dz[:, :, 9:12], dz[:, :, 12:15]]

    def prepare(self, values) -> None:
        """Residuals and Jacobians at ``values`` for the replay factors (module docstring)."""
        z, H = self._evaluate(values, True)
        self._H = {k: [np.ascontiguousarray(h) for h in hs] for k, hs in H.items()}
        self._z = {k: np.ascontiguousarray(v) for k, v in z.items()}
        self._stack_merged()

    def release(self) -> None:
        self._z, self._H = None, None
        self._mz, self._mH = None, None

    def error(self, values) -> float:
        """``0.5 sum |W z|^2`` over the block's factors at ``values``."""
        z, _ = self._evaluate(values, False)
        return float(sum(0.5 * np.sum(_mv(self._fam[k]["W"], zk) ** 2) for k, zk in z.items()))


__all__ = ["FactorSpec", "VehicleBlock"]
