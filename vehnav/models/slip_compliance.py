"""Tyre-slip compliance: the case I constraints of eq (12) that hold in ordinary driving
(strategy 5; beyond the paper).

Eq (12) says the rear-axle centre moves straight ahead at the wheel speed: lateral and
vertical velocity 0 (the non-holonomic constraints), forward ``S v_WSS`` (eqs (9), (22)).
Two tyre physics break it in every corner and every acceleration, long before a slide:

* **lateral (rear-axle side slip)**: in the linear tyre range the rear slip angle is the
  rear lateral force over the cornering stiffness, and that force is a fixed share of the
  vehicle's lateral specific force, so ``beta_r = k_lat f_x^v``: the rear axle's lateral
  velocity is ``k_lat f_x^v v_y^v`` (``f^v`` the specific force in v, X right, Y forward;
  ``k_lat`` in rad per m/s^2, about -0.005 for a sedan: the axle drifts to the outside);
* **longitudinal (driven-wheel slip)**: a driven or braked wheel turns faster or slower
  than the ground by the slip ratio ``kappa``, in the linear range proportional to its
  longitudinal force. That force is a share of the vehicle's ``m f_y^v``, but a different
  share in traction (all of it on a driven axle, none on an undriven one) and in braking
  (the brake balance). The driven wheels also carry the road load (rolling resistance and
  drag), which the specific force does not see: the tyres' force is ``m (f_y^v + c)`` with
  ``c`` the road load `road_load_mps2`, ``VehicleOptions.slip_road_load_mps2 +
  slip_road_drag_per_m v^2`` (cars: 0.1-0.25 m/s^2 at 10-25 m/s), so
  ``v_WSS = v_y^v (1 + k_drive max(g, 0) + k_brake min(g, 0))``, ``g = f_y^v + c`` (a light
  deceleration is still traction at the rear; with ``c = 0`` the constant part of the drive
  slip goes into ``S``).

The constraint residual at the rear-axle centre with ``pred = R_v_b (R_b_e v_e + w_eb_b x
lever_b)`` (eq (22)), in the paper's form of eq (24)::

    z_x = k_lat f_x pred_y - pred_x
    z_y = S v_WSS - (1 + kappa) pred_y,    kappa = k_drive max(g, 0) + k_brake min(g, 0)
    z_z = - pred_z

It vanishes at the truth in the linear tyre range; with ``k = 0`` it is eq (24) of case I
exactly. ``k = (k_lat, k_drive, k_brake)``: rad per m/s^2, then 1 per m/s^2. ``f^v = R_v_b f^b``
with ``f^b`` the IMU's bias-corrected specific force (a measured input) and ``R_v_b`` the
estimated b-v angles, differentiated with them: a b-v roll error ``d_beta`` puts
``g d_beta`` into ``f_x^v`` and a side slip ``k_lat g d_beta v`` into the lateral row, the
signature of a b-v heading error (``d_gamma v``), so the two angles trade off through
``k_lat`` and the heading's sigma must carry the roll's.
"""

from __future__ import annotations

import numpy as np

from vehnav.models import misalignment
from vehnav.models import wss as W


def specific_force_v(f_b_mps2, angles_bv_rad) -> np.ndarray:
    """``f^v = R_v_b f^b`` [m/s^2]: the regressors of the slip compliances."""
    return misalignment.dcm(angles_bv_rad) @ np.asarray(f_b_mps2, float)


def road_load_mps2(rolling_mps2: float, drag_per_m: float, v_mps: float) -> float:
    """The road load the driven wheels carry, as a specific force [m/s^2]: rolling
    resistance plus aerodynamic drag, ``c_rr g + rho C_d A v^2 / (2 m)`` (``v_mps`` the
    wheel speed, a measured input)."""
    return float(rolling_mps2 + drag_per_m * v_mps * v_mps)


def regressors(f_v_mps2, road_load_mps2: float = 0.0) -> np.ndarray:
    """``d (k_lat f_x, kappa) / d k`` (2, 3) from ``f^v``: row 0 the side slip, row 1 the
    slip ratio (module docstring) with the traction specific force ``f_y + road_load``."""
    f = np.asarray(f_v_mps2, float)
    g = f[1] + road_load_mps2
    return np.array([[f[0], 0.0, 0.0], [0.0, max(g, 0.0), min(g, 0.0)]])


def given_slip_residual(S, v_wss_mps, tan_beta, kappa, angles_bv_rad, R_e_b, v_e, omega_eb_b_radps=None,
                        lever_b_m=None):
    """The module's residual with the side slip ``tan(beta_r)`` and slip ratio ``kappa``
    given (a benchmark's truth) instead of modelled; ``J["k"]`` is zero."""
    z, J, _ = _residual(S, v_wss_mps, tan_beta, kappa, angles_bv_rad, R_e_b, v_e, omega_eb_b_radps, lever_b_m)
    return z, J


