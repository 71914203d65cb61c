"""Wheel-speed-sensor models: eqs (9)-(14), (22)-(24), with analytic Jacobians.

Conventions (see `vehnav.models` for the full list)
    * attitude perturbation: ``R_e_b -> Exp(eps) R_e_b ~ (I + [eps x]) R_e_b`` (left, in e);
      GTSAM's body perturbation ``R_e_b Exp(theta_b)`` has ``J_theta = J_eps @ R_e_b``;
    * misalignment angles ``angles_bv_rad = (alpha, beta, gamma)`` of eq (1), perturbed
      additively, exact derivatives (`vehnav.models.misalignment`);
    * ``gamma_radps`` is the paper's yaw rate: positive *clockwise* seen from above
      (turning right), i.e. ``-omega_z`` of the GY frame (Z up). Eq (5) is the correct
      rotating-frame equation only with this sign, and eq (11)'s ``- L_r gamma`` then is the
      lateral velocity of a point ``L_r`` behind the GL/YRS.
"""

from __future__ import annotations

import numpy as np

from vehnav import frames
from vehnav.models import misalignment

_E2 = np.array([0.0, 1.0, 0.0])


def _mv(A, x):
    return np.einsum("...ij,...j->...i", A, x)


def _RT(R):
    return np.swapaxes(R, -1, -2)


# --- eq (9) ------------------------------------------------------------------------------
def rear_wheel_average(v_rl_mps, v_rr_mps):
    """Eq. (9): ``v_WSS = (V_RL + V_RR) / 2`` [m/s] (vectorized)."""
    return 0.5 * (np.asarray(v_rl_mps, dtype=float) + np.asarray(v_rr_mps, dtype=float))


def interpolation_variance_factor(t_s: float, t_samples_s) -> float:
    """Variance of a linear interpolation at ``t_s`` between two samples with independent
    noise of one variance, over that variance: ``w^2 + (1 - w)^2`` for the weight ``w`` of
    the later sample (1 at a sample or outside ``t_samples_s``; 1/2 midway). The wheel
    speed at a node or filter epoch is interpolated between two wheel samples (eq (9)'s
    ``V_RL``, ``V_RR``), so its noise variance is the sample's times this."""
    t = np.asarray(t_samples_s, dtype=float)
    i = int(np.searchsorted(t, t_s, side="right"))
    if i == 0 or i >= t.size:
        return 1.0
    w = float(np.clip((t_s - t[i - 1]) / (t[i] - t[i - 1]), 0.0, 1.0))
    return w * w + (1.0 - w) * (1.0 - w)


# --- eqs (10)(11) ------------------------------------------------------------------------
def gy_velocity_in_v(V_GY, angles_bv_rad, angles_bGY_rad):
    """Eq. (10): ``V_GY^v = R_v_b R_GY_b^T V^GY`` (..., 3)."""
    R = misalignment.dcm(angles_bv_rad) @ _RT(misalignment.dcm(angles_bGY_rad))
    return _mv(R, V_GY)


def gy_velocity_in_v_jacobians(V_GY, angles_bv_rad, angles_bGY_rad) -> dict:
    """Jacobians of eq (10) w.r.t. ``V_GY`` (3x3) and both angle triples (3x3 each)."""
    R_v_b = misalignment.dcm(angles_bv_rad)
    R_GY_b = misalignment.dcm(angles_bGY_rad)
    x_b = _mv(_RT(R_GY_b), V_GY)
    dRgy = misalignment.dcm_jacobian(angles_bGY_rad)  # (...,3,3,3)
    # d/dangle_k of R_v_b R_GY_b^T V = R_v_b (dR_GY_b/dangle_k)^T V
    d_bGY = np.einsum("...ij,...ljk,...l->...ik", R_v_b, dRgy, V_GY)
    return {
        "V_GY": R_v_b @ _RT(R_GY_b),
        "angles_bv": misalignment.rotate_jacobian(angles_bv_rad, x_b),
        "angles_bGY": d_bGY,
    }


def rear_side_slip(V_GY_v, gamma_radps, L_r_m):
    """Eq. (11): ``beta_r = atan(((V_GY^v)_x - L_r gamma) / (V_GY^v)_y)`` [rad].

    The paper's arctangent of the ratio (not atan2): ``beta_r`` stays in (-pi/2, pi/2)
    when reversing. ``L_r`` [m]: the rear axle lies ``L_r`` metres *behind* the GL/YRS;
    ``gamma_radps`` is clockwise-positive (module docstring). Undefined at standstill
    (0/0 gives nan, on purpose): gate on speed, as the paper notes slip is unreliable there.
    """
    V = np.asarray(V_GY_v, dtype=float)
    return np.arctan((V[..., 0] - L_r_m * np.asarray(gamma_radps, dtype=float)) / V[..., 1])


