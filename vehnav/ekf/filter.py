"""The paper's centralized error-state Kalman filter: prediction with eq (3), updates with
eq (15), closed-loop feedback.

Prediction (every mechanization step, 20 Hz from 100 Hz IMU data as in the paper)
    The whole state is propagated by `vehnav.ins.strapdown.strapdown_step` on IMU
    increments corrected by the estimated biases; the error covariance by the discrete
    form of eq (3) ``d(dx)/dt = F dx + G w``, over ``FilterOptions.cov_steps`` mechanization steps at a
    time (0.2 s; and always up to the time of an update), which is 4x cheaper and, with
    the cubic term below, indistinguishable:

    * ``F`` and ``G`` of eq (3) from `vehnav.ekf.dynamics` (the models' one copy), with
      the mean of the step's first and last ``R_e_b`` and ``f_b`` the mean bias-corrected
      specific force of the step; ``dynamics.discretize(..., "second_order")``:
      ``Q_d = Q_c T + (F Q_c + Q_c F^T) T^2/2 + F Q_c F^T T^3/3`` (``Q_c = G Q G^T``),
      ``Phi = I + F T + (F T)^2/2`` plus the cubic term ``(F T)^3/6`` (it carries the
      position <- gyro-bias coupling; tested against a numerical linearization of the
      mechanization). Van Loan's exact method (``"van_loan"``) is available; it costs
      ~100x the rest of the step for no visible difference (docs/options.md, ``cov_steps``);
    * the Gauss-Markov bias blocks (IMU, and YRS/G-sensor for strategies 2-4) use the
      exact discrete process, transition ``exp(-T/tau)`` and variance
      ``sigma^2 (1 - exp(-2T/tau))`` (`dynamics.gauss_markov_discrete`), so that any
      number of filter steps between two graph nodes composes to the factor graph's
      ``Q = sigma^2 (1 - exp(-2 dt/tau))`` exactly; the estimated biases decay by the same
      ``exp(-T/tau)``, so the residual biases follow the same process;
    * WSS scale and the two misalignment triples are random constants (no process noise,
      as the paper); DD ambiguities are constants per arc.

Update (eq (15)): residual ``z = y - h(x_hat) = H dx + w``, the Joseph form for ``P``,
then feedback: the estimated error is applied to the whole state by `state.retract` and
the error state reset to zero (closed loop).
"""

from __future__ import annotations

import numpy as np

from vehnav import frames
from vehnav.config import DriveConfig
from vehnav.ekf import dynamics as D
from vehnav.ekf import state as S
from vehnav.ekf.state import Estimate
from vehnav.ins.strapdown import NavState, strapdown_step

from vehnav.models.gravity import gravity_gradient_e

_OMEGA = frames.skew(frames.earth_rate_e())
_I3 = np.eye(3)


