"""G-sensor / yaw-rate-sensor models: eqs (4)-(8), (16)-(21), with analytic Jacobians.

Conventions (see `vehnav.models`)
    * attitude perturbation ``R_e_b -> Exp(eps) R_e_b`` (left, in e); misalignment angles
      ``angles_bGY_rad = (alpha, beta, gamma)`` of eq (2), additive, exact derivatives;
    * ``gamma_radps`` is the paper's yaw rate, positive clockwise seen from above
      (``-omega_z`` of GY, Z up): with it eq (5) is the rotating-frame equation
      ``dV/dt = f + g - omega x V`` in the GY plane;
    * ``b_gl_mps2 = (b_GL1, b_GL2)`` are the biases of ``f_x`` and ``f_y`` as eq (5) subtracts
      them (``f_x - b_GL1``), not of the raw GL1/GL2 readings; ``d_yaw_radps`` the YRS bias.

The vertical row
    Eq (4) sets ``f_z = 0`` and eq (8) then gives ``dV_z/dt = g_z`` (about -9.8 m/s^2):
    the paper's eq (16) z component falls by ``g dt``. That is what the paper prints
    (``vertical="paper"``); ``vertical="hold"`` instead applies the vertical
    non-holonomic constraint as ``dV_z/dt = 0``. The x, y rows are the same in both.
"""

from __future__ import annotations

import numpy as np

from vehnav import frames
from vehnav.models import misalignment
from vehnav.models.gravity import gravity_gradient_e

COS_PI_4 = np.cos(np.pi / 4.0)
M = np.diag([1.0, 1.0, 0.0])                                          # eq (7)
J = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])    # eq (7)
_M_B = M[:, :2]  # maps (b_GL1, b_GL2) into the GY frame


def _mv(A, x):
    return np.einsum("...ij,...j->...i", A, x)


def _single(angles, R, *vectors):
    """One angle triple, one 3x3 rotation, 3-vectors (or None): the per-node path of the
    estimators, by plain 3x3 products (equal to the vectorized one to rounding)."""
    return (np.shape(angles) == (3,) and np.shape(R) == (3, 3)
            and all(v is None or np.shape(v) == (3,) for v in vectors))


# --- eqs (4)(6)(8) -----------------------------------------------------------------------
def paper_gamma(yaw_rate_radps):
    """The paper's yaw rate ``gamma`` (clockwise positive) from the YRS reading of the drive
    directory (``glyrs.csv`` column ``yaw_rate_radps``: right-handed rate about GY z, Z up,
    counter-clockwise positive): ``gamma = -yaw_rate_radps``. The one place the sign
    changes; estimators pass the CSV value through this function into the models.
    The same holds for a bias: the paper's ``d_Yaw`` is minus the bias of the CSV rate."""
    return -np.asarray(yaw_rate_radps, dtype=float)


def specific_force_gy(gl1_mps2, gl2_mps2) -> np.ndarray:
    """Eq. (4): ``f = [(GL1 + GL2) cos(pi/4), (GL2 - GL1) cos(pi/4), 0]`` (..., 3)."""
    g1 = np.asarray(gl1_mps2, dtype=float)
    g2 = np.asarray(gl2_mps2, dtype=float)
    return np.stack([(g1 + g2) * COS_PI_4, (g2 - g1) * COS_PI_4, np.zeros(np.broadcast(g1, g2).shape)], -1)


def gravity_gy(angles_bGY_rad, R_e_b, g_e) -> np.ndarray:
    """Eq. (6): ``g^GY = R_GY_b R_e_b^T g^e``."""
    if _single(angles_bGY_rad, R_e_b, g_e):
        return misalignment.dcm_and_jacobian_single(angles_bGY_rad)[0] @ (np.asarray(R_e_b, float).T @ g_e)
    R_GY_b = misalignment.dcm(angles_bGY_rad)
    return _mv(R_GY_b @ np.swapaxes(np.asarray(R_e_b, float), -1, -2), g_e)