def rear_side_slip_partials(V_GY_v, gamma_radps, L_r_m):
    """Partial derivatives of eq (11): ``(dbeta/dVx, dbeta/dVy, dbeta/dgamma)``, the factors of eq (28)."""
    V = np.asarray(V_GY_v, dtype=float)
    u = V[..., 0] - L_r_m * np.asarray(gamma_radps, dtype=float)
    y = V[..., 1]
    den = u * u + y * y
    return y / den, -u / den, -L_r_m * y / den


# --- eqs (12)-(14) -----------------------------------------------------------------------
def wss_vector_case1(v_wss_mps):
    """Eq. (12): ``[0, v_WSS, 0]`` (two non-holonomic constraints), (...,) -> (..., 3)."""
    v = np.asarray(v_wss_mps, dtype=float)
    z = np.zeros_like(v)
    return np.stack([z, v, z], axis=-1)


def wss_vector_case2(v_wss_mps, lateral_mps):
    """Eq. (13): ``[(V_GY^v)_x, v_WSS, 0]`` (lateral from GL/YRS)."""
    v = np.asarray(v_wss_mps, dtype=float)
    x = np.broadcast_to(np.asarray(lateral_mps, dtype=float), v.shape)
    return np.stack([x, v, np.zeros_like(v)], axis=-1)


def wss_vector_case3(v_wss_mps, beta_r_rad):
    """Eq. (14): ``[v_WSS sin(beta_r), v_WSS cos(beta_r), 0]`` (decomposed by the slip angle)."""
    v = np.asarray(v_wss_mps, dtype=float)
    b = np.asarray(beta_r_rad, dtype=float)
    return np.stack([v * np.sin(b), v * np.cos(b), np.zeros(np.broadcast(v, b).shape)], axis=-1)


def wss_vector_case3_jacobians(v_wss_mps, beta_r_rad) -> dict:
    """d(eq 14)/d v_WSS and d/d beta_r, (..., 3) each."""
    v = np.asarray(v_wss_mps, dtype=float)
    b = np.asarray(beta_r_rad, dtype=float)
    z = np.zeros(np.broadcast(v, b).shape)
    return {
        "v_wss": np.stack([np.sin(b) + z, np.cos(b) + z, z], -1),
        "beta_r": np.stack([v * np.cos(b), -v * np.sin(b), z], -1),
    }


def wss_vector(case: int, v_wss_mps, lateral_mps=None, beta_r_rad=None):
    """Eqs (12)-(14) by case number (1, 2, 3)."""
    if case == 1:
        return wss_vector_case1(v_wss_mps)
    if case == 2:
        return wss_vector_case2(v_wss_mps, lateral_mps)
    if case == 3:
        return wss_vector_case3(v_wss_mps, beta_r_rad)
    raise ValueError(f"WSS case must be 1, 2 or 3, got {case!r}")


# --- eq (22) and the rear-axle version ---------------------------------------------------
def omega_eb_b(gyro_radps, R_e_b):
    """Body rate w.r.t. e, ``w_ib_b - R_b_e w_ie_e`` [rad/s], from bias-corrected gyro rates."""
    return np.asarray(gyro_radps, dtype=float) - _mv(_RT(np.asarray(R_e_b, dtype=float)), frames.earth_rate_e())


def predicted_velocity_v(angles_bv_rad, R_e_b, v_e, omega_eb_b_radps=None, lever_b_m=None):
    """Eq. (22) right-hand side ``R_v_b R_e_b^T v_e`` [m/s], or, with a lever arm, the
    velocity of the rear-axle centre ``R_v_b (R_e_b^T v_e + w_eb_b x lever_b)``.

    The rear-axle version is ``R_v_b R_b_e (v_e + R_e_b (w_eb_b x lever_b))``: the rigid-body
    velocity of the point ``lever_b`` (IMU -> rear-axle centre, in b), which is what the
    average of the two rear wheels measures. The paper omits the lever term.
    """
    R_v_b = misalignment.dcm(angles_bv_rad)
    x_b = _mv(_RT(np.asarray(R_e_b, dtype=float)), v_e)
    if lever_b_m is not None:
        x_b = x_b + np.cross(omega_eb_b_radps, lever_b_m)
    return _mv(R_v_b, x_b)