def _residual(S, v_wss_mps, tan_beta, kappa, angles_bv_rad, R_e_b, v_e, omega_eb_b_radps, lever_b_m):
    """``(z, J, pred)`` of the module docstring's rows for a given side slip and slip ratio."""
    pred = W.predicted_velocity_v(angles_bv_rad, R_e_b, v_e, omega_eb_b_radps, lever_b_m)
    Jp = W.predicted_velocity_v_jacobians(angles_bv_rad, R_e_b, v_e, omega_eb_b_radps, lever_b_m)
    z = np.array([tan_beta * pred[1] - pred[0], S * v_wss_mps - (1.0 + kappa) * pred[1], -pred[2]])
    M = np.array([[-1.0, tan_beta, 0.0], [0.0, -(1.0 + kappa), 0.0], [0.0, 0.0, -1.0]])
    J = {name: M @ v for name, v in Jp.items() if name != "lever_b"}
    J["S"] = np.array([0.0, v_wss_mps, 0.0])
    J["k"] = np.zeros((3, 3))
    return z, J, pred


def row_variances(lateral_sigma_mps: float, vertical_sigma_mps: float, wheel_var_mps2: float, f_v_mps2,
                  v_mps: float, model_sigma=(0.0, 0.0)) -> np.ndarray:
    """The three rows' noise variances [m^2/s^2]: the lateral row ``lateral_sigma^2``, the
    vertical ``vertical_sigma^2``, the forward row the wheel average's ``wheel_var``; the
    lateral and forward rows plus the
    compliance model's own error, ``(s_lat |f_x| v)^2`` and ``(s_long |f_y| v)^2`` with
    ``model_sigma = (s_lat, s_long)`` (rad, resp. 1, per m/s^2): the side slip and slip ratio
    the model predicts are uncertain in proportion to the force that causes them (the linear
    tyre range bends towards the friction limit). ``v_mps``: the wheel speed, ``f^v`` as in
    `regressors`. The same in the filter and the graph (the filter's paper form scales only
    the wheel noise by ``S^2``)."""
    f = np.asarray(f_v_mps2, float)
    s_lat, s_long = model_sigma
    return np.array([lateral_sigma_mps**2 + (s_lat * f[0] * v_mps) ** 2,
                     wheel_var_mps2 + (s_long * f[1] * v_mps) ** 2,
                     vertical_sigma_mps**2])


def slip_force_derivatives(f_v_mps2, k, road_load_mps2: float = 0.0) -> np.ndarray:
    """``d (k_lat f_x, kappa) / d f^v`` (2, 3) at the compliances ``k`` (`regressors`'
    rows times ``k``; at ``g = 0`` the traction side)."""
    f = np.asarray(f_v_mps2, float)
    k = np.asarray(k, float)
    g = f[1] + road_load_mps2
    return np.array([[k[0], 0.0, 0.0], [0.0, k[1] if g >= 0.0 else k[2], 0.0]])


def compliant_residual(S, v_wss_mps, k, f_b_mps2, angles_bv_rad, R_e_b, v_e, omega_eb_b_radps=None,
                       lever_b_m=None, road_load_mps2: float = 0.0):
    """Case I residual with the slip compliances ``k = (k_lat, k_drive, k_brake)``
    (module docstring) and its Jacobians; ``f_b_mps2``: the bias-corrected specific force
    in b, rotated into v by ``angles_bv_rad`` (`specific_force_v`).

    Returns ``(z, J)``; ``J`` holds the derivatives of ``z`` w.r.t. a perturbation of each
    argument, as `vehnav.models.wss.wss_residual`: ``v_e``, ``eps_e`` (left, in e),
    ``angles_bv`` (the rotation of ``f^b`` included) [, ``omega_eb_b``] (3x3), ``S`` (3,)
    and ``k`` (3x3). It is `given_slip_residual` with the modelled side slip (small angle)
    and slip ratio.
    """
    f_b = np.asarray(f_b_mps2, float)
    f_v = specific_force_v(f_b, angles_bv_rad)
    A = regressors(f_v, road_load_mps2)
    beta, kappa = A @ np.asarray(k, float)
    z, J, pred = _residual(S, v_wss_mps, beta, kappa, angles_bv_rad, R_e_b, v_e, omega_eb_b_radps, lever_b_m)
    J["k"] = np.vstack([pred[1] * A[0], -pred[1] * A[1], np.zeros(3)])
    dslip_dang = slip_force_derivatives(f_v, k, road_load_mps2) @ misalignment.rotate_jacobian(angles_bv_rad, f_b)
    J["angles_bv"] = J["angles_bv"] + np.vstack([pred[1] * dslip_dang[0], -pred[1] * dslip_dang[1], np.zeros(3)])
    return z, J
