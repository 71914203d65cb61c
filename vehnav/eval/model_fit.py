"""The WSS calibration each case's model *can* recover on a simulated drive: a second truth.

The paper's WSS model (eqs (12)-(14), (22), (24)) has a constant scale ``S`` and a constant
b-v misalignment ``M_BV``, and no drive-wheel slip. The simulated rear-drive car's rear
wheels read ``(1 + e)(1 + kappa)`` times their longitudinal speed, and its body pitches and
rolls on the suspension, so the velocity has vertical and lateral components in the (body-
fixed) v frame that vary with every manoeuvre. A constant ``S`` and ``M_BV`` then cannot
match the physical truth; what an estimator converges to is the constant calibration that
best fits its model to the drive. This module computes that fit from the noise-free truth,
one least-squares problem per case: the rows of the case's WSS factor at 1 Hz above
0.5 m/s, each with its sigma, over ``(S, alpha, beta, gamma)`` of eq (1) (the heading
``gamma`` only where the estimator estimates it).

The truth: the rear-axle centre's velocity in b, ``R_e_b^T v_e + w_eb_b x lever_b`` (eq
(22)'s predicted velocity at the truth; ``truth.csv``'s attitude and velocity, ``w_eb_b``
from central differences of the attitude, ``truth.toml``'s rear-axle lever arm), and the
rear-wheel average ``(1 + e) v (1 + kappa_rear)`` (``truth.csv``'s speed, CG side slip and
``kappa_rear``). ``P = R(angles) v_b`` is the predicted velocity in v for trial angles
(`vehnav.models.misalignment.dcm`). Rows:

* every case: the vertical constraint ``0 - P_z`` (``nhc_sigma_mps``, the z row of eq (24));
* case I (strategy 2): the longitudinal row ``S v_WSS - P_y`` (sigma ``sigma_wss / sqrt 2``)
  and the lateral constraint ``0 - P_x`` (``nhc_sigma_mps``);
* case II (strategy 3): the longitudinal row. The lateral row compares the GL/YRS velocity
  rotated by the estimated ``R_v_b`` with the predicted velocity rotated by the same
  matrix: from the noise-free truth it is zero whatever the angles and carries no row
  (`vehnav.ekf.updates`, ``CASE2_HOLD_BV_HEADING``). The heading is seen through the
  longitudinal row and the rear axle's lateral velocity, which correlates with ``kappa``;
* case III (strategy 4): eq (14) puts ``S v_WSS`` along eq (11)'s ``beta_r``, the direction
  of the rear axle's horizontal velocity as the estimated ``R_v_b`` sees it, which is
  ``P``'s: the residual is ``S v_WSS - |P_xy|`` along it, whatever the heading (held in
  every mode).

Where an estimator holds the heading at its prior (case II in the filter and the
incremental solver, case III everywhere): ``held_heading_rad``, the other three fitted.

``slip`` (optional regressors, `fit_case`): the same fit with a drive-slip term the paper
does not have, ``S v_WSS / (1 + slip @ k)`` (`studies/calibration_model_fit.py`).

An evaluation of estimates against the simulator's truth, like `vehnav.eval.calibration`:
truth is read here, never inside an estimator. Written here (not from a library): a
small least squares of this package's own model rows.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from vehnav import frames
from vehnav.models import misalignment as MIS
from vehnav.models import wss as mwss
from vehnav.options import Options, VehicleOptions

CASE_OF_STRATEGY = {2: 1, 3: 2, 4: 3}      # strategy -> WSS case (eqs (12)-(14))
ANGLES = ("bv_alpha_rad", "bv_beta_rad", "bv_gamma_rad")


@dataclass(frozen=True)
class WssTruthRows:
    """The noise-free rows at 1 Hz above 0.5 m/s: the rear-axle centre's velocity in b
    ``v_rear_b_mps`` (n, 3), the rear-wheel average ``w_mps`` the sensors would read without
    noise, the longitudinal speed ``v_mps`` and the rear axle's lateral velocity ``lat_mps``
    (``v tan beta_r``), ``t_gps_s``; ``b_to_v_rad`` the true mounting, ``S_eq22`` the tyre's
    scale, ``sigma_wss_mps`` one wheel's noise sigma."""

    t_gps_s: np.ndarray
    v_rear_b_mps: np.ndarray
    v_mps: np.ndarray
    lat_mps: np.ndarray
    w_mps: np.ndarray
    b_to_v_rad: np.ndarray
    S_eq22: float
    radius_scale_error: float
    sigma_wss_mps: float


