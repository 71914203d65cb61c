"""The error state of eq (3), its layout per strategy, and its retraction.

Order (eq (3) with the DD ambiguities moved to the end, because their number changes)::

    0:3    dr_e       position error of the IMU point [m]
    3:6    dv_e       velocity error [m/s]
    6:9    eps_be     b-e misalignment [rad]
    9:12   db_b       accelerometer bias (first-order Gauss-Markov) [m/s^2]
    12:15  dd_b       gyro bias (first-order Gauss-Markov) [rad/s]
    --- strategies 2-4 only (vehicle sensors) ---
    15     dS         WSS scale factor (random constant)
    16:19  eps_bv     b-v misalignment angles alpha, beta, gamma of eq (1) (random constant) [rad]
    19     dd_yaw     yaw-rate-sensor bias (Gauss-Markov) [rad/s]
    20:22  db_gl      G-sensor biases GL1, GL2 (Gauss-Markov) [m/s^2]
    22:25  eps_bgy    b-GY misalignment angles of eq (2) (random constant) [rad]
    --- strategy 5 only (`vehnav.models.slip_compliance`) ---
    25:28  dk_slip    slip compliances k_lat [rad/(m/s^2)], k_drive, k_brake [1/(m/s^2)] (random constants)
    --- then one single-difference (base-rover) ambiguity per satellite arc and frequency [cycles]

Sign conventions (chosen so that F of eq (3) is the paper's, term by term):

* ``dr = r_hat - r``, ``dv = v_hat - v`` (computed minus true); attitude
  ``R_hat_e_b = (I + [eps x]) R_e_b``; this gives ``d(dv)/dt = ... - F^e eps + R_b^e db``
  and ``d(eps)/dt = -Omega eps + R_b^e dd`` as in eq (3).
* ``db = b - b_hat``, ``dd = d - d_hat``: the residual (uncompensated) IMU biases, which is
  the sign eq (3) implies for ``+R_b^e db`` and ``+R_b^e dd``.
* every vehicle-sensor state and every ambiguity: computed minus true (``dS = S_hat - S``).

`retract` maps an estimate and an error vector to the corresponding true state; it is the
single definition used by the feedback and by the H-matrix tests (``H = d h(retract(x_hat,
dx)) / d dx`` at ``dx = 0``, with measurement residuals ``z = y - h(x_hat) = H dx + noise``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vehnav.ins.strapdown import NavState, so3_exp

R_ = slice(0, 3)
V_ = slice(3, 6)
EPS = slice(6, 9)
BA = slice(9, 12)
BG = slice(12, 15)
S_ = 15
BV = slice(16, 19)
DYAW = 19
BGL = slice(20, 22)
BGY = slice(22, 25)

SLIP = slice(25, 28)

N_INS = 15
N_VEHICLE = 25
N_ADAPTIVE = 28


def n_base(strategy: int) -> int:
    """Size of the fixed part of the error state: 15 (strategy 1, GPS/INS), 25 (2-4) or 28 (5)."""
    if strategy not in (1, 2, 3, 4, 5):
        raise ValueError(f"strategy must be 1, 2, 3, 4 or 5, got {strategy!r}")
    return {1: N_INS, 5: N_ADAPTIVE}.get(strategy, N_VEHICLE)


@dataclass
class Estimate:
    """The whole-state estimate the error state is relative to."""

    nav: NavState
    acc_bias_mps2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gyro_bias_radps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    wss_scale: float = 1.0
    bv_rad: np.ndarray = field(default_factory=lambda: np.zeros(3))      # (alpha, beta, gamma) eq (1)
    yrs_bias_radps: float = 0.0
    gl_bias_mps2: np.ndarray = field(default_factory=lambda: np.zeros(2))
    bgy_rad: np.ndarray = field(default_factory=lambda: np.zeros(3))     # eq (2)
    amb_cyc: np.ndarray = field(default_factory=lambda: np.zeros(0))     # SD ambiguities, state order
    slip_k: np.ndarray = field(default_factory=lambda: np.zeros(3))   # strategy 5: k_lat, k_drive, k_brake

    def copy(self) -> "Estimate":
        return Estimate(self.nav.copy(), self.acc_bias_mps2.copy(), self.gyro_bias_radps.copy(),
                        float(self.wss_scale), self.bv_rad.copy(), float(self.yrs_bias_radps),
                        self.gl_bias_mps2.copy(), self.bgy_rad.copy(), self.amb_cyc.copy(), self.slip_k.copy())


def retract(est: Estimate, dx: np.ndarray, nb: int) -> Estimate:
    """The true state implied by estimate ``est`` and error ``dx`` (conventions above)."""
    out = est.copy()
    nav = out.nav
    nav.r_e = est.nav.r_e - dx[R_]
    nav.v_e = est.nav.v_e - dx[V_]
    nav.R_e_b = so3_exp(-dx[EPS]) @ est.nav.R_e_b
    out.acc_bias_mps2 = est.acc_bias_mps2 + dx[BA]
    out.gyro_bias_radps = est.gyro_bias_radps + dx[BG]
    if nb >= N_VEHICLE:
        out.wss_scale = est.wss_scale - dx[S_]
        out.bv_rad = est.bv_rad - dx[BV]
        out.yrs_bias_radps = est.yrs_bias_radps - dx[DYAW]
        out.gl_bias_mps2 = est.gl_bias_mps2 - dx[BGL]
        out.bgy_rad = est.bgy_rad - dx[BGY]
    if nb == N_ADAPTIVE:
        out.slip_k = est.slip_k - dx[SLIP]
    if est.amb_cyc.size:
        out.amb_cyc = est.amb_cyc - dx[nb:nb + est.amb_cyc.size]
    return out
