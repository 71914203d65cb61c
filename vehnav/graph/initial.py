"""Initial values of the graph from data only (GNSS fixes and the IMU), never from truth.

* Position of a node: the GNSS fix (SPP or any per-epoch fix) of its epoch, moved from
  the antenna to the IMU with the lever arm; without a fix (outage, gap) the IMU-propagated
  position from the previous node.
* Velocity: central difference of the fixes around the node (2 s), else propagated.
* Attitude: at the first node a coarse alignment -- accelerometer levelling plus
  gyrocompassing (TRIAD on the mean specific force, "up", and the mean rate, Earth rate
  with its north component) over the whole initial standstill (detected from the IMU,
  at least ``align_s``), or levelling plus the azimuth of the GNSS velocity when it moves; afterwards the gyros integrated node to node,
  ``R_{k+1} = Exp(-w_ie T) R_k prod Exp(w_ib h)`` (the body rotation exact for
  piecewise-constant rates).

With an HG1700 (1 deg/h gyro bias) gyrocompassing gives the azimuth to a few degrees at
mid latitudes; LM corrects it from the GNSS/IMU dynamics.
"""

from __future__ import annotations

import gtsam
import numpy as np

from vehnav import frames


def coarse_alignment_static(gyro_mean_b, acc_mean_b, r_e) -> np.ndarray:
    """``R_e_b`` by TRIAD: up = mean specific force (at rest), north from the Earth rate."""
    llh = frames.ecef_to_llh(r_e)
    R_en = frames.R_e_n(llh[0], llh[1])
    up_b = np.asarray(acc_mean_b, float) / np.linalg.norm(acc_mean_b)
    w_b = np.asarray(gyro_mean_b, float)
    w_n = R_en.T @ frames.earth_rate_e()                 # (0, W cos lat, W sin lat)
    # TRIAD: first vector up (the accurate one), second the rate
    def triad(a, b):
        t1 = a / np.linalg.norm(a)
        t2 = np.cross(a, b)
        t2 /= np.linalg.norm(t2)
        return np.column_stack([t1, t2, np.cross(t1, t2)])
    M_b = triad(up_b, w_b)
    M_n = triad(np.array([0.0, 0.0, 1.0]), w_n)
    R_n_b = M_n @ M_b.T
    return R_en @ R_n_b


def coarse_alignment_moving(acc_mean_b, v_e, r_e) -> np.ndarray:
    """``R_e_b`` from levelling (roll, pitch of the mean specific force) and the azimuth
    of the velocity (the forward Y axis along the track; side slip ignored)."""
    llh = frames.ecef_to_llh(r_e)
    R_en = frames.R_e_n(llh[0], llh[1])
    f = np.asarray(acc_mean_b, float)
    # level, at rest f_b = R_b_n (0, 0, g): f_y = g sin(pitch), f_x = -g cos(pitch) sin(roll)
    g = np.linalg.norm(f)
    pitch = np.arcsin(np.clip(f[1] / g, -1, 1))
    roll = np.arctan2(-f[0], f[2])
    v_n = R_en.T @ np.asarray(v_e, float)
    azimuth = np.arctan2(v_n[0], v_n[1])
    return frames.R_e_b_from_rpa(llh[0], llh[1], roll, pitch, azimuth)


def still_window_s(t, gyro, acc, t0, max_s: float = 300.0, block_s: float = 1.0,
                   gyro_tol_radps: float = 2e-3, acc_std_tol_mps2: float = 0.05) -> float:
    """Length of the standstill from ``t0``: consecutive 1-s blocks of IMU data whose mean
    rate is below ``gyro_tol`` and whose specific-force scatter is below ``acc_std_tol``."""
    n = 0.0
    while n < max_s:
        s = (t > t0 + n) & (t <= t0 + n + block_s)
        if s.sum() < 2:
            break
        if np.linalg.norm(gyro[s].mean(axis=0)) > gyro_tol_radps or np.max(acc[s].std(axis=0)) > acc_std_tol_mps2:
            break
        n += block_s
    return n


def _body_rotation(gyro, h):
    """``prod_n Exp(w_n h_n)`` by GTSAM, sample by sample (the reference of `body_rotations`)."""
    R = gtsam.Rot3()
    for w, dt in zip(gyro, h):
        R = R.compose(gtsam.Rot3.Expmap(w * dt))
    return R.matrix()