def truth_rows(truth, truth_toml: Path, sigma_wss_mps: float, step_s: float = 1.0,
               min_speed_mps: float = 0.5) -> WssTruthRows:
    """`WssTruthRows` from a `vehnav.drive.Truth` (with the simulator's extras, at a higher
    rate than ``step_s``) and its ``truth.toml``."""
    tt = tomllib.loads(Path(truth_toml).read_text())
    ex = truth.extras
    need = ("speed_mps", "side_slip_cg_rad", "side_slip_rear_rad", "kappa_rear")
    missing = [n for n in need if n not in ex]
    if "radius_scale_error" not in tt.get("wheels", {}):
        missing.append("[wheels] radius_scale_error")
    if "rear_axle" not in tt.get("lever_arms_b_m", {}):
        missing.append("[lever_arms_b_m] rear_axle")
    if missing:
        raise ValueError(f"{truth_toml}: the WSS model fit needs truth.csv extras {need}, truth.toml's "
                         f"[wheels] radius_scale_error and [lever_arms_b_m] rear_axle (missing: {missing}); "
                         "is this a simulated drive?")
    t = np.asarray(truth.t_gps_s, float)
    dt = float(np.median(np.diff(t[:100])))
    stride = max(int(round(step_s / dt)), 1)
    k = np.arange(stride, t.size - 1, stride)                       # central differences need k +- 1
    R = frames.dcm_from_quat(truth.q_e_b[np.concatenate([k - 1, k, k + 1])]).reshape(3, k.size, 3, 3)
    w_eb_b = Rotation.from_matrix(np.einsum("nji,njk->nik", R[0], R[2])).as_rotvec() / (t[k + 1] - t[k - 1])[:, None]
    lever = np.asarray(tt["lever_arms_b_m"]["rear_axle"], float)
    # eq (22)'s rear-axle velocity at the truth, in b (zero b-v angles: R_v_b = I)
    v_b = mwss.predicted_velocity_v(np.zeros(3), R[1], truth.v_e[k], w_eb_b, lever)
    e = float(tt["wheels"]["radius_scale_error"])
    v = ex["speed_mps"][k] * np.cos(ex["side_slip_cg_rad"][k])       # longitudinal, any point
    lat = v * np.tan(ex["side_slip_rear_rad"][k])                    # at the rear axle
    w = (1.0 + e) * v * (1.0 + ex["kappa_rear"][k])
    m = v > min_speed_mps
    return WssTruthRows(t[k][m], v_b[m], v[m], lat[m], w[m], np.radians(tt["wheels"]["b_to_v_deg"]),
                        float(tt["wheels"]["S_eq22"]), e, float(sigma_wss_mps))