def gravity_gy_jacobians(angles_bGY_rad, R_e_b, g_e) -> dict:
    """Jacobians of eq (6): ``eps_e``, ``angles_bGY``, ``g_e`` (3x3 each); cf. eq (18)."""
    R_GY_b = misalignment.dcm(angles_bGY_rad)
    R_b_e = np.asarray(R_e_b, float).T
    g_e = np.asarray(g_e, float)
    A = R_GY_b @ R_b_e
    return {
        "eps_e": A @ frames.skew(g_e),
        "angles_bGY": misalignment.rotate_jacobian(angles_bGY_rad, R_b_e @ g_e),
        "g_e": A,
    }


def velocity_derivative_gy(V_GY, f_gy, b_gl_mps2, gamma_radps, d_yaw_radps, g_gy, vertical="paper"):
    """Eq. (8): ``dV/dt = M (f - b_GL) + J V (gamma - d_Yaw) + g^GY`` (vectorized)."""
    V = np.asarray(V_GY, dtype=float)
    b3 = _mv(_M_B, np.asarray(b_gl_mps2, dtype=float))
    w = np.asarray(gamma_radps, dtype=float) - d_yaw_radps
    out = _mv(M, np.asarray(f_gy, float) - b3) + _mv(J, V) * w[..., None] + np.asarray(g_gy, float)
    if vertical == "hold":
        out = out * np.array([1.0, 1.0, 0.0])
    return out


# --- eq (16): propagation over one interval ----------------------------------------------
def propagate_velocity_gy(V0_GY, f_gy, gamma_radps, b_gl_mps2, d_yaw_radps, g_gy, dt_s=1.0,
                          method="paper", vertical="paper", jacobians=False):
    """Eq. (16): the GY velocity ``dt_s`` after ``V0_GY``, from the n GL/YRS samples inside.

    ``f_gy`` (n, 3) from eq (4) and ``gamma_radps`` (n,) are interval averages of n equal
    sub-intervals covering ``dt_s`` (20 Hz: n = 20 for the paper's 1 s). ``g_gy`` is (3,),
    constant over the interval as in the paper, or (n, 3) per sample.

    Methods
        ``"paper"``: eq (16) verbatim, one Euler step of length ``dt_s`` with the *means* of
            the samples: ``V0 + [M (f_mean - b) + J V0 (gamma_mean - d) + g] dt``. Its error
            grows with ``dt^2`` (1 s: ~ |dV/dt| |gamma| dt^2 / 2, e.g. 0.1 m/s at 2 m/s^2 and
            0.1 rad/s).
        ``"euler"``: the same Euler step sample by sample (first order in h = dt/n).
        ``"trapezoid"``: sample by sample, implicit trapezoid with the sample held over
            its sub-interval, ``(I - h w J/2) V+ = (I + h w J/2) V + h u`` (second order,
            preserves |V| under pure rotation). The better variant; use it when the
            interval is long.

    Returns ``V_GY`` (3,), and with ``jacobians=True`` also a dict of the derivatives w.r.t.
    ``V0_GY`` (3x3), ``b_gl`` (3x2), ``d_yaw`` (3,), ``g_gy`` (3x3; a common shift of all
    samples' gravity).
    """
    V0 = np.asarray(V0_GY, dtype=float)
    f = np.atleast_2d(np.asarray(f_gy, dtype=float))
    n = f.shape[0]
    gam = np.broadcast_to(np.asarray(gamma_radps, dtype=float), (n,))
    g = np.broadcast_to(np.asarray(g_gy, dtype=float), (n, 3))
    b3 = _M_B @ np.asarray(b_gl_mps2, dtype=float)
    keep = np.array([1.0, 1.0, 0.0 if vertical == "hold" else 1.0])
    Mk = keep[:, None] * _M_B          # d u / d b = -Mk
    Ik = np.diag(keep)                 # d u / d g
    u = (_mv(M, f - b3) + g) * keep    # input part of eq (8), per sample

    if method == "paper":
        w = float(np.mean(gam)) - d_yaw_radps
        u_m = np.mean(u, axis=0)
        V = V0 + (u_m + J @ V0 * w) * dt_s
        if not jacobians:
            return V
        return V, {"V0_GY": np.eye(3) + J * (w * dt_s), "b_gl": -Mk * dt_s,
                   "d_yaw": -(J @ V0) * dt_s, "g_gy": Ik * dt_s}

    if method not in ("euler", "trapezoid"):
        raise ValueError(f"method must be 'paper', 'euler' or 'trapezoid', got {method!r}")
    h = dt_s / n
    cs, ss = _step_coefficients(h * (gam - d_yaw_radps), h, method)
    us = u[:, 0] + 1j * u[:, 1]
    z0 = complex(V0[0], V0[1])
    vz = V0[2] + h * float(np.sum(u[:, 2]))
    # Python complex scalars: ~3x faster than the (1,)-array form for one interval
    z, C, q, dd = _planar_steps(cs.tolist(), ss.tolist(), us.tolist(), z0, h, method, jacobians)
    V = np.array([z.real, z.imag, vz])
    if not jacobians:
        return V
    jac = _planar_jacobians(np.array([C]), np.array([q]), np.array([dd]), np.array([n * h]), Mk, Ik)
    return V, {k: v[0] for k, v in jac.items()}


