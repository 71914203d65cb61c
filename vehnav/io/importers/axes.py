"""IMU axes and units of imported data -> vehnav's b frame (X right, Y forward, Z up) and SI.

An axis code has one letter per sensor axis x, y, z saying where it points on the vehicle:
F(orward), B(ack), R(ight), L(eft), U(p), D(own). ``"FRD"`` is x forward, y right, z down
(aerospace body axes), ``"FLU"`` x forward, y left, z up (ROS), ``"RFU"`` vehnav's own,
``"BRU"`` x back, y right, z up (the GNSS_IMU drive's IMU). Only right-handed codes exist
on a real IMU; a left-handed one is refused. An arbitrary mounting is a rotation
``R_b_s`` (sensor s into b) given as roll/pitch/yaw or as a 3x3 matrix.
"""

from __future__ import annotations

import math

import numpy as np

from vehnav import frames

# direction of each letter in b (X right, Y forward, Z up)
_DIRS = {"R": (1.0, 0.0, 0.0), "L": (-1.0, 0.0, 0.0), "F": (0.0, 1.0, 0.0), "B": (0.0, -1.0, 0.0),
         "U": (0.0, 0.0, 1.0), "D": (0.0, 0.0, -1.0)}

ACC_UNITS = {"m/s^2": 1.0, "mps2": 1.0, "g": frames.G0_MPS2, "mg": frames.G0_MPS2 * 1e-3}
GYRO_UNITS = {"rad/s": 1.0, "radps": 1.0, "deg/s": math.pi / 180.0, "degps": math.pi / 180.0,
              "mdeg/s": math.pi / 180.0 * 1e-3}


def axes_problem(code: str) -> str | None:
    """What is wrong with an axis code, or None."""
    if not isinstance(code, str) or len(code) != 3 or any(c not in _DIRS for c in code.upper()):
        return f"axes {code!r} must be three letters from F B R L U D (sensor x, y, z), e.g. \"FRD\""
    cols = np.array([_DIRS[c] for c in code.upper()]).T
    if abs(abs(np.linalg.det(cols)) - 1.0) > 1e-9:
        return f"axes {code!r} names one vehicle direction twice"
    if np.linalg.det(cols) < 0:
        return (f"axes {code!r} is left-handed (x cross y = -z): no IMU has such axes; "
                "flip one letter (e.g. x back, y right, z up is \"BRU\")")
    return None


def R_b_s_from_axes(code: str) -> np.ndarray:
    """Rotation sensor -> b of an axis code (its columns are the sensor axes in b)."""
    problem = axes_problem(code)
    if problem:
        raise ValueError(problem)
    return np.array([_DIRS[c] for c in code.upper()]).T


def axes_from_R_b_s(R_b_s: np.ndarray) -> str | None:
    """The axis code of a rotation that is an axis permutation, else None."""
    letters = []
    for j in range(3):
        col = np.round(R_b_s[:, j], 9)
        hit = [c for c, d in _DIRS.items() if np.allclose(col, d)]
        if not hit:
            return None
        letters.append(hit[0])
    return "".join(letters)


def R_b_s_from_rpy_deg(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """``R_b_s = R_z(yaw) R_y(pitch) R_x(roll)`` about b's axes (angles in degrees, active
    rotations; yaw about Z up counter-clockwise)."""
    r, p, y = (math.radians(a) for a in (roll_deg, pitch_deg, yaw_deg))
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def matrix_problem(m) -> str | None:
    """What is wrong with a 3x3 rotation matrix given as nested lists, or None."""
    try:
        a = np.array(m, dtype=float)
    except (TypeError, ValueError):
        return "matrix must be 3 rows of 3 numbers"
    if a.shape != (3, 3) or not np.isfinite(a).all():
        return "matrix must be 3 rows of 3 finite numbers"
    err = float(np.abs(a @ a.T - np.eye(3)).max())
    if err > 1e-6:
        return f"matrix is not a rotation: |R R^T - I| = {err:.3g} (the rows must be orthonormal)"
    if np.linalg.det(a) < 0:
        return "matrix has determinant -1: a reflection, not a rotation (one axis flipped?)"
    return None


def describe(code_or_R) -> str:
    """Axis code of a rotation if it is a permutation, else the matrix rounded."""
    if isinstance(code_or_R, str):
        return code_or_R
    code = axes_from_R_b_s(code_or_R)
    return code if code else np.array2string(np.round(code_or_R, 6), separator=", ")