def predicted_velocity_v_jacobians(angles_bv_rad, R_e_b, v_e, omega_eb_b_radps=None, lever_b_m=None) -> dict:
    """Jacobians of `predicted_velocity_v` (each 3x3): ``v_e``, ``eps_e`` (attitude, left
    e-frame perturbation), ``angles_bv``, and with a lever arm ``omega_eb_b`` and ``lever_b``.

    ``omega_eb_b`` is treated as an input; its dependence on ``R_e_b`` through the Earth
    rate (``|w_ie| |lever|`` ~ 1.5e-4 m/s per rad) is not included.
    """
    R_v_b = misalignment.dcm(angles_bv_rad)
    R_b_e = _RT(np.asarray(R_e_b, dtype=float))
    v_e = np.asarray(v_e, dtype=float)
    x_b = _mv(R_b_e, v_e)
    out = {"v_e": R_v_b @ R_b_e, "eps_e": R_v_b @ R_b_e @ frames.skew(v_e)}
    if lever_b_m is not None:
        w = np.asarray(omega_eb_b_radps, dtype=float)
        lev = np.asarray(lever_b_m, dtype=float)
        x_b = x_b + np.cross(w, lev)
        out["omega_eb_b"] = -R_v_b @ frames.skew(lev)
        out["lever_b"] = R_v_b @ frames.skew(w)
    out["angles_bv"] = misalignment.rotate_jacobian(angles_bv_rad, x_b)
    return out


# --- eq (24) -----------------------------------------------------------------------------
def wss_residual(S, V_WSS, angles_bv_rad, R_e_b, v_e, omega_eb_b_radps=None, lever_b_m=None, form="paper",
                 lateral_from_wheels=True, vertical_from_wheels=True):
    """Eq. (24) residual and its Jacobians.

    ``vertical_from_wheels=False`` (and ``lateral_from_wheels=False`` for case I's lateral
    0): the row is a non-holonomic constraint, not a wheel speed: ``V_WSS_i - pred_i``
    whatever the form. In the paper form the constraint rows are that anyway (``S 0``);
    in the divided form ``0 - pred_i / S`` would make the constraint depend on ``S``, and
    least squares would raise ``S`` to shrink every constraint residual (at standstill,
    with no wheel information on ``S``, that is all it sees: the graph's WSS scale rose
    5 sigma above the filter's on a 470-s drive with a 40-s static start).

    ``lateral_from_wheels=False`` (case II, eq (13)): the lateral component of ``V_WSS``
    is the GL/YRS velocity, not a wheel speed, so the WSS scale ``S`` does not apply to
    it: row x is ``V_WSS_x - (R_v_b R_b_e v_e)_x`` in both forms. Eq (22) as printed
    scales the whole vector; for case II that leaves ``(S - 1) V_x`` at the truth (1.5 %
    of the lateral velocity for a 1.5 % scale) and makes the b-v heading observable
    through ``(S - 1)|V|`` alone. Cases I (lateral 0) and III (``v_WSS sin beta``) are
    wheel-derived: True.

    ``form="paper"``: ``z = S V_WSS - R_v_b R_b_e v_e`` (eqs (22)(24)); its noise is
    ``S`` times the noise of ``V_WSS``.
    ``form="divided"``: ``z = V_WSS - R_v_b R_b_e v_e / S``; its noise is exactly that of
    ``V_WSS`` (eqs (12)-(14), (27), (29)). Use this one with a fixed noise model: written
    as ``S w - v`` with a fixed sigma, least squares shrinks ``S`` to shrink the noise it
    multiplies (docs/gtsam-notes.md, section 7); both forms vanish at the truth.

    Returns ``(z, J)`` with ``J`` keyed ``S`` (3,), ``V_WSS``, ``v_e``, ``eps_e``,
    ``angles_bv`` [, ``omega_eb_b``, ``lever_b``] (3x3): the derivative of ``z`` w.r.t. a
    perturbation of that argument (convention in the module docstring). In the paper's
    error state (``delta = true - computed``) the innovation is ``z(x_hat) = -J delta``:
    the paper's eq (24) signs are reproduced for dv, eps and dS.
    """
    V_WSS = np.asarray(V_WSS, dtype=float)
    pred = predicted_velocity_v(angles_bv_rad, R_e_b, v_e, omega_eb_b_radps, lever_b_m)
    Jp = predicted_velocity_v_jacobians(angles_bv_rad, R_e_b, v_e, omega_eb_b_radps, lever_b_m)
    if form == "paper":
        z = S * V_WSS - pred
        J = {k: -v for k, v in Jp.items()}
        J["S"] = V_WSS.copy()
        J["V_WSS"] = S * np.eye(3)
    elif form == "divided":
        z = V_WSS - pred / S
        J = {k: -v / S for k, v in Jp.items()}
        J["S"] = np.broadcast_to(pred / (S * S), z.shape).copy()
        J["V_WSS"] = np.eye(3)
    else:
        raise ValueError(f"form must be 'paper' or 'divided', got {form!r}")
    for i, from_wheels in ((0, lateral_from_wheels), (2, vertical_from_wheels)):
        if from_wheels:
            continue
        z = z.copy()
        z[..., i] = V_WSS[..., i] - pred[..., i]
        for k, v in Jp.items():
            J[k] = J[k].copy()
            J[k][..., i, :] = -v[..., i, :]
        J["S"] = J["S"].copy()
        J["S"][..., i] = 0.0
        J["V_WSS"] = J["V_WSS"].copy()
        J["V_WSS"][..., i, i] = 1.0
    return z, J