class ErrorStateEKF:
    """Error state, covariance and whole-state estimate; see the module docstring.

    ``P0_diag``: initial variances of the base states (length `state.n_base(strategy)`)
    or their full covariance matrix.
    Ambiguity states are added with `add_ambiguity` and removed with `remove_ambiguities`.
    """

    def __init__(self, config: DriveConfig, strategy: int, est: Estimate, P0_diag, gradient_reuse_m: float = 100.0):
        self.strategy = int(strategy)
        self.nb = S.n_base(self.strategy)
        self.est = est
        P0 = np.asarray(P0_diag, float)
        if P0.shape == (self.nb,):
            P0 = np.diag(P0)
        if P0.shape != (self.nb, self.nb):
            raise ValueError(f"P0: expected {self.nb} variances or a {self.nb}x{self.nb} matrix, got {P0.shape}")
        self.P = P0.copy()
        imu = config.imu
        self.acc_gm = (imu.acc_bias_sigma_mps2, imu.acc_bias_tau_s)
        self.gyro_gm = (imu.gyro_bias_sigma_radps, imu.gyro_bias_tau_s)
        self.Qc = D.nav_process_noise_psd(imu.acc_vrw_mps_per_sqrt_s, imu.gyro_arw_rad_per_sqrt_s,
                                          imu.acc_bias_sigma_mps2, imu.acc_bias_tau_s,
                                          imu.gyro_bias_sigma_radps, imu.gyro_bias_tau_s)
        if self.nb >= S.N_VEHICLE:
            g = config.glyrs
            self.yrs_gm = (g.yrs_bias_sigma_radps, g.yrs_bias_tau_s)
            self.gl_gm = (g.gl_bias_sigma_mps2, g.gl_bias_tau_s)
        self.feedback_listeners: list = []  # callables f(dx) told of every applied correction
        self.amb_keys: list = []          # key per ambiguity state, in state order
        self.amb_index: dict = {}         # key -> position in amb_keys
        self.last_gyro_radps = np.zeros(3)  # bias-corrected angular rate of the last sample (lever arms)
        self.last_gyro_raw_radps = np.zeros(3)
        self.last_f_b_mps2 = np.zeros(3)
        self._N_r = None          # gravity gradient, recomputed every gradient_reuse_m of travel
        self.gradient_reuse_m = float(gradient_reuse_m)   # `vehnav.options.FilterOptions`
        self._N_e = None
        self._gm_cache: dict = {}
        self._acc_T = 0.0         # steps accumulated since the last covariance propagation
        self._acc_dv = np.zeros(3)
        self._acc_R0 = self._acc_r0 = None

    # --- sizes -----------------------------------------------------------------------
    @property
    def n(self) -> int:
        return self.P.shape[0]

    @property
    def nav(self) -> NavState:
        return self.est.nav

    # --- prediction --------------------------------------------------------------------
    def _discrete_ins(self, R_e_b, f_b, r_e, T):
        """Phi and Q_d of the INS block over ``T`` (eq (3), `vehnav.ekf.dynamics`)."""
        if self._N_r is None or np.sum((r_e - self._N_r) ** 2) > self.gradient_reuse_m ** 2:
            self._N_r, self._N_e = np.array(r_e, float), gravity_gradient_e(r_e)
        F = D.nav_error_F(R_e_b, f_b, r_e, self.acc_gm[1], self.gyro_gm[1], N_e=self._N_e)
        Phi, Qd = D.discretize(F, D.nav_error_G(R_e_b), self.Qc, T, method="second_order")
        FT = F * T
        Phi += FT @ FT @ FT / 6.0
        for sl, (phi, q) in ((S.BA, self._gm(T, *self.acc_gm)), (S.BG, self._gm(T, *self.gyro_gm))):
            Phi[sl, sl] = phi * _I3
            Qd[sl, sl] = q * _I3
        return Phi, Qd

    def _gm(self, T, sigma, tau):
        """`dynamics.gauss_markov_discrete`, cached per (T, sigma, tau)."""
        key = (T, sigma, tau)
        out = self._gm_cache.get(key)
        if out is None:
            out = self._gm_cache[key] = D.gauss_markov_discrete(sigma, tau, T)
        return out

    def predict(self, dtheta_b, dv_b, h_s, propagate: bool = True) -> None:
        """One mechanization step on raw IMU increments (m, 3) with sample durations ``h_s``.

        The covariance is propagated when ``propagate`` (over all the steps since the last
        propagation, with their mean specific force and the mean of the first and last
        attitude); the loop propagates every ``FilterOptions.cov_steps`` steps and before every update.
        """
        dth = np.atleast_2d(dtheta_b)
        dv = np.atleast_2d(dv_b)
        h = np.broadcast_to(np.asarray(h_s, float), (dth.shape[0],))
        T = float(h.sum())
        e = self.est
        dth_c = dth - np.outer(h, e.gyro_bias_radps)
        dv_c = dv - np.outer(h, e.acc_bias_mps2)
        nav0 = e.nav
        if self._acc_T == 0.0:
            self._acc_R0, self._acc_r0 = nav0.R_e_b, nav0.r_e
        self._acc_T += T
        self._acc_dv += dv_c.sum(axis=0)
        e.nav = strapdown_step(nav0, dth_c, dv_c, h)
        self.last_gyro_radps = dth_c[-1] / h[-1]
        self.last_gyro_raw_radps = dth[-1] / h[-1]
        self.last_f_b_mps2 = dv_c.sum(axis=0) / T
        e.acc_bias_mps2 = self._gm(T, *self.acc_gm)[0] * e.acc_bias_mps2
        e.gyro_bias_radps = self._gm(T, *self.gyro_gm)[0] * e.gyro_bias_radps
        if self.nb >= S.N_VEHICLE:
            e.yrs_bias_radps *= self._gm(T, *self.yrs_gm)[0]
            e.gl_bias_mps2 = self._gm(T, *self.gl_gm)[0] * e.gl_bias_mps2
        if propagate:
            self.propagate_covariance()

    def propagate_covariance(self) -> None:
        """Covariance over the steps accumulated since the last call (module docstring)."""
        T = self._acc_T
        if T == 0.0:
            return
        R_mid = 0.5 * (self._acc_R0 + self.est.nav.R_e_b)   # F at the mid-attitude (f_e, R_b^e)
        Phi, Qd = self._discrete_ins(R_mid, self._acc_dv / T, self._acc_r0, T)
        self._acc_T = 0.0
        self._acc_dv = np.zeros(3)
        # block-diagonal transition: INS block full, the rest diagonal
        P = self.P
        n = self.n
        d_rest = np.ones(n - 15)
        q_rest = np.zeros(n - 15)
        if self.nb >= S.N_VEHICLE:
            py, qy = self._gm(T, *self.yrs_gm)
            pgl, qgl = self._gm(T, *self.gl_gm)
            d_rest[S.DYAW - 15] = py
            q_rest[S.DYAW - 15] = qy
            d_rest[S.BGL.start - 15:S.BGL.stop - 15] = pgl
            q_rest[S.BGL.start - 15:S.BGL.stop - 15] = qgl
        Pii = P[:15, :15]
        P[:15, :15] = Phi @ Pii @ Phi.T + Qd
        if n > 15:
            Pir = (Phi @ P[:15, 15:]) * d_rest[None, :]
            P[:15, 15:] = Pir
            P[15:, :15] = Pir.T
            P[15:, 15:] *= np.outer(d_rest, d_rest)
            P[15:, 15:] += np.diag(q_rest)

    # --- update --------------------------------------------------------------------------
    def update(self, z, H, R, gate_chi2: float | None = None):
        """Eq (15) update with residual ``z`` (m,), design ``H`` (m, n), covariance ``R``
        (propagates the covariance first if steps are pending).

        Returns the normalized innovation squared, or None if rejected by ``gate_chi2``
        (a threshold on it). Applies the feedback before returning.
        """
        self.propagate_covariance()
        z = np.atleast_1d(np.asarray(z, float))
        H = np.atleast_2d(H)
        R = np.atleast_2d(R)
        P = self.P
        PHt = P @ H.T
        Sm = H @ PHt + R
        try:
            L = np.linalg.cholesky(Sm)
        except np.linalg.LinAlgError:
            return None
        w = np.linalg.solve(L, z)
        nis = float(w @ w)
        if gate_chi2 is not None and nis > gate_chi2:
            return None
        K = np.linalg.solve(L.T, np.linalg.solve(L, PHt.T)).T   # P H^T S^-1
        dx = K @ z
        IKH = np.eye(self.n) - K @ H
        P = IKH @ P @ IKH.T + K @ R @ K.T
        self.P = 0.5 * (P + P.T)
        self.feedback(dx)
        return nis

    def feedback(self, dx) -> None:
        """Closed loop: apply the estimated error to the whole state; error state -> 0."""
        self.est = S.retract(self.est, np.asarray(dx, float), self.nb)
        for listener in self.feedback_listeners:
            listener(dx)

    # --- ambiguity states --------------------------------------------------------------------
    def add_ambiguity(self, key, value_cyc: float, J=None, var_extra: float = 0.0) -> int:
        """Append an ambiguity state ``N = value`` whose error is ``J @ dx + e``, ``var(e) =
        var_extra`` (``J`` None: independent). Returns its index in the error state."""
        n = self.n
        P = np.zeros((n + 1, n + 1))
        P[:n, :n] = self.P
        if J is not None:
            PJ = self.P @ J
            P[:n, n] = PJ
            P[n, :n] = PJ
            P[n, n] = J @ PJ + var_extra
        else:
            P[n, n] = var_extra
        self.P = P
        self.amb_index[key] = len(self.amb_keys)
        self.amb_keys.append(key)
        self.est.amb_cyc = np.append(self.est.amb_cyc, float(value_cyc))
        return n

    def amb_state(self, key) -> int:
        """Position of the ambiguity ``key`` in the error state."""
        return self.nb + self.amb_index[key]

    def remove_ambiguities(self, keys) -> None:
        keys = [k for k in keys if k in self.amb_index]
        if not keys:
            return
        drop = {self.amb_index[k] for k in keys}
        keep_amb = [i for i in range(len(self.amb_keys)) if i not in drop]
        keep = np.r_[np.arange(self.nb), self.nb + np.array(keep_amb, dtype=int)]
        self.P = self.P[np.ix_(keep, keep)]
        self.est.amb_cyc = self.est.amb_cyc[keep_amb]
        self.amb_keys = [self.amb_keys[i] for i in keep_amb]
        self.amb_index = {k: i for i, k in enumerate(self.amb_keys)}

    # --- reporting ------------------------------------------------------------------------
    def sigma(self, sl) -> np.ndarray:
        return np.sqrt(np.diag(self.P)[sl])
