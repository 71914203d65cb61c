"""IMU preintegration factor in the e frame (ECEF), exact to millimetres over minutes.

The factor is GTSAM's native `ImuFactor` (X_i, V_i, X_j, V_j, B_i) with the e frame as
its "navigation" frame: gravity = `vehnav.frames.normal_gravity_e` (gravitation plus
centrifugal) at the interval's predicted mid position, Coriolis rate = Earth rate.
GTSAM's model of the interval is then, in e (``R_i, v_i, r_i`` at the start, ``T`` the
interval, ``dR, dv, dp`` the preintegrated body-frame increments)::

    R_j = R_i Exp(log dR - T R_i^T w_ie)
    v_j = v_i + R_i dv + g T - 2 T w_ie x v_i      (- T w_ie x w_ie x r_i, 2nd order)
    r_j = r_i + v_i T + R_i dp + g T^2/2 - T^2 w_ie x v_i

The exact e-frame motion differs at first order in ways that matter at the mm level over
a minute (all measured by ``tests/factors/test_imu_factor.py``):

* Coriolis on the start velocity only: the error is ``-2 w_ie x int (v - v_i) dt``;
* gravity fixed over the interval (its gradient is ~1.5e-6 s^-2 per metre);
* the e frame turning under the integrated specific force: ``-w_ie x int t R f dt``,
  about 2e-4 m/s per second even at rest;
* composing the Earth rotation inside one exponential (BCH term ~ w_ie |dR| / 2);
* GTSAM's sample integration uses the attitude at the start of each sample (no sculling
  or coning), a systematic along-track error while turning.

Compensation ("with the predicted state", docs/design.md, section "IMU factor"): the increments are integrated by
the EKF's exact ECEF strapdown (`vehnav.ins.strapdown.strapdown_step`: coning,
sculling, scrolling, Earth-frame rotation, gravity at the mid-point, exact Coriolis) from
the node's current estimate ``x^_i`` with the current bias estimate ``b^``, to ``x^_j``;
the preintegrated vector handed to GTSAM is replaced by the one that makes GTSAM's model
reproduce it::

    xi = xi_gtsam + x^_i.localCoordinates(x^_j) - x^_i.localCoordinates(predict_gtsam(x^_i))

(``predict = retract(x_i, xi + c(x_i))`` with ``c`` additive, so this is exact at
``x^_i``). GTSAM's covariance and bias Jacobians are kept (they need no mm accuracy).
Away from ``x^_i`` the factor has GTSAM's dependence on ``R_i``, ``v_i``, ``r_i`` and the
bias; what the compensation would add there is small (~ w_ie dv T per m/s of velocity
error); `ImuChain.recompensate` rebuilds the factors at a new estimate (the batch solver
does it after convergence, then re-solves).

GTSAM keeps the preintegrated vector private; the replacement goes through its Boost
serialization (the 9 numbers following ``deltaTij``, located by value and checked after
deserializing: a format change raises instead of silently mis-patching). A deserialized
PIM loses ``omegaCoriolis`` (measured), so compensated intervals use parameters without
Coriolis and the compensation carries all of it: the factor's dependence on ``v_i``
therefore lacks GTSAM's ``-2 T w_ie x v_i`` (1.5e-4 m/s per s per m/s of velocity error,
removed by `ImuChain.recompensate`).

Noise: ``setGyroscopeCovariance(ARW^2 I)`` and ``setAccelerometerCovariance(VRW^2 I)``
(GTSAM takes continuous-time PSDs), integration covariance ``(1e-9 m)^2/s``-level. IMU
samples are interval averages (increment / dt) stamped at the end of their interval.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from vehnav import frames
from vehnav.config import ImuSpec
from vehnav.ins import strapdown as mech

_W_IE_E = frames.earth_rate_e()
_INTEGRATION_COV = 1e-16  # (m/s^2)^2 s: keeps the position block of the covariance regular


class PreintegrationPatchError(RuntimeError):
    """GTSAM's serialization did not have the expected layout (a gtsam version change)."""


def make_params(imu: ImuSpec, gravity_e: np.ndarray, coriolis: bool = True) -> gtsam.PreintegrationParams:
    """Preintegration parameters for one interval: gravity in e [m/s^2], Earth-rate Coriolis."""
    p = gtsam.PreintegrationParams(np.asarray(gravity_e, dtype=float))
    p.setGyroscopeCovariance(imu.gyro_arw_rad_per_sqrt_s**2 * np.eye(3))
    p.setAccelerometerCovariance(imu.acc_vrw_mps_per_sqrt_s**2 * np.eye(3))
    p.setIntegrationCovariance(_INTEGRATION_COV * np.eye(3))
    if coriolis:
        p.setOmegaCoriolis(_W_IE_E.copy())
    return p


