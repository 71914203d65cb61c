"""Eqs (1)(2): misalignment DCMs and their exact derivatives w.r.t. the three angles.

``R = R3(gamma) R1(alpha) R2(beta)`` (`vehnav.frames.misalignment_dcm`), with the frame
rotations ``Ri(x) = exp(-x [e_i x])``, so

    dR/dalpha = R3 R1 (-[e1 x]) R2,   dR/dbeta = R (-[e2 x]),   dR/dgamma = -[e3 x] R.

At zero angles ``R ~ I - [a x]`` with ``a = (alpha, beta, gamma)``: a vector ``x`` maps to
``x + [x x] a``, which is where the paper's ``-V^v eps^{b-v}`` / ``-V^GY eps^{b-GY}``
structure (eqs (20)(23)) comes from.
"""

from __future__ import annotations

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