def _step_coefficients(hw, h, method):
    """One sample's step of eq (16) on the GY plane as complex numbers x + i y: ``J`` is the
    rotation generator about z (``J (x, y, z) = (-y, x, 0)``, multiplication by i, z
    dropped), so ``V+ = c V + s u`` with (``hw = h (gamma - d_yaw)``, ``a = hw / 2``)

    * euler: ``c = 1 + i hw``, ``s = h``;
    * trapezoid: ``c = (1 + i a) / (1 - i a)``, ``s = h / (1 - i a)`` (``(I - a J)^-1 (I + a
      J)`` is the planar Cayley rotation).

    The z row is ``V_z+ = V_z + h u_z``. Returns ``(c, s)`` shaped as ``hw``."""
    if method == "euler":
        return 1.0 + 1j * hw, np.broadcast_to(h, np.shape(hw)).astype(complex)
    if method == "trapezoid":
        den = 1.0 - 0.5j * hw
        return (2.0 - den) / den, h / den
    raise ValueError(f"method must be 'paper', 'euler' or 'trapezoid', got {method!r}")


def _planar_steps(cs, ss, us, z, h, method, jacobians):
    """Eq (16)'s recursion over the samples (sequences of complex scalars, or of (m,) arrays for m
    intervals in lock step): the final planar velocity ``z`` and, with ``jacobians``, its
    derivatives: ``C = prod c`` (w.r.t. ``V0``, a rotation), the input map ``q = sum_j
    (prod_{i>j} c_i) s_j`` (w.r.t. ``g``: ``q Ik``; ``b``: ``-q Mk``) and ``dd`` (w.r.t.
    ``d_yaw``). Without ``jacobians`` the last three are None."""
    if not jacobians:
        for c, s_, uj in zip(cs, ss, us):
            z = c * z + s_ * uj
        return z, None, None, None
    C, q, dd = 1.0 + 0j, 0j, 0j
    trap = method == "trapezoid"
    for c, s_, uj in zip(cs, ss, us):
        z_new = c * z + s_ * uj
        dd = c * dd - (0.5j * s_) * (z_new + z) if trap else c * dd - (1j * h) * z
        C = c * C
        q = c * q + s_
        z = z_new
    return z, C, q, dd


def _planar_jacobians(C, q, dd, nh, Mk, Ik):
    """Eq (16)'s Jacobian dict for m intervals from `_planar_steps`' (m,) ``C, q, dd`` and
    the intervals' ``n h`` (m,)."""
    m = C.shape[0]

    def rot(r, zz):
        R = np.zeros((m, 3, 3))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1] = r.real, -r.imag, r.imag, r.real
        R[:, 2, 2] = zz
        return R

    Q = rot(q, nh)
    return {"V0_GY": rot(C, 1.0), "b_gl": -Q @ Mk, "d_yaw": np.column_stack([dd.real, dd.imag, np.zeros(m)]),
            "g_gy": Q @ Ik}


