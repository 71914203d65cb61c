"""The WSS calibration each case's model *can* recover on a simulated drive: a second truth.

The paper's WSS model (eqs (12)-(14), (22), (24)) has no drive-wheel slip: the simulated
rear-drive car's rear wheels read ``(1 + e)(1 + kappa)`` times their longitudinal speed.
A constant ``S`` and ``M_BV`` then cannot match the physical truth; what an estimator
converges to is the constant calibration that best fits its model to the drive. This
module computes that fit from the noise-free truth (``truth.csv``'s extras: speed, the
rear side slip ``beta_r``, ``kappa_rear``; ``truth.toml``: ``e``, ``b_to_v_deg``), one
least-squares problem per case, the rows of the case's WSS factor at 1 Hz above 0.5 m/s,
each with its sigma:

* case I (strategy 2): the longitudinal row ``S v_WSS - (R v)_y`` (sigma ``sigma_wss /
  sqrt 2``) and the lateral non-holonomic row ``0 - (R v)_x`` (``NHC_SIGMA_MPS``), over
  ``(S, b-v heading)``;
* case II (strategy 3): the longitudinal row only: the lateral row compares the GL/YRS
  velocity rotated by the estimated ``R_v_b`` with the INS velocity rotated by the same
  matrix, which does not depend on the heading (`vehnav.ekf.updates`,
  ``CASE2_HOLD_BV_HEADING``), over ``(S, heading)``: the heading through the rear axle's
  lateral velocity ``v tan(beta_r)``, which correlates with the drive slip ``kappa``.

``v`` is the rear-axle velocity in the true v frame ``(v tan beta_r, v, 0)`` (rigid body:
the longitudinal speed is the same at every point); ``R`` the b-v heading error as the
estimators rotate (`vehnav.models.misalignment.dcm` about the truth). The vertical row and
the b-v roll/pitch are left out (no vertical velocity in v: they fit to the truth).
Where an estimator holds the case II heading at its prior (the filter and the incremental
solver, ``CASE2_HOLD_BV_HEADING``), its optimum is ``S`` alone with the heading there:
``held_heading_rad``.

* case III (strategy 4): eq (14) decomposes ``S v_WSS`` along eq (11)'s ``beta_r``, which from
  the noise-free GL/YRS is the direction of the rear axle's velocity as the estimated ``R_v_b``
  sees it, the predicted velocity's direction too: the residual is ``(S v_WSS - |v|)`` along
  it, whatever the heading. ``S`` alone fits the wheel average to the speed ``|v| = v /
  cos beta_r`` (the simulated wheels read the longitudinal speed ``v``), and there is no
  heading row (it is held in every mode).

``slip`` (optional regressors, `fit_case`): the same fit with a drive-slip term the paper
does not have, ``S v_WSS / (1 + slip @ k)`` (`benchmarks/calibration_model_fit.py`).

An evaluation of estimates against the simulator's truth, like `vehnav.eval.calibration`:
truth is read here, never inside an estimator. Written here (not from a library): a
two-parameter least squares of this package's own model rows.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from vehnav.models import misalignment as MIS

CASE_OF_STRATEGY = {2: 1, 3: 2, 4: 3}      # strategy -> WSS case (eqs (12)-(14))


@dataclass(frozen=True)
class WssTruthRows:
    """The noise-free rows at 1 Hz above 0.5 m/s: longitudinal speed ``v_mps``, the rear
    axle's lateral velocity ``lat_mps`` (true v frame), the rear-wheel average ``w_mps`` the
    sensors would read without noise, ``t_gps_s``; ``b_to_v_rad`` the true mounting,
    ``S_eq22`` the tyre's scale, ``sigma_wss_mps`` one wheel's noise sigma."""

    t_gps_s: np.ndarray
    v_mps: np.ndarray
    lat_mps: np.ndarray
    w_mps: np.ndarray
    b_to_v_rad: np.ndarray
    S_eq22: float
    radius_scale_error: float
    sigma_wss_mps: float


def truth_rows(truth, truth_toml: Path, sigma_wss_mps: float, step_s: float = 1.0,
               min_speed_mps: float = 0.5) -> WssTruthRows:
    """`WssTruthRows` from a `vehnav.drive.Truth` (with the simulator's extras) and its
    ``truth.toml``."""
    tt = tomllib.loads(Path(truth_toml).read_text())
    ex = truth.extras
    need = ("speed_mps", "side_slip_cg_rad", "side_slip_rear_rad", "kappa_rear")
    missing = [n for n in need if n not in ex]
    if missing or "radius_scale_error" not in tt.get("wheels", {}):
        raise ValueError(f"{truth_toml}: the WSS model fit needs truth.csv extras {need} and [wheels] "
                         f"radius_scale_error (missing: {missing or ['radius_scale_error']}); is this a "
                         "simulated drive?")
    dt = float(np.median(np.diff(truth.t_gps_s[:100])))
    sel = slice(None, None, max(int(round(step_s / dt)), 1))
    e = float(tt["wheels"]["radius_scale_error"])
    v = ex["speed_mps"][sel] * np.cos(ex["side_slip_cg_rad"][sel])       # longitudinal, any point
    lat = v * np.tan(ex["side_slip_rear_rad"][sel])                        # at the rear axle
    w = (1.0 + e) * v * (1.0 + ex["kappa_rear"][sel])
    m = v > min_speed_mps
    return WssTruthRows(truth.t_gps_s[sel][m], v[m], lat[m], w[m], np.radians(tt["wheels"]["b_to_v_deg"]),
                        float(tt["wheels"]["S_eq22"]), e, float(sigma_wss_mps))


def fit_case(rows: WssTruthRows, case: int, slip: np.ndarray | None = None,
             held_heading_rad: float | None = None) -> dict:
    """The least-squares ``(S, b-v heading)`` of case 1, 2 or 3 (module docstring; case 3:
    ``S`` alone, the heading the held one or the truth); ``slip``
    (n, p): regressors of a slip term ``kappa = slip @ k``, fitted too; ``held_heading_rad``:
    the heading held there, ``S`` (and ``k``) fitted alone. Returns ``S``, ``heading_rad``
    (the fitted or held b-v heading), ``heading_minus_truth_rad`` and ``slopes``."""
    from vehnav.ekf.updates import NHC_SIGMA_MPS

    if case not in (1, 2, 3):
        raise ValueError(f"fit_case is for cases 1, 2 and 3, got {case}")
    sig = rows.sigma_wss_mps / np.sqrt(2.0)
    ang = rows.b_to_v_rad
    V = np.stack([rows.lat_mps, rows.v_mps, np.zeros_like(rows.v_mps)], -1)
    R0 = MIS.dcm(ang)
    n_slip = 0 if slip is None else slip.shape[1]

    held = None if held_heading_rad is None else float(held_heading_rad) - float(ang[2])
    if case == 3 and held is None:
        held = 0.0                                                    # not seen: the truth
    speed = np.hypot(rows.lat_mps, rows.v_mps)

    def res(p):
        S, dh = (p[0], held) if held is not None else p[:2]
        p = p[1:] if held is not None else p[2:]
        R = MIS.dcm(ang + np.array([0.0, 0.0, dh])) @ R0.T           # estimated v <- true v
        P = V @ R.T
        kappa = 0.0 if slip is None else slip @ p
        if case == 3:
            return (S * rows.w_mps / (1.0 + kappa) - speed) / sig
        r = [(S * rows.w_mps / (1.0 + kappa) - P[:, 1]) / sig]
        if case == 1:
            r.append(-P[:, 0] / NHC_SIGMA_MPS)
        return np.concatenate(r)

    S0 = float(rows.v_mps @ rows.w_mps / (rows.w_mps @ rows.w_mps))
    x0 = [S0] + ([] if held is not None else [0.0]) + [0.0] * n_slip
    sol = least_squares(res, x0=x0, xtol=1e-14, ftol=1e-14)
    dh = held if held is not None else float(sol.x[1])
    return {"S": float(sol.x[0]), "heading_rad": float(ang[2] + dh), "heading_minus_truth_rad": dh,
            "slopes": sol.x[1 if held is not None else 2:].tolist()}


def model_truth(truth, truth_toml: Path, sigma_wss_mps: float, strategy: int,
                held_heading_rad: float | None = None) -> dict[str, float]:
    """The rows `vehnav.eval.calibration.check_at_end` compares with this case's optimum:
    ``wss_scale_model`` for strategies 2-4 and, unless the estimator holds the heading at
    ``held_heading_rad`` (always in case III), ``bv_gamma_rad_model``; nothing for strategy 1
    (module docstring)."""
    case = CASE_OF_STRATEGY.get(int(strategy))
    if case is None:
        return {}
    f = fit_case(truth_rows(truth, truth_toml, sigma_wss_mps), case, held_heading_rad=held_heading_rad)
    out = {"wss_scale_model": f["S"]}
    if held_heading_rad is None and case != 3:
        out["bv_gamma_rad_model"] = f["heading_rad"]
    return out


def case2_heading_held(mode: str) -> bool:
    """Whether ``mode`` holds the case II (strategy 3) b-v heading at its prior mean: the
    filter's ``CASE2_HOLD_BV_HEADING``, the incremental solver's `VehicleOptions` default, the
    batch's ``BATCH_VEHICLE_OPTIONS`` (which optimum to compare its estimates with)."""
    from vehnav.graph.vehicle import VehicleOptions

    if mode == "ekf":
        from vehnav.ekf.updates import CASE2_HOLD_BV_HEADING

        return bool(CASE2_HOLD_BV_HEADING)
    if mode == "batch":
        from vehnav.graph.cli import BATCH_VEHICLE_OPTIONS

        return bool(BATCH_VEHICLE_OPTIONS.get("case2_hold_bv_heading", VehicleOptions.case2_hold_bv_heading))
    if mode == "incremental":
        return bool(VehicleOptions.case2_hold_bv_heading)
    raise ValueError(f"unknown mode {mode!r} (ekf, incremental, batch)")


def model_truth_for(truth, truth_toml: Path, wheels, mode: str, strategy: int) -> dict[str, float]:
    """`model_truth` for ``mode``'s estimates of ``strategy`` on a drive with ``wheels``
    (`vehnav.config.WheelSpec`: its sigma, and the prior a held heading sits at)."""
    if int(strategy) not in CASE_OF_STRATEGY or wheels is None:
        return {}
    held = int(strategy) == 3 and case2_heading_held(mode)
    return model_truth(truth, truth_toml, wheels.sigma_mps, strategy,
                       held_heading_rad=wheels.mount_rad[2] if held else None)
