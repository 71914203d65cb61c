"""On-board vehicle sensors from the truth: wheel speeds, G sensors (GL1/GL2), yaw rate
sensor, and the true side-slip angles.

Everything here is computed from the same smooth IMU truth (`Trajectory`) plus the true
mounting (eq (1) b->v, eq (2) b->GY) and lever arms, so the streams are consistent with
the IMU and with each other. Like the IMU's, each wheel and GL/YRS sample stamped ``t``
is the average over ``(t - dt, t]`` (wheel speeds: pulses counted over the interval;
GL/YRS: anti-alias averaging), the convention of `vehnav.models` (eq (16) integrates
interval averages); computed by Gauss-Legendre quadrature of the smooth truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vehnav import frames
from vehnav.config import GlyrsSpec, WheelSpec
from vehnav.sim.imu import gauss_markov
from vehnav.sim.scenario import BuiltScenario
from vehnav.sim.trajectory import angular_rate_ib_b, point_kinematics

SQRT_HALF = math.sqrt(0.5)


def point_velocity_v(b: BuiltScenario, t_rel_s, point_v_m, kin=None):
    """Velocity (w.r.t. the ground) of a body point given in v relative to the CG, in the v frame."""
    tr = b.trajectory
    kin = tr.kinematics(t_rel_s) if kin is None else kin
    lever_b = b.geometry.lever_b(point_v_m)
    _, v_p_e, _ = point_kinematics(tr, kin, lever_b, with_acc=False)
    R_v_e = b.geometry.R_v_b() @ np.swapaxes(kin.R_e_b, 1, 2)
    return np.einsum("nij,nj->ni", R_v_e, v_p_e), kin


def side_slip(b: BuiltScenario, t_rel_s):
    """True side-slip angles [rad]: ``atan2(v_x, v_y)`` of the rear-axle centre (the paper's
    ``beta_r``, eq (11), positive when the rear axle moves to the right), the front-axle
    centre and the CG, in the v frame; plus the CG's ground speed [m/s]."""
    p, g = b.params, b.geometry
    out = {}
    kin = b.trajectory.kinematics(t_rel_s)
    for name, pt in (("rear", g.rear_axle_v(p)), ("front", g.rear_axle_v(p) + [0.0, p.wheelbase_m, 0.0]),
                     ("cg", np.zeros(3))):
        v_v, _ = point_velocity_v(b, t_rel_s, pt, kin)
        out[name] = np.arctan2(v_v[:, 0], v_v[:, 1])
        if name == "cg":
            out["speed_mps"] = np.hypot(v_v[:, 0], v_v[:, 1])
    return out


# --- wheel speed sensors -----------------------------------------------------------------
@dataclass(frozen=True)
class WheelErrorModel:
    """True wheel-speed errors. ``radius_scale_error``: the ABS converts wheel rotation with
    a nominal radius, the rolling radius is larger by this fraction, so every wheel reads
    ``(1 + e)`` times its rolling speed; eq (22)'s ``S`` (``S V_WSS = v``) is ``1 / (1 + e)``.
    Below ``min_speed_mps`` an ABS sensor produces no pulses: it reads exactly zero.
    ``longitudinal_slip``: the wheels read their tyres' longitudinal slip ``1 + kappa`` (the
    physics; the paper's WSS model has no slip term). False is a diagnostic drive whose
    wheel speeds follow the paper's model: the same vehicle motion, the slip left out."""

    radius_scale_error: float = 0.015
    quantum_mps: float = 1.0 / 64.0 / 3.6      # 1/64 km/h, a common CAN resolution
    min_speed_mps: float = 0.15
    longitudinal_slip: bool = True


def interval_average(func, t_end_s, dt_s: float, n_nodes: int = 3) -> np.ndarray:
    """Average of ``func(t) -> (m, k)`` over ``(t - dt, t]`` for each ``t`` (Gauss-Legendre;
    3 nodes are exact for polynomials to degree 5: ample over 50 ms of the smooth truth)."""
    x, w = np.polynomial.legendre.leggauss(n_nodes)
    te = np.asarray(t_end_s, float)
    tn = (te[:, None] - 0.5 * dt_s) + (0.5 * dt_s) * x[None, :]
    vals = np.asarray(func(tn.ravel()))
    vals = vals.reshape(te.size, n_nodes, -1)
    return 0.5 * np.einsum("j,njk->nk", w, vals)


def rolling_speeds(b: BuiltScenario, t_rel_s, with_slip: bool = True) -> np.ndarray:
    """Instantaneous rolling speeds (FL, FR, RL, RR) [m/s] of the four wheels.

    Each wheel's rolling speed is that of its own centre: the component of the centre's
    ground velocity along the wheel's heading (the front wheels turned by the steering
    angle), times ``1 + kappa`` (longitudinal slip from the tyre model). A laterally sliding
    wheel therefore reads less than the vehicle's speed; inner and outer wheels differ by
    yaw rate times half the track. ``with_slip=False``: the same without ``1 + kappa``.
    """
    t = np.asarray(t_rel_s, float)
    p, g, d = b.params, b.geometry, b.dyn
    delta = np.interp(t, d.t_s, d.steer_rad)
    kappa_f = np.interp(t, d.t_s, d.kappa_front) if with_slip else np.zeros_like(t)
    kappa_r = np.interp(t, d.t_s, d.kappa_rear) if with_slip else np.zeros_like(t)
    rolling = np.empty((t.size, 4))
    kin = b.trajectory.kinematics(t)
    for i, c in enumerate(g.wheel_centres_v(p)):
        v_v, _ = point_velocity_v(b, t, c, kin)
        if i < 2:
            rolling[:, i] = (-np.sin(delta) * v_v[:, 0] + np.cos(delta) * v_v[:, 1]) * (1.0 + kappa_f)
        else:
            rolling[:, i] = v_v[:, 1] * (1.0 + kappa_r)
    return rolling