def propagate_velocity_gy_many(V0_GY, f_gy, gamma_radps, b_gl_mps2, d_yaw_radps, g_gy, dt_s,
                               method="trapezoid", vertical="hold"):
    """`propagate_velocity_gy` (``method`` "euler" or "trapezoid", with Jacobians) for m
    intervals of n samples each, in lock step: the same complex planar recursion over (m,)
    arrays (the loop over samples stays, the one over intervals goes). ``V0_GY`` (m, 3),
    ``f_gy`` (m, n, 3), ``gamma_radps`` (m, n), ``b_gl_mps2`` (m, 2), ``d_yaw_radps`` (m,),
    ``g_gy`` (m, 3), ``dt_s`` (m,). Returns ``V`` (m, 3) and the Jacobians ``V0_GY``
    (m, 3, 3), ``b_gl`` (m, 3, 2), ``d_yaw`` (m, 3), ``g_gy`` (m, 3, 3). Eq (16)."""
    if method not in ("euler", "trapezoid"):
        raise ValueError(f"method must be 'euler' or 'trapezoid', got {method!r}")
    V0 = np.asarray(V0_GY, dtype=float).reshape(-1, 3)
    m = V0.shape[0]
    f = np.asarray(f_gy, dtype=float).reshape(m, -1, 3)
    n = f.shape[1]
    gam = np.asarray(gamma_radps, dtype=float).reshape(m, n)
    b3 = np.asarray(b_gl_mps2, dtype=float).reshape(m, 2) @ _M_B.T
    d = np.asarray(d_yaw_radps, dtype=float).reshape(m)
    g = np.asarray(g_gy, dtype=float).reshape(m, 3)
    h = np.asarray(dt_s, dtype=float).reshape(m) / n
    keep = np.array([1.0, 1.0, 0.0 if vertical == "hold" else 1.0])
    Mk = keep[:, None] * _M_B
    Ik = np.diag(keep)
    u = ((f - b3[:, None, :]) @ M.T + g[:, None, :]) * keep           # (m, n, 3)
    cs, ss = _step_coefficients(h[:, None] * (gam - d[:, None]), h[:, None], method)
    us = u[..., 0] + 1j * u[..., 1]
    z, C, q, dd = _planar_steps(cs.T, ss.T, us.T, V0[:, 0] + 1j * V0[:, 1], h, method, True)
    V = np.column_stack([z.real, z.imag, V0[:, 2] + h * u[..., 2].sum(axis=1)])
    return V, _planar_jacobians(C, q, dd, n * h, Mk, Ik)


# --- eq (17) -----------------------------------------------------------------------------
def predicted_velocity_gy(angles_bGY_rad, R_e_b, v_e, omega_eb_b_radps=None, lever_b_m=None) -> np.ndarray:
    """Eq. (17): ``V^GY = R_GY_b R_e_b^T v_e`` (vectorized).

    With ``lever_b_m`` (IMU -> GL/YRS unit, in b) and ``omega_eb_b_radps``, the velocity of
    the GL/YRS point, ``R_GY_b (R_e_b^T v_e + w_eb_b x lever_b)``, which is what eq (8)
    integrates when the unit is not at the IMU (the paper omits it; 1 m at 0.3 rad/s is
    0.3 m/s).
    """
    if _single(angles_bGY_rad, R_e_b, v_e, omega_eb_b_radps, lever_b_m):
        x_b = np.asarray(R_e_b, float).T @ np.asarray(v_e, float)
        if lever_b_m is not None:
            w, lev = np.asarray(omega_eb_b_radps, float), np.asarray(lever_b_m, float)
            x_b = x_b + np.array([w[1] * lev[2] - w[2] * lev[1], w[2] * lev[0] - w[0] * lev[2],
                                  w[0] * lev[1] - w[1] * lev[0]])
        return misalignment.dcm_and_jacobian_single(angles_bGY_rad)[0] @ x_b
    R_GY_b = misalignment.dcm(angles_bGY_rad)
    x_b = _mv(np.swapaxes(np.asarray(R_e_b, float), -1, -2), v_e)
    if lever_b_m is not None:
        x_b = x_b + np.cross(omega_eb_b_radps, lever_b_m)
    return _mv(R_GY_b, x_b)