def fit_case(rows: WssTruthRows, case: int, slip: np.ndarray | None = None,
             held_heading_rad: float | None = None, nhc_sigma_mps: float = VehicleOptions.nhc_sigma_mps) -> dict:
    """The least-squares ``S`` and b-v angles of case 1, 2 or 3 (module docstring); ``slip``
    (n, p): regressors of a slip term ``kappa = slip @ k``, fitted too; ``held_heading_rad``:
    the heading held there (case 3: the truth's when not given). Returns ``S``,
    ``angles_rad`` (alpha, beta, gamma), ``heading_rad``, ``heading_minus_truth_rad``,
    ``angles_minus_truth_rad`` and ``slopes``; ``nhc_sigma_mps``: the constraints' sigma
    (`vehnav.options.VehicleOptions`)."""

    if case not in (1, 2, 3):
        raise ValueError(f"fit_case is for cases 1, 2 and 3, got {case}")
    sig = rows.sigma_wss_mps / np.sqrt(2.0)
    ang0 = rows.b_to_v_rad
    held = held_heading_rad
    if case == 3 and held is None:
        held = float(ang0[2])                                         # not seen: the truth
    n_ang = 2 if held is not None else 3
    n_slip = 0 if slip is None else slip.shape[1]
    v_b = rows.v_rear_b_mps

    def res(p):
        S, ang = p[0], p[1:1 + n_ang]
        if held is not None:
            ang = np.array([ang[0], ang[1], held])
        P = v_b @ MIS.dcm(ang).T
        kappa = 0.0 if slip is None else slip @ p[1 + n_ang:]
        Sw = S * rows.w_mps / (1.0 + kappa)
        r = [(Sw - (np.hypot(P[:, 0], P[:, 1]) if case == 3 else P[:, 1])) / sig, -P[:, 2] / nhc_sigma_mps]
        if case == 1:
            r.append(-P[:, 0] / nhc_sigma_mps)
        return np.concatenate(r)

    S0 = float(rows.v_mps @ rows.w_mps / (rows.w_mps @ rows.w_mps))
    sol = least_squares(res, x0=[S0, *ang0[:n_ang]] + [0.0] * n_slip, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    ang = np.array([*sol.x[1:1 + n_ang]] + ([held] if held is not None else []), float)
    return {"S": float(sol.x[0]), "angles_rad": ang.tolist(), "angles_minus_truth_rad": (ang - ang0).tolist(),
            "heading_rad": float(ang[2]), "heading_minus_truth_rad": float(ang[2] - ang0[2]),
            "slopes": sol.x[1 + n_ang:].tolist()}


def model_truth(truth, truth_toml: Path, sigma_wss_mps: float, strategy: int,
                held_heading_rad: float | None = None,
                nhc_sigma_mps: float = VehicleOptions.nhc_sigma_mps) -> dict[str, float]:
    """The rows `vehnav.eval.calibration.check_at_end` compares with this case's optimum,
    for strategies 2-4 (nothing for strategy 1): ``wss_scale_model``, ``bv_alpha_rad_model``,
    ``bv_beta_rad_model`` and, unless the heading is held (``held_heading_rad``; always in
    case III), ``bv_gamma_rad_model``."""
    case = CASE_OF_STRATEGY.get(strategy) if isinstance(strategy, int) else None
    if case is None:
        return {}
    f = fit_case(truth_rows(truth, truth_toml, sigma_wss_mps), case, held_heading_rad=held_heading_rad,
                 nhc_sigma_mps=nhc_sigma_mps)
    out = {"wss_scale_model": f["S"]}
    held = held_heading_rad is not None or case == 3
    for name, a in zip(ANGLES[:2] if held else ANGLES, f["angles_rad"]):
        out[f"{name}_model"] = float(a)
    return out


def case2_heading_held(mode: str, options: Options | None = None) -> bool:
    """Whether ``mode`` holds the case II (strategy 3) b-v heading at its prior mean under
    ``options`` (default: the defaults; `vehnav.options.Options.vehicle_for`): which
    optimum to compare its estimates with."""
    return bool((options or Options()).vehicle_for(mode).case2_hold_bv_heading)


def model_truth_for(truth, truth_toml: Path, wheels, mode: str, strategy: int,
                    options: Options | None = None) -> dict[str, float]:
    """`model_truth` for ``mode``'s estimates of ``strategy`` on a drive with ``wheels``
    (`vehnav.config.WheelSpec`: its sigma, and the prior a held heading sits at), under the
    estimator ``options`` that made them (default: the defaults)."""
    if not isinstance(strategy, int) or strategy not in CASE_OF_STRATEGY or wheels is None:
        return {}                                 # constraint strategies: no model optimum here
    vo = (options or Options()).vehicle_for(mode)
    held = strategy == 3 and vo.case2_hold_bv_heading
    return model_truth(truth, truth_toml, wheels.sigma_mps, strategy,
                       held_heading_rad=wheels.mount_rad[2] if held else None, nhc_sigma_mps=vo.nhc_sigma_mps)
