"""Vehicle constraints from whatever sensors a car has (not the paper's; `vehnav.strategies`).

Pure numpy, shared by the filter (`vehnav.ekf.constraint_updates`) and the graph
(`vehnav.factors.constraints`). Perturbation conventions: `vehnav.models`.

* **NHC** (non-holonomic constraints): the velocity of the vehicle at the constraint point
  (the rear-axle centre, lever arm ``lever_b`` from the IMU; 0 when unknown) in the vehicle
  frame v has no lateral (x) and no vertical (z) component. The b -> v mounting is eq (1)'s
  ``angles_bv`` (estimated: a few degrees of mounting make ``tan(angle) * speed`` of
  apparent side or vertical velocity, which the GNSS velocity observes).
  ``V^v = R_v_b (R_b_e v_e + w_eb_b x lever_b)`` is `vehnav.models.wss.predicted_velocity_v`
  (eq (22) with the lever arm); the residual is ``0 - V^v_{x,z}``.
* **Speed**: with a vehicle speed ``v_fwd`` (wheel speeds: the mean of the wheels used,
  `wheel_speed`), the forward row ``v_fwd - V^v_y / S`` with the WSS scale ``S``
  (eq (24) divided form, `vehnav.models.wss.wss_residual`; the filter uses the paper form).
* **ZUPT / ZARU**: at a standstill detected from the IMU (`is_static`: the scatter of the
  gyro and accelerometer means of a window's quarters; with wheels also every wheel below a
  threshold) the
  IMU velocity is zero and the gyro reads the Earth rate plus its bias:
  ``z = w_mean - b_g - R_b_e w_ie`` (`zaru_residual`).
"""

from __future__ import annotations

import numpy as np

from vehnav import frames
from vehnav.models import wss as W

_W_IE = frames.earth_rate_e()


def nhc_residual(angles_bv_rad, R_e_b, v_e, omega_eb_b_radps, lever_b_m, S: float = 1.0, v_fwd_mps=None,
                 form: str = "divided"):
    """NHC rows (x, z), and with a forward speed ``v_fwd_mps`` the speed row (y), in the
    order x, [y,] z. Returns ``(z, J, rows)``: ``J`` as `vehnav.models.wss.wss_residual`
    (keys ``S``, ``v_e``, ``eps_e``, ``angles_bv``, ``omega_eb_b``, ...), restricted to ``rows``."""
    V_WSS = np.array([0.0, 0.0 if v_fwd_mps is None else float(v_fwd_mps), 0.0])
    z, J = W.wss_residual(S, V_WSS, angles_bv_rad, R_e_b, v_e, omega_eb_b_radps, lever_b_m, form,
                          lateral_from_wheels=False, vertical_from_wheels=False)
    rows = [0, 2] if v_fwd_mps is None else [0, 1, 2]
    return z[rows], {k: np.asarray(v)[rows] for k, v in J.items()}, rows


def wheel_speed(speeds_mps, use: str) -> float:
    """The vehicle speed from the wheel speeds (fl, fr, rl, rr): the mean of the ``use``d
    wheels ("rear": the rear-axle centre's speed exactly; "front", "all": approximations
    that read high in turns by ``1/cos(steer)``)."""
    s = np.asarray(speeds_mps, float)
    cols = {"rear": [2, 3], "front": [0, 1], "all": [0, 1, 2, 3]}[use]
    return float(np.mean(s[..., cols], axis=-1))


def static_window(t_end_gps_s: float, imu, wheels, opt):
    """The standstill test (`is_static`) over the ``opt.zupt_window_s`` of IMU (and wheel)
    samples ending at ``t_end_gps_s``, shared by the filter and the graph: ``(static, the IMU
    sample slice, its gyro samples, the window's duration [s])``."""
    t = imu.t_gps_s
    sel = slice(np.searchsorted(t, t_end_gps_s - opt.zupt_window_s, side="right"),
                np.searchsorted(t, t_end_gps_s, side="right"))
    w_win = None
    if wheels is not None:
        wt = wheels.t_gps_s
        w_win = wheels.speed_mps[np.searchsorted(wt, t_end_gps_s - opt.zupt_window_s, side="right"):
                                 np.searchsorted(wt, t_end_gps_s, side="right")]
    gyro = imu.gyro_radps[sel]
    static = is_static(gyro, imu.acc_mps2[sel], opt.zupt_gyro_std_radps, opt.zupt_acc_std_mps2, w_win)
    T_s = (sel.stop - sel.start) * float(np.median(np.diff(t[sel]))) if sel.stop - sel.start > 1 else 0.0
    return static, sel, gyro, T_s


def is_static(gyro_radps, acc_mps2, gyro_std_radps: float, acc_std_mps2: float, wheels_mps=None,
              wheel_rest_mps: float = 0.05, parts: int = 4) -> bool:
    """Standstill over a window of IMU samples: the window cut into ``parts`` and the scatter
    of the parts' means below the thresholds on every axis (a bias does not matter, engine
    vibration averages out -- per-sample scatter at rest on a real car is 0.05 rad/s --,
    turning and accelerating change the means), and, with wheel speeds, every wheel below
    ``wheel_rest_mps``."""
    g, a = np.asarray(gyro_radps, float), np.asarray(acc_mps2, float)
    n = g.shape[0] // parts
    if n < 2:
        return False
    gm = g[:n * parts].reshape(parts, n, 3).mean(axis=1)
    am = a[:n * parts].reshape(parts, n, 3).mean(axis=1)
    still = bool(np.all(gm.std(axis=0) < gyro_std_radps) and np.all(am.std(axis=0) < acc_std_mps2))
    if wheels_mps is not None and np.size(wheels_mps):
        still &= bool(np.all(np.abs(np.asarray(wheels_mps, float)) < wheel_rest_mps))
    return still


def zaru_residual(gyro_mean_radps, gyro_bias_radps, R_e_b):
    """Zero angular rate: ``w_mean - b_g - R_b_e w_ie`` [rad/s] (3,) and its Jacobians
    w.r.t. ``b_g`` (-I) and ``eps_e`` (``-R_b_e [w_ie x]``... as ``d(R_b_e w)/d eps``)."""
    R = np.asarray(R_e_b, float)
    w_b = R.T @ _W_IE
    z = np.asarray(gyro_mean_radps, float) - np.asarray(gyro_bias_radps, float) - w_b
    # R_e_b -> (I + [eps x]) R_e_b: R_b_e w -> R_b_e (I - [eps x]) w = R_b_e w + R_b_e [w x] eps
    return z, {"gyro_bias": -np.eye(3), "eps_e": -R.T @ frames.skew(_W_IE)}