def predicted_velocity_gy_jacobians(angles_bGY_rad, R_e_b, v_e, omega_eb_b_radps=None, lever_b_m=None) -> dict:
    """Jacobians of eq (17): ``v_e``, ``eps_e``, ``angles_bGY`` [, ``omega_eb_b``,
    ``lever_b``] (3x3 each); cf. eq (20)."""
    R_GY_b = misalignment.dcm(angles_bGY_rad)
    R_b_e = np.asarray(R_e_b, float).T
    v_e = np.asarray(v_e, float)
    A = R_GY_b @ R_b_e
    x_b = R_b_e @ v_e
    out = {"v_e": A, "eps_e": A @ frames.skew(v_e)}
    if lever_b_m is not None:
        w = np.asarray(omega_eb_b_radps, float)
        lev = np.asarray(lever_b_m, float)
        x_b = x_b + np.cross(w, lev)
        out["omega_eb_b"] = -R_GY_b @ frames.skew(lev)
        out["lever_b"] = R_GY_b @ frames.skew(w)
    out["angles_bGY"] = misalignment.rotate_jacobian(angles_bGY_rad, x_b)
    return out


# --- eq (21): the GL/YRS velocity residual -----------------------------------------------
def glyrs_residual(V0_GY, f_gy, gamma_radps, b_gl_mps2, d_yaw_radps, angles_bGY_rad, R_e_b, v_e, r_e,
                   dt_s=1.0, method="paper", vertical="paper", g_e=None, N_e=None,
                   omega_eb_b_radps=None, lever_b_m=None):
    """Eq. (21): ``z = V^GY(eq 16) - R_GY_b R_e_b^T v_e`` and its Jacobians.

    Gravity ``g^GY`` (eq (6)) uses ``R_e_b`` and ``g_e = normal_gravity_e(r_e)`` (pass
    ``g_e``/``N_e`` to reuse them), i.e. the attitude and position at the update time, as
    eq (21) has a single ``eps`` and ``dr``. ``V0_GY`` is an input (the paper's "initial
    velocity from the integrated system"; in the graph a function of the previous node,
    to be chained through ``J["V0_GY"]``).

    Optional ``omega_eb_b_radps``, ``lever_b_m``: the GL/YRS lever arm in eq (17) (see
    `predicted_velocity_gy`); ``V0_GY`` must then be the GY point's velocity too.

    Returns ``(z, J)``, ``J`` keyed ``r_e``, ``v_e``, ``eps_e``, ``angles_bGY`` (3x3),
    ``b_gl`` (3x2), ``d_yaw`` (3,), ``V0_GY`` (3x3) [, ``omega_eb_b``, ``lever_b``]. In the paper's error state
    (``delta = true - computed``) the innovation is ``-J delta``; that reproduces the
    printed eq (21) for dr, dv and eps^{b-e}; for b_GL, d_Yaw and eps^{b-GY} the printed
    signs are those of ``delta = computed - true`` (the paper mixes the two).
    """
    if g_e is None:
        g_e = frames.normal_gravity_e(r_e)
    if N_e is None:
        N_e = gravity_gradient_e(r_e)
    g_gy = gravity_gy(angles_bGY_rad, R_e_b, g_e)
    V16, Jp = propagate_velocity_gy(V0_GY, f_gy, gamma_radps, b_gl_mps2, d_yaw_radps, g_gy, dt_s,
                                    method, vertical, jacobians=True)
    V17 = predicted_velocity_gy(angles_bGY_rad, R_e_b, v_e, omega_eb_b_radps, lever_b_m)
    Jg = gravity_gy_jacobians(angles_bGY_rad, R_e_b, g_e)
    J17 = predicted_velocity_gy_jacobians(angles_bGY_rad, R_e_b, v_e, omega_eb_b_radps, lever_b_m)
    Jgg = Jp["g_gy"]
    out = {
        "r_e": Jgg @ Jg["g_e"] @ N_e,
        "v_e": -J17["v_e"],
        "eps_e": Jgg @ Jg["eps_e"] - J17["eps_e"],
        "angles_bGY": Jgg @ Jg["angles_bGY"] - J17["angles_bGY"],
        "b_gl": Jp["b_gl"],
        "d_yaw": Jp["d_yaw"],
        "V0_GY": Jp["V0_GY"],
    }
    if lever_b_m is not None:
        out["omega_eb_b"] = -J17["omega_eb_b"]
        out["lever_b"] = -J17["lever_b"]
    return V16 - V17, out