def nav_state(T_e_b: gtsam.Pose3, v_e: np.ndarray) -> gtsam.NavState:
    return gtsam.NavState(T_e_b.rotation(), T_e_b.translation(), np.asarray(v_e, dtype=float))


def set_preintegrated(pim: gtsam.PreintegratedImuMeasurements, params: gtsam.PreintegrationParams,
                      xi: np.ndarray) -> gtsam.PreintegratedImuMeasurements:
    """A copy of ``pim`` whose preintegrated vector (theta, position, velocity) is ``xi``.

    Through GTSAM's text serialization: the vector is the 9 numbers after ``deltaTij``
    (and two zero tokens of the archive). Raises `PreintegrationPatchError` if they are
    not found exactly once or do not read back. Note: the deserialized parameters lose an
    ``omegaCoriolis`` (boost::optional) -- use parameters without Coriolis (`make_params`
    with ``coriolis=False``, as `ImuData` does).
    """
    old = np.asarray(pim.preintegrated(), dtype=float)
    dt = pim.deltaTij()
    toks = pim.serialize().split(" ")
    dt_tok = f"{dt:.17e}"
    hits = []
    for i, t in enumerate(toks):
        if t == dt_tok:
            for off in (1, 3):
                try:
                    vec = np.array([float(x) for x in toks[i + off:i + off + 9]])
                except ValueError:
                    continue
                if vec.size == 9 and np.array_equal(vec, old) and (off == 1 or toks[i + 1:i + 3] == ["0", "0"]):
                    hits.append(i + off)
    if len(hits) != 1:
        raise PreintegrationPatchError(f"preintegrated vector not found once in the serialization ({len(hits)} hits)")
    i = hits[0]
    xi = np.asarray(xi, dtype=float)
    if not np.all(np.isfinite(xi)):
        raise PreintegrationPatchError("non-finite compensated preintegration (the estimate it was computed "
                                       "about has diverged)")
    toks[i:i + 9] = [f"{x:.17e}" for x in xi]
    out = gtsam.PreintegratedImuMeasurements(params)
    out.deserialize(" ".join(toks))
    if not (np.array_equal(np.asarray(out.preintegrated()), xi) and out.deltaTij() == dt
            and np.array_equal(out.preintMeasCov(), pim.preintMeasCov())):
        raise PreintegrationPatchError("patched preintegration does not read back as written")
    return out


def _sample_range(t_gps_s: np.ndarray, t_i: float, t_j: float) -> tuple[int, int]:
    i0 = int(np.searchsorted(t_gps_s, t_i - 1e-7))
    i1 = int(np.searchsorted(t_gps_s, t_j - 1e-7))
    if i0 >= t_gps_s.size or abs(t_gps_s[i0] - t_i) > 1e-6 or i1 >= t_gps_s.size or abs(t_gps_s[i1] - t_j) > 1e-6:
        raise ValueError(f"node times {t_i!r}, {t_j!r} are not IMU sample stamps")
    if i1 <= i0:
        raise ValueError("empty IMU interval")
    return i0, i1