def wheel_speeds(b: BuiltScenario, t_rel_s, spec: WheelSpec, rng: np.random.Generator,
                 model: WheelErrorModel = WheelErrorModel()):
    """Measured (FL, FR, RL, RR) wheel speeds [m/s] at ``t_rel_s`` (uniform at
    ``spec.rate_hz``) and the true interval-average rolling speeds: radius scale error,
    white noise ``spec.sigma_mps``, quantization, exactly zero below ``min_speed_mps``."""
    dt = 1.0 / spec.rate_hz
    rolling = interval_average(lambda tq: rolling_speeds(b, tq, model.longitudinal_slip), t_rel_s, dt)
    noise = spec.sigma_mps * rng.standard_normal(rolling.shape)
    meas = np.round(((1.0 + model.radius_scale_error) * rolling + noise) / model.quantum_mps) * model.quantum_mps
    meas = np.where(np.abs(rolling) < model.min_speed_mps, 0.0, np.abs(meas))
    return meas, rolling


def effective_scale(b: BuiltScenario, t_rel_s, rolling: np.ndarray, spec: WheelSpec,
                    model: WheelErrorModel, min_speed_mps: float = 0.5) -> float:
    """The constant ``S`` that best fits eq (22) ``S v_WSS = v`` to this drive's noise-free
    wheel speeds: least squares of the rear-axle centre's forward speed ``v`` (the mean of
    the slip-free rear rolling speeds) on the rear-wheel average ``v_WSS`` of
    ``(1 + e) rolling`` (slip included when the model has it), over the samples above
    ``min_speed_mps``. With slip this is not ``1 / (1 + e)``: it is what a WSS scale
    without a slip term can recover (the tyre's mean drive slip is in it).
    ``rolling``: `wheel_speeds`'s second output at ``t_rel_s``."""
    dt = 1.0 / spec.rate_hz
    # without slip ``rolling`` is already the slip-free average (`wheel_speeds`)
    free = (interval_average(lambda tq: rolling_speeds(b, tq, with_slip=False), t_rel_s, dt)
            if model.longitudinal_slip else np.asarray(rolling, float))
    v = 0.5 * (free[:, 2] + free[:, 3])
    w = (1.0 + model.radius_scale_error) * 0.5 * (rolling[:, 2] + rolling[:, 3])
    m = np.abs(w) > min_speed_mps
    if not m.any():
        return 1.0 / (1.0 + model.radius_scale_error)
    return float(v[m] @ w[m] / (w[m] @ w[m]))


# --- G sensors and yaw rate sensor ---------------------------------------------------------
def gl_axes_from_fxy(f_x, f_y):
    """Eq (4) inverted: GL1 = (f_x - f_y) cos(pi/4), GL2 = (f_x + f_y) cos(pi/4)."""
    return (f_x - f_y) * SQRT_HALF, (f_x + f_y) * SQRT_HALF


def glyrs_truth(b: BuiltScenario, t_rel_s):
    """True (f_x, f_y) specific force at the GL/YRS unit in the GY frame and the GY z rate
    (inertial, w_ib projected on GY z), eqs (2)(4)."""
    tr = b.trajectory
    kin = tr.kinematics(t_rel_s)
    lever_b = b.geometry.lever_b(b.geometry.glyrs_v_m)
    r_p, v_p, a_p = point_kinematics(tr, kin, lever_b)
    om = frames.OMEGA_IE_E
    acc_i = a_p + 2.0 * np.cross(om, v_p) + np.cross(om, np.cross(om, r_p)) - frames.gravitation_e(r_p)
    R_gy_e = b.geometry.R_gy_b() @ np.swapaxes(kin.R_e_b, 1, 2)
    f_gy = np.einsum("nij,nj->ni", R_gy_e, acc_i)
    w_gy = angular_rate_ib_b(kin) @ b.geometry.R_gy_b().T
    return f_gy, w_gy


@dataclass
class GlyrsErrors:
    gl_bias_mps2: np.ndarray     # (n, 2) Gauss-Markov biases of GL1, GL2
    yrs_bias_radps: np.ndarray   # (n,)


def glyrs(b: BuiltScenario, t_rel_s, spec: GlyrsSpec, rng: np.random.Generator):
    """Measured (GL1, GL2, YRS) at ``t_rel_s`` (uniform at ``spec.rate_hz``; interval
    averages over ``(t - dt, t]``), the error-free values, and the bias processes."""
    t = np.asarray(t_rel_s, float)
    dt = 1.0 / spec.rate_hz
    avg = interval_average(lambda tq: np.hstack(glyrs_truth(b, tq)), t, dt)
    f_gy, w_gy = avg[:, :3], avg[:, 3:]
    gl1, gl2 = gl_axes_from_fxy(f_gy[:, 0], f_gy[:, 1])
    bgl = gauss_markov(rng, t.size, 2, dt, spec.gl_bias_sigma_mps2, spec.gl_bias_tau_s)
    byrs = gauss_markov(rng, t.size, 1, dt, spec.yrs_bias_sigma_radps, spec.yrs_bias_tau_s)[:, 0]
    meas = np.stack([gl1 + bgl[:, 0] + spec.gl1_sigma_mps2 * rng.standard_normal(t.size),
                     gl2 + bgl[:, 1] + spec.gl2_sigma_mps2 * rng.standard_normal(t.size),
                     w_gy[:, 2] + byrs + spec.yrs_sigma_radps * rng.standard_normal(t.size)], axis=-1)
    truth = np.stack([gl1, gl2, w_gy[:, 2]], axis=-1)
    return meas, truth, GlyrsErrors(bgl, byrs)