def glyrs_between_residual(R_e_b_0, v_e_0, r_e_0, R_e_b_1, v_e_1, r_e_1, f_gy, gamma_radps, b_gl_mps2,
                           d_yaw_radps, angles_bGY_rad, dt_s=1.0, method="trapezoid", vertical="hold",
                           gravity_at="mean", omega_eb_b_0=None, omega_eb_b_1=None, lever_b_m=None):
    """Eqs (16)(17) between two navigation states (the factor graph's GL/YRS factor):

        z = V^GY(eq 16 from V0 = eq 17 at state 0) - (eq 17 at state 1)

    ``gravity_at="mean"`` uses the mean of eq (6) at both states (the attitude changes
    within the interval; a 10 mrad tilt change is 0.1 m/s over 1 s), ``"end"`` uses state
    1 as `glyrs_residual` does. ``omega_eb_b_0/1`` and ``lever_b_m`` put both velocities
    at the GL/YRS point. Noise: `vehnav.models.variances.glyrs_velocity_cov_graph`.

    Returns ``(z, J)`` with ``J`` keyed ``eps_e_0, v_e_0, r_e_0, eps_e_1, v_e_1, r_e_1,
    angles_bGY`` (3x3), ``b_gl`` (3x2), ``d_yaw`` (3,) [, ``omega_eb_b_0``, ``omega_eb_b_1``].
    """
    if gravity_at not in ("mean", "end"):
        raise ValueError(f"gravity_at must be 'mean' or 'end', got {gravity_at!r}")
    w0 = 0.5 if gravity_at == "mean" else 0.0
    w1 = 1.0 - w0
    g_e_0, g_e_1 = frames.normal_gravity_e(r_e_0), frames.normal_gravity_e(r_e_1)
    g_gy = w1 * gravity_gy(angles_bGY_rad, R_e_b_1, g_e_1)
    if w0:
        g_gy = g_gy + w0 * gravity_gy(angles_bGY_rad, R_e_b_0, g_e_0)
    V0 = predicted_velocity_gy(angles_bGY_rad, R_e_b_0, v_e_0, omega_eb_b_0, lever_b_m)
    V16, Jp = propagate_velocity_gy(V0, f_gy, gamma_radps, b_gl_mps2, d_yaw_radps, g_gy, dt_s, method,
                                    vertical, jacobians=True)
    V17 = predicted_velocity_gy(angles_bGY_rad, R_e_b_1, v_e_1, omega_eb_b_1, lever_b_m)
    J0 = predicted_velocity_gy_jacobians(angles_bGY_rad, R_e_b_0, v_e_0, omega_eb_b_0, lever_b_m)
    J1 = predicted_velocity_gy_jacobians(angles_bGY_rad, R_e_b_1, v_e_1, omega_eb_b_1, lever_b_m)
    Jg1 = gravity_gy_jacobians(angles_bGY_rad, R_e_b_1, g_e_1)
    JV, Jgg = Jp["V0_GY"], Jp["g_gy"]
    out = {
        "eps_e_0": JV @ J0["eps_e"],
        "v_e_0": JV @ J0["v_e"],
        "r_e_0": np.zeros((3, 3)),
        "eps_e_1": w1 * Jgg @ Jg1["eps_e"] - J1["eps_e"],
        "v_e_1": -J1["v_e"],
        "r_e_1": w1 * Jgg @ Jg1["g_e"] @ gravity_gradient_e(r_e_1),
        "angles_bGY": JV @ J0["angles_bGY"] + w1 * Jgg @ Jg1["angles_bGY"] - J1["angles_bGY"],
        "b_gl": Jp["b_gl"],
        "d_yaw": Jp["d_yaw"],
    }
    if w0:
        Jg0 = gravity_gy_jacobians(angles_bGY_rad, R_e_b_0, g_e_0)
        out["eps_e_0"] = out["eps_e_0"] + w0 * Jgg @ Jg0["eps_e"]
        out["r_e_0"] = w0 * Jgg @ Jg0["g_e"] @ gravity_gradient_e(r_e_0)
        out["angles_bGY"] = out["angles_bGY"] + w0 * Jgg @ Jg0["angles_bGY"]
    if lever_b_m is not None:
        out["omega_eb_b_0"] = JV @ J0["omega_eb_b"]
        out["omega_eb_b_1"] = -J1["omega_eb_b"]
    return V16 - V17, out