def strapdown_interval(t_gps_s, dtheta_b, dv_b, h_s, i0: int, i1: int, R_e_b, v_e, r_e,
                       samples_per_step: int = 25) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact ECEF strapdown over samples ``i0+1 .. i1`` from the state at ``t_gps_s[i0]``
    (sample ``i0`` is the coning/sculling history). Increments already bias-corrected."""
    nav = mech.NavState(float(t_gps_s[i0]), np.asarray(R_e_b, float), np.asarray(v_e, float),
                        np.asarray(r_e, float), dtheta_b[i0].copy(), dv_b[i0].copy())
    j = i0 + 1
    while j <= i1:
        s = slice(j, min(j + samples_per_step, i1 + 1))
        nav = mech.strapdown_step(nav, dtheta_b[s], dv_b[s], h_s[s])
        j = s.stop
    return nav.R_e_b, nav.v_e, nav.r_e


@dataclass
class ImuInterval:
    """One node-to-node interval: sample range and its (compensated) preintegration."""

    k: int                                  # node index of the start
    t_i: float
    t_j: float
    i0: int                                 # sample stamped t_i (history), samples i0+1..i1 integrated
    i1: int
    pim: gtsam.PreintegratedImuMeasurements
    params: gtsam.PreintegrationParams
    bias_hat: gtsam.imuBias.ConstantBias


class ImuData:
    """IMU samples prepared once: increments and sample durations (averages x dt)."""

    def __init__(self, t_gps_s, gyro_radps, acc_mps2, imu: ImuSpec):
        self.t = np.asarray(t_gps_s, dtype=float)
        self.gyro = np.asarray(gyro_radps, dtype=float)
        self.acc = np.asarray(acc_mps2, dtype=float)
        self.h = np.empty_like(self.t)
        self.h[1:] = np.diff(self.t)
        self.h[0] = self.h[1] if self.t.size > 1 else 1.0 / imu.rate_hz
        self.spec = imu

    def preintegrate(self, k: int, t_i: float, t_j: float, T_e_b_i: gtsam.Pose3, v_e_i: np.ndarray,
                     bias_hat: gtsam.imuBias.ConstantBias, compensate: bool = True) -> ImuInterval:
        """Preintegrate ``(t_i, t_j]`` about the estimate ``(T_e_b_i, v_e_i, bias_hat)``."""
        i0, i1 = _sample_range(self.t, t_i, t_j)
        s = slice(i0, i1 + 1)
        w = self.gyro[s] - bias_hat.gyroscope()
        f = self.acc[s] - bias_hat.accelerometer()
        h = self.h[s]
        R_i = T_e_b_i.rotation().matrix()
        r_i = np.asarray(T_e_b_i.translation(), dtype=float)
        v_i = np.asarray(v_e_i, dtype=float)
        if compensate:
            R_j, v_j, r_j = strapdown_interval(self.t[s], w * h[:, None], f * h[:, None], h, 0, i1 - i0,
                                               R_i, v_i, r_i)
            r_mid = 0.5 * (r_i + r_j)
        else:
            r_mid = r_i + 0.5 * (t_j - t_i) * v_i
        params = make_params(self.spec, frames.normal_gravity_e(r_mid), coriolis=not compensate)
        pim = gtsam.PreintegratedImuMeasurements(params, bias_hat)
        for n in range(i0 + 1, i1 + 1):
            pim.integrateMeasurement(self.acc[n], self.gyro[n], self.h[n])
        if compensate:
            x_i = gtsam.NavState(gtsam.Rot3(R_i), r_i, v_i)
            x_j = gtsam.NavState(gtsam.Rot3(R_j), r_j, v_j)
            xi = (np.asarray(pim.preintegrated()) + x_i.localCoordinates(x_j)
                  - x_i.localCoordinates(pim.predict(x_i, bias_hat)))
            pim = set_preintegrated(pim, params, xi)
        return ImuInterval(k, float(t_i), float(t_j), i0, i1, pim, params, bias_hat)

    def preintegrate_many(self, ks, t_i, t_j, T_e_b_i, v_e_i, bias_hat) -> list[ImuInterval]:
        """`preintegrate` (compensated) of several intervals at once: the same intervals,
        the strapdown of all of them vectorized (`strapdown_intervals`, grouped by sample
        count), then GTSAM's preintegration and the patch per interval. Arguments are
        sequences of `preintegrate`'s. A subclass that overrides `preintegrate` gets its
        own method, interval by interval."""
        if type(self).preintegrate is not ImuData.preintegrate:
            return [self.preintegrate(int(k), float(a), float(b), T, v, bh)
                    for k, a, b, T, v, bh in zip(ks, t_i, t_j, T_e_b_i, v_e_i, bias_hat)]
        ranges = [_sample_range(self.t, a, b) for a, b in zip(t_i, t_j)]
        R = np.array([T.rotation().matrix() for T in T_e_b_i])
        r = np.array([np.asarray(T.translation(), dtype=float) for T in T_e_b_i])
        v = np.array([np.asarray(x, dtype=float) for x in v_e_i])
        bg = np.array([b.gyroscope() for b in bias_hat])
        ba = np.array([b.accelerometer() for b in bias_hat])
        n_s = np.array([i1 - i0 for i0, i1 in ranges])
        R_j, v_j, r_j = np.empty_like(R), np.empty_like(v), np.empty_like(r)
        for n in np.unique(n_s):
            g = np.flatnonzero(n_s == n)
            idx = np.array([ranges[m][0] for m in g])[:, None] + np.arange(n + 1)   # (G, n+1) samples
            h = self.h[idx]
            dth = (self.gyro[idx] - bg[g, None, :]) * h[..., None]
            dv = (self.acc[idx] - ba[g, None, :]) * h[..., None]
            R_j[g], v_j[g], r_j[g] = strapdown_intervals(dth, dv, h, R[g], v[g], r[g])
        g_mid = frames.normal_gravity_e(0.5 * (r + r_j))
        out = []
        for m, k in enumerate(ks):
            i0, i1 = ranges[m]
            params = make_params(self.spec, g_mid[m], coriolis=False)
            pim = gtsam.PreintegratedImuMeasurements(params, bias_hat[m])
            for s in range(i0 + 1, i1 + 1):
                pim.integrateMeasurement(self.acc[s], self.gyro[s], self.h[s])
            x_i = gtsam.NavState(gtsam.Rot3(R[m]), r[m], v[m])
            x_j = gtsam.NavState(gtsam.Rot3(R_j[m]), r_j[m], v_j[m])
            xi = (np.asarray(pim.preintegrated()) + x_i.localCoordinates(x_j)
                  - x_i.localCoordinates(pim.predict(x_i, bias_hat[m])))
            out.append(ImuInterval(int(k), float(t_i[m]), float(t_j[m]), i0, i1,
                                   set_preintegrated(pim, params, xi), params, bias_hat[m]))
        return out


def imu_factor(X_i: int, V_i: int, X_j: int, V_j: int, B_i: int, interval: ImuInterval) -> gtsam.ImuFactor:
    """GTSAM's native ImuFactor on the (compensated) preintegration."""
    return gtsam.ImuFactor(X_i, V_i, X_j, V_j, B_i, interval.pim)


