"""The slip compliances the simulator's tyre model implies (truth for strategy 5).

Strategy 5 (`vehnav.models.slip_compliance`) estimates three drive-wide constants, with
``f^v`` the specific force of the IMU rotated into the vehicle frame v (X right, Y forward,
Z up; v rolls and pitches with the body on its suspension):

* ``k_lat``: rear-axle side slip ``tan(beta_r) = k_lat f_x^v`` [rad per m/s^2];
* ``k_drive``, ``k_brake``: rear-wheel slip ratio
  ``kappa = k_drive max(f_y^v + c, 0) + k_brake min(f_y^v + c, 0)`` [1 per m/s^2], ``c`` the
  estimator's road load (``VehicleOptions.slip_road_load_mps2``).

Two truths, as for the WSS scale (``S_eq22`` / ``S_effective``):

`closed_form`
    the small-signal (linear tyre range, ``f -> 0``) values from `VehicleParams` alone,
    derived in ``docs/slip-truth.md``: with ``L = l_f + l_r``, ``g`` standard gravity,
    roll gain ``k_phi`` and pitch gain ``k_theta`` [rad per m/s^2], rear cornering stiffness
    ``C_r`` [N/rad], longitudinal stiffness per load ``K``, front brake share ``s_f``::

        k_lat   = - m l_f / (L C_r (1 + g k_phi))
        k_drive =   L / (K g l_f (1 + g k_theta))          (rear drive: all traction at the rear)
        k_brake =   (1 - s_f) L / (K g l_f (1 + g k_theta))

`drive_fit`
    the weighted least-squares fit of the simulator's own true ``tan(beta_r)`` and
    ``kappa_rear`` over one drive's linear tyre range on the regressors with the kink at
    ``f_y^v = 0`` and a free constant (the estimator's before it had the road load; since then
    the closed form is the truth to compare with, ``docs/slip-truth.md``). It differs from the closed form
    where the tyre model is not the estimator's: the traction/braking kink lies at zero
    tyre force (``f_y^v`` about ``-(rolling resistance + drag) / m``), not at ``f_y^v = 0``,
    so on a drive with much light braking ``k_brake`` is pulled towards ``k_drive``; load
    transfer bends the curve; a banked road tilts v without suspension roll.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vehnav import frames
from vehnav.sim.dynamics import VehicleParams

G_MPS2 = frames.G0_MPS2       # the dynamics' weight m g


@dataclass(frozen=True)
class SlipCompliances:
    """``(k_lat, k_drive, k_brake)``: rad per m/s^2, then 1 per m/s^2 (module docstring)."""

    lat_rad_per_mps2: float
    drive_per_mps2: float
    brake_per_mps2: float

    def as_toml(self, suffix: str = "") -> dict[str, float]:
        """truth.toml's ``[wheels]`` keys (``slip_lat{suffix}_rad_per_mps2``, ...)."""
        return {f"slip_lat{suffix}_rad_per_mps2": float(self.lat_rad_per_mps2),
                f"slip_drive{suffix}_per_mps2": float(self.drive_per_mps2),
                f"slip_brake{suffix}_per_mps2": float(self.brake_per_mps2)}


def closed_form(p: VehicleParams, longitudinal_slip: bool = True) -> SlipCompliances:
    """The small-signal slip compliances of the simulator's car (module docstring;
    derivation in ``docs/slip-truth.md``). ``longitudinal_slip=False``: the wheel speeds
    carry no slip (`vehnav.sim.vehicle_sensors.WheelErrorModel`), so ``k_drive = k_brake = 0``."""
    L = p.cg_to_front_m + p.cg_to_rear_m
    k_lat = -p.mass_kg * p.cg_to_front_m / (L * p.rear_cornering_stiffness_npr
                                            * (1.0 + G_MPS2 * p.roll_gain_rad_per_mps2))
    if not longitudinal_slip:
        return SlipCompliances(k_lat, 0.0, 0.0)
    per_force = L / (p.long_stiffness_per_load * G_MPS2 * p.cg_to_front_m * (1.0 + G_MPS2 * p.pitch_gain_rad_per_mps2))
    return SlipCompliances(k_lat, per_force, (1.0 - p.brake_front_share) * per_force)


@dataclass(frozen=True)
class LinearRange:
    """Which truth samples `drive_fit` uses: the rear tyres in their linear range."""

    min_speed_mps: float = 3.0        # the tyre model's low-speed regularization (1 m/s) stays below 6 %
    max_rear_use: float = 0.3         # rear tyres' force / (mu F_z): their curves within ~3 % of linear
    max_demand_use: float = 0.9       # the driver's demand below the wheels' spin/lock point


