"""The true trajectory of the IMU: smooth ECEF position and attitude, exact derivatives.

The vehicle dynamics are integrated at the knots (100 Hz); the truth is *defined* as the
quintic interpolating spline through the knots (C^4 while moving), so position, velocity,
acceleration, attitude and angular rate are exact derivatives of one smooth function and
every sensor is synthesized from the same truth. Position is splined in ECEF (as offsets
from a reference point, to keep round-off at the nanometre level); attitude as the
roll/pitch/azimuth of b with respect to local ENU at the IMU point (azimuth unwrapped).
A static prefix (the vehicle at rest until it first moves) is held exactly constant and
joined to the moving spline with zero first and second derivatives, so the vehicle is
exactly at rest there (velocity and angular rate w.r.t. e exactly zero).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from vehnav import frames


@dataclass
class Kinematics:
    """Truth of the IMU point at a set of times (n rows)."""

    t_s: np.ndarray
    r_e: np.ndarray           # (n, 3) ECEF position [m]
    v_e: np.ndarray           # (n, 3) velocity w.r.t. e, in e [m/s]
    a_e: np.ndarray           # (n, 3) second time derivative of r_e [m/s^2]
    R_e_b: np.ndarray         # (n, 3, 3)
    w_eb_b: np.ndarray        # (n, 3) angular rate of b w.r.t. e, in b [rad/s]


def _euler_rates_to_w_nb_b(rpa, rpa_dot):
    """Angular rate of b w.r.t. n, in b, from (roll, pitch, azimuth) and their rates.

    ``R_n_b = R3(az) R1(-pitch) R2(-roll)`` (frames.R_n_b_from_rpa) is, as active rotations,
    ``Rz(-az) Rx(pitch) Ry(roll)``, hence
    ``w_nb_b = Ry(roll)^T (Rx(pitch)^T (0, 0, -az') + (pitch', 0, 0)) + (0, roll', 0)``.
    """
    r, p = rpa[..., 0], rpa[..., 1]
    rd, pd, azd = rpa_dot[..., 0], rpa_dot[..., 1], rpa_dot[..., 2]
    cr, sr, cp, sp = np.cos(r), np.sin(r), np.cos(p), np.sin(p)
    x = pd
    y = -azd * sp
    z = -azd * cp
    return np.stack([cr * x - sr * z, y + rd, sr * x + cr * z], axis=-1)


def transport_rate_n(r_e, v_e):
    """``w_en_n`` (ENU) of the local-level frame moving with the point: (-lat', lon' cos lat, lon' sin lat)."""
    llh = frames.ecef_to_llh(r_e)
    lat, h = llh[..., 0], llh[..., 2]
    Ren = frames.R_e_n(lat, llh[..., 1])
    v_n = np.einsum("...ji,...j->...i", Ren, v_e)
    s2 = np.sin(lat) ** 2
    w = np.sqrt(1.0 - frames.E2 * s2)
    m_rad = frames.A_M * (1.0 - frames.E2) / w**3
    n_rad = frames.A_M / w
    lat_dot = v_n[..., 1] / (m_rad + h)
    lon_dot = v_n[..., 0] / ((n_rad + h) * np.cos(lat))
    return np.stack([-lat_dot, lon_dot * np.cos(lat), lon_dot * np.sin(lat)], axis=-1), Ren, llh


class Trajectory:
    """Smooth truth of the IMU (position in e, attitude of b), built from knots."""

    def __init__(self, t_s: np.ndarray, r_e: np.ndarray, rpa_b: np.ndarray):
        t_s = np.asarray(t_s, float)
        r_e = np.asarray(r_e, float)
        rpa = np.asarray(rpa_b, float).copy()
        rpa[:, 2] = np.unwrap(rpa[:, 2])
        self.t0_s, self.t_end_s = float(t_s[0]), float(t_s[-1])
        self.r_ref_e = r_e[0].copy()
        y = np.hstack([r_e - self.r_ref_e, rpa])
        moving = np.any(y != y[0], axis=1)
        self._static = y[0].copy()
        if not moving.any():             # at rest throughout
            self.t_on_s = self.t_end_s + 1.0
            self._spl = None
            return
        i_on = max(int(np.argmax(moving)) - 1, 0)      # last static knot
        end_static = not np.any(y[-3:] != y[-1])
        self.t_on_s = float(t_s[i_on])
        zero = np.zeros(6)
        bc_end = [(1, zero), (2, zero)] if end_static else [(3, zero), (4, zero)]
        self._spl: BSpline = make_interp_spline(t_s[i_on:], y[i_on:], k=5, bc_type=([(1, zero), (2, zero)], bc_end))
        self._d = [self._spl.derivative(n) for n in (1, 2)]

    def _y(self, t, nu: int):
        t = np.asarray(t, float)
        if np.any(t < self.t0_s - 1e-9) or np.any(t > self.t_end_s + 1e-9):
            raise ValueError(f"time outside the trajectory [{self.t0_s}, {self.t_end_s}]")
        if self._spl is None:
            return np.broadcast_to(self._static if nu == 0 else np.zeros(6), t.shape + (6,)).copy()
        spl = self._spl if nu == 0 else self._d[nu - 1]
        out = spl(np.maximum(t, self.t_on_s))
        static = t < self.t_on_s
        if np.any(static):
            out[static] = self._static if nu == 0 else 0.0
        return out

    def kinematics(self, t_s) -> Kinematics:
        """Exact truth at times ``t_s`` (vectorized)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        y0, y1, y2 = self._y(t, 0), self._y(t, 1), self._y(t, 2)
        r_e = self.r_ref_e + y0[:, :3]
        v_e, a_e = y1[:, :3], y2[:, :3]
        rpa, rpa_dot = y0[:, 3:], y1[:, 3:]
        w_en_n, Ren, _ = transport_rate_n(r_e, v_e)
        R_n_b = frames.R_n_b_from_rpa(rpa[:, 0], rpa[:, 1], rpa[:, 2])
        R_e_b = Ren @ R_n_b
        w_eb_b = np.einsum("nji,nj->ni", R_n_b, w_en_n) + _euler_rates_to_w_nb_b(rpa, rpa_dot)
        return Kinematics(t_s=t, r_e=r_e, v_e=v_e, a_e=a_e, R_e_b=R_e_b, w_eb_b=w_eb_b)

    def angular_acceleration_b(self, t_s, h_s: float = 1e-4):
        """d/dt of ``w_eb_b`` (central difference of the exact rate; for lever-arm terms)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        tp = np.minimum(t + h_s, self.t_end_s)
        tm = np.maximum(t - h_s, self.t0_s)
        return (self.kinematics(tp).w_eb_b - self.kinematics(tm).w_eb_b) / (tp - tm)[:, None]


def specific_force_b(kin: Kinematics) -> np.ndarray:
    """``f_b = R_b_e (a_e + 2 Omega x v_e + Omega x (Omega x r_e) - gravitation_e(r_e))``."""
    om = frames.OMEGA_IE_E
    acc_i = (kin.a_e + 2.0 * np.cross(om, kin.v_e) + np.cross(om, np.cross(om, kin.r_e))
             - frames.gravitation_e(kin.r_e))
    return np.einsum("nji,nj->ni", kin.R_e_b, acc_i)


def angular_rate_ib_b(kin: Kinematics) -> np.ndarray:
    """``w_ib_b = R_b_e w_ie_e + w_eb_b``."""
    return np.einsum("nji,j->ni", kin.R_e_b, frames.OMEGA_IE_E) + kin.w_eb_b


def point_kinematics(traj: Trajectory, kin: Kinematics, lever_b: np.ndarray, with_acc: bool = True):
    """Position, velocity (w.r.t. e, in e) and acceleration of a point rigidly attached to b.

    ``r_p = r + R l``, ``v_p = v + R (w x l)``, ``a_p = v' ... = a + R (w' x l + w x (w x l))``
    with ``w = w_eb_b``.
    """
    lever_b = np.asarray(lever_b, float)
    w = kin.w_eb_b
    wxl = np.cross(w, lever_b)
    r_p = kin.r_e + np.einsum("nij,j->ni", kin.R_e_b, lever_b)
    v_p = kin.v_e + np.einsum("nij,nj->ni", kin.R_e_b, wxl)
    if not with_acc:
        return r_p, v_p, None
    wd = traj.angular_acceleration_b(kin.t_s)
    a_p = kin.a_e + np.einsum("nij,nj->ni", kin.R_e_b, np.cross(wd, lever_b) + np.cross(w, wxl))
    return r_p, v_p, a_p