def _expmap_many(phi: np.ndarray) -> np.ndarray:
    """Rodrigues' formula for rotation vectors (..., 3) -> (..., 3, 3), series near zero."""
    th2 = np.einsum("...i,...i->...", phi, phi)
    th = np.sqrt(th2)
    small = th < 1e-6
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    K = np.zeros(phi.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -phi[..., 2], phi[..., 1], -phi[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = phi[..., 2], -phi[..., 1], phi[..., 0]
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def body_rotations(gyro, h, i0, i1) -> np.ndarray:
    """``prod_{n = i0+1 .. i1} Exp(gyro_n h_n)`` for each interval (arrays ``i0``, ``i1``),
    (m, 3, 3): the same products as `_body_rotation`, vectorized over the intervals of
    equal sample count (a Python loop over 180,000 samples of a 30-min drive took ~1.5 s)."""
    i0, i1 = np.asarray(i0, int), np.asarray(i1, int)
    out = np.empty((i0.size, 3, 3))
    n_s = i1 - i0
    for n in np.unique(n_s):
        g = np.flatnonzero(n_s == n)
        P = np.broadcast_to(np.eye(3), (g.size, 3, 3)).copy()
        if n > 0:
            idx = i0[g, None] + 1 + np.arange(n)
            E = _expmap_many(gyro[idx] * h[idx][..., None])
            for j in range(n):
                P = P @ E[:, j]
        out[g] = P
    return out


def initial_states(t_nodes, fix_t_gps_s, fix_r_ant_e, imu_data, lever_ant_b, align_s: float = 10.0):
    """Initial ``(T_e_b list, v_e list)`` per node from fixes (antenna positions) and IMU.

    ``imu_data`` is a `vehnav.factors.imu.ImuData`; node times must be IMU stamps.
    """
    t_nodes = np.asarray(t_nodes, float)
    ft = np.asarray(fix_t_gps_s, float)
    fr = np.asarray(fix_r_ant_e, float)
    ok = np.all(np.isfinite(fr), axis=1)
    ft, fr = ft[ok], fr[ok]
    lever = np.asarray(lever_ant_b, float)

    def fix_at(t, tol=1e-3):
        i = int(np.searchsorted(ft, t - tol))
        return fr[i] if i < ft.size and abs(ft[i] - t) <= tol else None

    def vel_at(t):
        a, b = fix_at(t - 1.0), fix_at(t + 1.0)
        if a is not None and b is not None:
            return (b - a) / 2.0
        a, b = fix_at(t), fix_at(t + 1.0)
        if a is not None and b is not None:
            return b - a
        a, b = fix_at(t - 1.0), fix_at(t)
        return None if a is None or b is None else b - a

    it, gyro, acc, h = imu_data.t, imu_data.gyro, imu_data.acc, imu_data.h
    W = frames.earth_rate_e()
    # first node: alignment on the first seconds of IMU data
    t0 = t_nodes[0]
    s = (it > t0 - 1e-9) & (it <= t0 + align_s + 1e-9)
    r0_ant = fix_at(t0)
    if r0_ant is None:
        raise ValueError(f"no GNSS fix at the first node ({t0}): cannot initialise")
    v0 = vel_at(t0)
    v0 = np.zeros(3) if v0 is None else v0
    still = still_window_s(it, gyro, acc, t0)
    if still >= align_s:
        # gyrocompassing: as long a standstill as there is (the azimuth error scales with
        # the gyro noise of the mean, ARW / sqrt(T), against 15 deg/h cos(lat))
        s = (it > t0 - 1e-9) & (it <= t0 + still + 1e-9)
        R = coarse_alignment_static(gyro[s].mean(axis=0), acc[s].mean(axis=0), r0_ant)
        v0 = np.zeros(3)
    else:
        R = coarse_alignment_moving(acc[s].mean(axis=0), v0, r0_ant)
    Ts, vs = [], []
    r, v = r0_ant - R @ lever, v0
    i_node = np.searchsorted(it, t_nodes - 1e-7)
    R_body = body_rotations(gyro, h, i_node[:-1], i_node[1:])
    for k, t in enumerate(t_nodes):
        if k:
            i0, i1 = int(i_node[k - 1]), int(i_node[k])
            seg = slice(i0 + 1, i1 + 1)
            T = t - t_nodes[k - 1]
            R_prev = R
            R = frames.R3(frames.OMEGA_IE_RADPS * T) @ R_prev @ R_body[k - 1]
            # mean specific force in e over the interval (attitude at the two ends), gravity, Coriolis
            f_e = 0.5 * (R_prev + R) @ acc[seg].mean(axis=0)
            a_e = f_e + frames.normal_gravity_e(r) - 2.0 * np.cross(W, v)
            r_prop, v_prop = r + v * T + 0.5 * a_e * T * T, v + a_e * T
            fx, fv = fix_at(t), vel_at(t)
            r = r_prop if fx is None else fx - R @ lever
            v = v_prop if fv is None else fv
        Ts.append(gtsam.Pose3(gtsam.Rot3(R), r))
        vs.append(np.array(v, float))
    return Ts, vs