def predict(interval: ImuInterval, T_e_b_i: gtsam.Pose3, v_e_i, bias: gtsam.imuBias.ConstantBias):
    """Predicted ``(T_e_b_j, v_e_j)`` of the interval's model from a start state."""
    x = interval.pim.predict(nav_state(T_e_b_i, v_e_i), bias)
    return x.pose(), np.asarray(x.velocity())


class ImuChain:
    """IMU factors between consecutive nodes of a graph (batch and incremental use it).

    ``node_t_gps_s`` are the node times (IMU sample stamps). Keys come from
    `vehnav.factors.keys` (``X, V, B``). `factors` preintegrates every interval about the
    estimate in ``values`` (poses, velocities, biases of the start nodes) and returns the
    native factors; `recompensate` does it again at a new estimate and replaces them in a
    graph at the indices recorded by `add_to`.
    """

    def __init__(self, data: ImuData, node_t_gps_s, keys_module=None):
        from vehnav.factors import keys as _keys

        self.data = data
        self.t_nodes = np.asarray(node_t_gps_s, dtype=float)
        self.keys = keys_module or _keys
        self.intervals: list[ImuInterval] = []
        self.graph_indices: list[int] = []

    def interval(self, k: int, values: gtsam.Values) -> ImuInterval:
        K = self.keys
        bias = values.atConstantBias(K.B(k)) if values.exists(K.B(k)) else gtsam.imuBias.ConstantBias()
        return self.data.preintegrate(k, self.t_nodes[k], self.t_nodes[k + 1], values.atPose3(K.X(k)),
                                      values.atVector(K.V(k)), bias)

    def factor(self, iv: ImuInterval) -> gtsam.ImuFactor:
        K, k = self.keys, iv.k
        return imu_factor(K.X(k), K.V(k), K.X(k + 1), K.V(k + 1), K.B(k), iv)

    def factors(self, values: gtsam.Values) -> list[gtsam.ImuFactor]:
        K = self.keys
        ks = list(range(self.t_nodes.size - 1))
        zero = gtsam.imuBias.ConstantBias()
        self.intervals = self.data.preintegrate_many(
            ks, self.t_nodes[:-1], self.t_nodes[1:], [values.atPose3(K.X(k)) for k in ks],
            [values.atVector(K.V(k)) for k in ks],
            [values.atConstantBias(K.B(k)) if values.exists(K.B(k)) else zero for k in ks])
        return [self.factor(iv) for iv in self.intervals]

    def add_to(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values) -> None:
        self.graph_indices = []
        for f in self.factors(values):
            self.graph_indices.append(graph.size())
            graph.add(f)

    def recompensate(self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values) -> None:
        """Rebuild every interval's compensation about ``values``; replace in ``graph``."""
        if len(self.graph_indices) != self.t_nodes.size - 1:
            raise ValueError("add_to() was not called on this graph")
        for idx, f in zip(self.graph_indices, self.factors(values)):
            graph.replace(idx, f)

    def propagate(self, T_e_b_0: gtsam.Pose3, v_e_0, bias=None):
        """Dead-reckon the node states from a start state through the chain (initial
        values from data: IMU propagation between GNSS solutions)."""
        bias = bias or gtsam.imuBias.ConstantBias()
        out_T, out_v = [T_e_b_0], [np.asarray(v_e_0, dtype=float)]
        for k in range(self.t_nodes.size - 1):
            iv = self.data.preintegrate(k, self.t_nodes[k], self.t_nodes[k + 1], out_T[-1], out_v[-1], bias)
            T, v = predict(iv, out_T[-1], out_v[-1], bias)
            out_T.append(T)
            out_v.append(v)
        return out_T, out_v


