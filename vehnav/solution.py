"""`Solution`: what every estimator (rtk, ekf, incremental, batch) returns.

Per epoch: ECEF position and velocity of the IMU point, attitude ``R_e_b`` (quaternion),
one-sigma uncertainties in the local ENU frame and of roll/pitch/azimuth, calibration
states and their sigmas, and free-form status columns (fix status, ratio, ...).

Calibration and status arrays are keyed by SI names whose suffix gives the unit
(``wss_scale``, ``bv_alpha_rad``, ``yrs_bias_radps``, ``acc_bias_x_mps2``); the CSV writer
turns ``_rad`` into ``_deg`` and ``_radps`` into ``_degps`` at the file boundary.
``yrs_bias_radps`` is the bias of the drive directory's right-handed ``yaw_rate_radps``
(minus the paper's ``d_Yaw``, the bias of its clockwise rate) in every estimator.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vehnav import frames


# strategy 5's slip compliances (`vehnav.models.slip_compliance`), calibration columns of
# every estimator: rear-axle side slip per m/s^2 of lateral specific force, rear-wheel slip
# ratio per m/s^2 of forward specific force in traction and in braking
SLIP_COLUMNS = ["slip_lat_rad_per_mps2", "slip_drive_per_mps2", "slip_brake_per_mps2"]


@dataclass(frozen=True, eq=False)
class Solution:
    t_gps_s: np.ndarray                 # (n,)
    r_e: np.ndarray                     # (n, 3) IMU point, ECEF [m]
    v_e: np.ndarray                     # (n, 3) ECEF [m/s]
    q_e_b: np.ndarray | None = None     # (n, 4) w, x, y, z of R_e_b; None when not estimated (rtk)
    sigma_pos_enu_m: np.ndarray | None = None    # (n, 3)
    sigma_vel_enu_mps: np.ndarray | None = None  # (n, 3)
    sigma_rpa_rad: np.ndarray | None = None      # (n, 3) roll, pitch, azimuth
    calibration: dict[str, np.ndarray] = field(default_factory=dict)        # name -> (n,)
    calibration_sigma: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (n,)
    status: dict[str, np.ndarray] = field(default_factory=dict)             # name -> (n,)
    label: str = ""

    def __post_init__(self):
        n = np.asarray(self.t_gps_s).shape[0]
        for name, width in (("r_e", 3), ("v_e", 3), ("q_e_b", 4), ("sigma_pos_enu_m", 3),
                            ("sigma_vel_enu_mps", 3), ("sigma_rpa_rad", 3)):
            a = getattr(self, name)
            if a is not None:
                a = np.asarray(a, dtype=float)
                if a.shape != (n, width):
                    raise ValueError(f"Solution.{name}: expected shape {(n, width)}, got {a.shape}")
                object.__setattr__(self, name, a)
        for dname in ("calibration", "calibration_sigma", "status"):
            for k, a in getattr(self, dname).items():
                if np.shape(a) != (n,):
                    raise ValueError(f"Solution.{dname}[{k!r}]: expected shape {(n,)}, got {np.shape(a)}")

    @property
    def llh(self) -> np.ndarray:
        return frames.ecef_to_llh(self.r_e)

    @property
    def R_e_b(self) -> np.ndarray | None:
        return None if self.q_e_b is None else frames.dcm_from_quat(self.q_e_b)

    def v_enu(self) -> np.ndarray:
        llh = self.llh
        Ren = frames.R_e_n(llh[:, 0], llh[:, 1])
        return np.einsum("nji,nj->ni", Ren, self.v_e)

    def rpa(self) -> np.ndarray | None:
        """(n, 3) roll, pitch, azimuth [rad] of b relative to ENU."""
        R = self.R_e_b
        return None if R is None else frames.rpa_from_R_e_b(R, self.r_e)