def rear_tyre_use(p: VehicleParams, f_v_mps2, mu) -> np.ndarray:
    """Steady-state friction use of the rear tyres, ``|F_r| / (mu F_z,r)``, from ``f^v``:
    laterally ``|f_x| / (mu g)`` (the rear axle carries the share ``l_f / L`` of both the
    lateral force and the weight), longitudinally ``|f_y| L / (mu g l_f)`` times the rear's
    share of the force (all of the traction, ``1 - s_f`` of the braking)."""
    f = np.asarray(f_v_mps2, float)
    L = p.cg_to_front_m + p.cg_to_rear_m
    share = np.where(f[:, 1] >= 0.0, 1.0, 1.0 - p.brake_front_share)
    return np.hypot(f[:, 0], share * f[:, 1] * L / p.cg_to_front_m) / (np.asarray(mu, float) * G_MPS2)


def drive_fit(p: VehicleParams, f_v_mps2, tan_beta_rear, kappa_rear, v_fwd_mps, mu, demand_use,
              rng: LinearRange = LinearRange(), longitudinal_slip: bool = True) -> SlipCompliances:
    """The slip compliances fitted to one drive's truth with the estimator's regressors.

    Parameters
    ----------
    p : the simulated car (for the rear tyres' use, `rear_tyre_use`).
    f_v_mps2 : (n, 3) true specific force of the IMU in v.
    tan_beta_rear : (n,) true ``tan(beta_r)`` of the rear-axle centre (``v_x / v_y`` in v).
    kappa_rear : (n,) true rear-wheel slip ratio (what the wheel speeds carry).
    v_fwd_mps : (n,) forward speed of the rear-axle centre in v: the weights are its square,
        as in the estimator's rows (``k_lat f_x v_y - v_x`` and ``(1 + kappa) v_y``, each with a
        constant noise).
    mu, demand_use : (n,) surface friction and the driver's traction demand / (mu F_z)
        (`vehnav.sim.dynamics.DynamicsResult`), for the linear range ``rng``.
    longitudinal_slip : False when the wheel speeds carry no slip: ``k_drive = k_brake = 0``.

    Returns the weighted least squares of ``tan(beta_r) = k_lat f_x`` (no constant, as the
    estimator's lateral row) and ``kappa = c + k_drive max(f_y, 0) + k_brake min(f_y, 0)``.
    Raises ValueError when the linear range holds fewer than 10 samples with a lateral force,
    or (with ``longitudinal_slip``) on either side of ``f_y = 0`` (no braking or no traction
    to fit).
    """
    f = np.asarray(f_v_mps2, float)
    v = np.asarray(v_fwd_mps, float)
    sel = ((v >= rng.min_speed_mps) & (rear_tyre_use(p, f, mu) <= rng.max_rear_use)
           & (np.asarray(demand_use) <= rng.max_demand_use))
    fx, fy, w = f[sel, 0], f[sel, 1], np.abs(v[sel])
    if np.count_nonzero(fx) < 10:
        raise ValueError("drive_fit: fewer than 10 samples with a lateral force in the linear tyre range")
    k_lat = float(np.sum(w**2 * fx * np.asarray(tan_beta_rear)[sel]) / np.sum(w**2 * fx**2))
    if not longitudinal_slip:
        return SlipCompliances(k_lat, 0.0, 0.0)
    if min(np.count_nonzero(fy > 0.0), np.count_nonzero(fy < 0.0)) < 10:
        raise ValueError("drive_fit: fewer than 10 traction or braking samples in the linear tyre range")
    A = np.column_stack([np.ones_like(fy), np.maximum(fy, 0.0), np.minimum(fy, 0.0)])
    _, k_drive, k_brake = np.linalg.lstsq(A * w[:, None], np.asarray(kappa_rear)[sel] * w, rcond=None)[0]
    return SlipCompliances(k_lat, float(k_drive), float(k_brake))


def truth_samples(b, t_rel_s) -> dict[str, np.ndarray]:
    """`drive_fit`'s inputs from a built scenario (`vehnav.sim.scenario.BuiltScenario`) at
    ``t_rel_s``: the instantaneous true ``f^v`` of the IMU (``R_v_b f^b``), the rear-axle
    centre's ``tan(beta_r)`` and forward speed in v (truth.csv's ``side_slip_rear_rad`` is
    ``atan`` of the former), and the dynamics' ``kappa_rear``, ``mu``, ``demand_use``."""
    from vehnav.sim.trajectory import specific_force_b
    from vehnav.sim.vehicle_sensors import point_velocity_v

    t = np.asarray(t_rel_s, float)
    kin = b.trajectory.kinematics(t)
    f_v = specific_force_b(kin) @ b.geometry.R_v_b().T
    v_v, _ = point_velocity_v(b, t, b.geometry.rear_axle_v(b.params), kin)
    d = b.dyn
    with np.errstate(divide="ignore", invalid="ignore"):
        tan_beta = np.where(v_v[:, 1] != 0.0, v_v[:, 0] / v_v[:, 1], 0.0)
    return {"f_v_mps2": f_v, "tan_beta_rear": tan_beta, "kappa_rear": np.interp(t, d.t_s, d.kappa_rear),
            "v_fwd_mps": v_v[:, 1], "mu": np.interp(t, d.t_s, d.mu),
            "demand_use": np.interp(t, d.t_s, d.demand_use)}