# --- all intervals at once: the strapdown of `strapdown_interval`, vectorized ---------------
def strapdown_intervals(dtheta_b, dv_b, h_s, R_e_b, v_e, r_e, samples_per_step: int = 25):
    """`strapdown_interval` for G intervals of equal sample count at once.

    ``dtheta_b``, ``dv_b`` (G, n+1, 3) bias-corrected increments (row 0: the history
    sample at the interval's start), ``h_s`` (G, n+1); start states ``R_e_b`` (G, 3, 3),
    ``v_e``, ``r_e`` (G, 3). Same major steps of ``samples_per_step`` samples and the same
    equations as `vehnav.ins.strapdown.strapdown_step` (coning, sculling, scrolling,
    e-frame rotation over the step, gravity at the predicted mid-step position, Coriolis
    on the step's mean velocity, first-order re-orthonormalization); the Python loops run
    over the samples of one step and the steps of one interval, the intervals are array
    rows. Returns ``(R_e_b, v_e, r_e)`` at the intervals' ends.
    """
    dth = np.asarray(dtheta_b, float)
    dv = np.asarray(dv_b, float)
    h = np.asarray(h_s, float)
    G, n1, _ = dth.shape
    n = n1 - 1
    th_prev, v_prev = dth[:, :-1], dv[:, :-1]
    th, vv, hh = dth[:, 1:], dv[:, 1:], h[:, 1:]
    # per-sample body-frame terms (body_increments), all samples at once
    phi = th + np.cross(th_prev, th) / 12.0
    a1, a2, a3, a4 = mech._series_coeffs(phi)   # the strapdown's own exp / J / K coefficients
    cp = np.cross(phi, vv)
    ccp = np.cross(phi, cp)
    P = frames.skew(phi)
    Rj = np.eye(3) + a1[..., None, None] * P + a2[..., None, None] * (P @ P)
    dv_j = vv + a2[..., None] * cp + a3[..., None] * ccp + (np.cross(th_prev, vv) + np.cross(v_prev, th)) / 12.0
    ds_j = hh[..., None] * (0.5 * vv + a3[..., None] * cp + a4[..., None] * ccp - (vv - v_prev) / 12.0)
    R0 = np.array(R_e_b, float)
    v0 = np.array(v_e, float)
    r0 = np.array(r_e, float)
    W = frames.OMEGA_IE_RADPS
    w_e = frames.earth_rate_e()
    S_w = frames.skew(w_e)
    eye = np.eye(3)
    for a in range(0, n, samples_per_step):
        b = min(a + samples_per_step, n)
        C = np.broadcast_to(eye, (G, 3, 3)).copy()
        V = np.zeros((G, 3))
        S = np.zeros((G, 3))
        for j in range(a, b):
            S = S + V * hh[:, j, None] + np.einsum("gij,gj->gi", C, ds_j[:, j])
            V = V + np.einsum("gij,gj->gi", C, dv_j[:, j])
            C = C @ Rj[:, j]
        T = np.sum(hh[:, a:b], axis=1)
        uV = np.einsum("gij,gj->gi", R0, V)
        uS = np.einsum("gij,gj->gi", R0, S)
        dV_e = uV - np.einsum("ij,gj->gi", S_w, np.einsum("gij,gj->gi", R0, T[:, None] * V - S))
        dS_e = uS - np.einsum("ij,gj->gi", S_w, uV) * (T * T / 6.0)[:, None]
        g_e = frames.normal_gravity_e(r0 + 0.5 * T[:, None] * v0)
        half_gT2 = 0.5 * (T * T)[:, None] * g_e
        dr_pred = v0 * T[:, None] + dS_e + half_gT2
        v1 = v0 + dV_e + g_e * T[:, None] - 2.0 * np.cross(w_e, dr_pred)
        dr = v0 * T[:, None] + dS_e + half_gT2 - 2.0 * np.cross(w_e, (T * T)[:, None] * (v0 / 3.0 + v1 / 6.0))
        v1 = v0 + dV_e + g_e * T[:, None] - 2.0 * np.cross(w_e, dr)
        R1 = frames.R3(W * T) @ R0 @ C
        R0 = R1 @ (1.5 * eye - 0.5 * (np.swapaxes(R1, -1, -2) @ R1))
        v0, r0 = v1, r0 + dr
    return R0, v0, r0
