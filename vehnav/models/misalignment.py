"""Eqs (1)(2): misalignment DCMs and their exact derivatives w.r.t. the three angles.

``R = R3(gamma) R1(alpha) R2(beta)`` (`vehnav.frames.misalignment_dcm`), with the frame
rotations ``Ri(x) = exp(-x [e_i x])``, so

    dR/dalpha = R3 R1 (-[e1 x]) R2,   dR/dbeta = R (-[e2 x]),   dR/dgamma = -[e3 x] R.

At zero angles ``R ~ I - [a x]`` with ``a = (alpha, beta, gamma)``: a vector ``x`` maps to
``x + [x x] a``, which is where the paper's ``-V^v eps^{b-v}`` / ``-V^GY eps^{b-GY}``
structure (eqs (20)(23)) comes from.
"""

from __future__ import annotations

import math

import numpy as np

from vehnav import frames

_E_SKEW = frames.skew(np.eye(3))  # [e1 x], [e2 x], [e3 x]


def dcm(angles_rad) -> np.ndarray:
    """Eqs (1)(2): ``R_v_b`` (or ``R_GY_b``) from ``(alpha, beta, gamma)`` [rad], (..., 3)."""
    a = np.asarray(angles_rad, dtype=float)
    return frames.misalignment_dcm(a[..., 0], a[..., 1], a[..., 2])


def dcm_jacobian(angles_rad) -> np.ndarray:
    """``dR/d(alpha, beta, gamma)`` as (..., 3, 3, 3): ``out[..., :, :, k] = dR/dangle_k``."""
    a = np.asarray(angles_rad, dtype=float)
    A3, A1, A2 = frames.R3(a[..., 2]), frames.R1(a[..., 0]), frames.R2(a[..., 1])
    d_alpha = A3 @ A1 @ (-_E_SKEW[0]) @ A2
    d_beta = A3 @ A1 @ A2 @ (-_E_SKEW[1])
    d_gamma = (-_E_SKEW[2]) @ A3 @ A1 @ A2
    return np.stack([d_alpha, d_beta, d_gamma], axis=-1)


def rotate_jacobian(angles_rad, x) -> np.ndarray:
    """``d(R(angles) x)/d angles`` (..., 3, 3) for vectors ``x`` (..., 3)."""
    return np.einsum("...ijk,...j->...ik", dcm_jacobian(angles_rad), np.asarray(x, dtype=float))


def dcm_and_jacobian_single(angles_rad):
    """`dcm` and `dcm_jacobian` of one angle triple by explicit 3x3 arithmetic (the
    factors' per-call path; equal to them to rounding, tests/models/test_misalignment.py).

    Returns ``(R, dR)``: ``R`` (3, 3) as `dcm`; ``dR`` (3, 3, 3) with ``dR[k] = dR/dangle_k``
    (note: angle index *first*, unlike `dcm_jacobian`), so ``(dR @ x).T`` is
    `rotate_jacobian` ``(angles, x)``.
    """
    a, b, g = float(angles_rad[0]), float(angles_rad[1]), float(angles_rad[2])
    ca, sa, cb, sb, cg, sg = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(g), math.sin(g)
    # R3(g) R1(a) R2(b), rows written out
    r00, r01, r02 = cg * cb + sg * sa * sb, sg * ca, -cg * sb + sg * sa * cb
    r10, r11, r12 = -sg * cb + cg * sa * sb, cg * ca, sg * sb + cg * sa * cb
    r20, r21, r22 = ca * sb, -sa, ca * cb
    R = np.array([[r00, r01, r02], [r10, r11, r12], [r20, r21, r22]])
    dR = np.array([
        [[sg * ca * sb, -sg * sa, sg * ca * cb], [cg * ca * sb, -cg * sa, cg * ca * cb], [-sa * sb, -ca, -sa * cb]],
        [[-cg * sb + sg * sa * cb, 0.0, -cg * cb - sg * sa * sb], [sg * sb + cg * sa * cb, 0.0, sg * cb - cg * sa * sb],
         [ca * cb, 0.0, -ca * sb]],
        [[r10, r11, r12], [-r00, -r01, -r02], [0.0, 0.0, 0.0]],
    ])
    return R, dR
