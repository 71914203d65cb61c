"""Calibration estimates vs the simulator's truth: error and error/sigma at the end of a drive.

The truth of the drive-wide constants is in the drive's ``truth.toml`` (``[wheels] S_eq22``,
``b_to_v_deg``; ``[glyrs] b_to_gy_deg``; the residual ionosphere ``[gnss.iono]``), that of the GL/YRS biases (Gauss-Markov processes)
in ``truth.csv``'s extras.

Strategy 5's slip compliances (``slip_lat_rad_per_mps2``, ``slip_drive_per_mps2``,
``slip_brake_per_mps2``) have two truths as well (`vehnav.sim.slip_truth`, docs/slip-truth.md):
the tyre model's closed form (``[wheels] slip_lat_rad_per_mps2`` ...) and the fit of the
drive's own true slip on the estimator's regressors (``[wheels] slip_lat_effective_rad_per_mps2``
..., the rows ``slip_lat_rad_per_mps2_effective`` ...); they differ most in ``k_brake``, whose
regressor's kink is at ``f_y = 0`` while the tyres' is at zero tyre force. The estimators' names and conventions (`vehnav.io.solution_csv`):

* ``wss_scale`` is eq (22)'s S; ``bv_*_rad`` / ``bgy_*_rad`` the eq (1)(2) angles of the b-v
  and b-GY misalignments, in the order of ``b_to_v_deg`` / ``b_to_gy_deg``;
* ``yrs_bias_radps`` is the bias of the drive's right-handed ``yaw_rate_radps`` (minus the
  paper's ``d_Yaw``, the bias of its clockwise rate ``models.glyrs.paper_gamma``): the
  simulator's right-handed bias itself;
* ``gl1_bias_mps2``, ``gl2_bias_mps2`` are the biases of the two G sensors mounted at +-45 deg,
  from the simulator's GY-frame x/y biases ``b1, b2``: ``(b1 + b2) / sqrt 2``, ``(b2 - b1) / sqrt 2``.

The WSS scale has two truths. ``wss_scale`` is the tyre's: ``S_eq22 = 1 / (1 + e)`` of the
radius error. The simulated rear-drive car's wheels also slip (``1 + kappa``, mean ~0.27 %
on the paper drive), which eq (22) has no term for, so what an estimator can recover is
the best constant fit over the drive, ``[wheels] S_effective`` (`vehnav.sim.vehicle_sensors
.effective_scale`): the row ``wss_scale_effective`` compares the same estimate with it.
That fit holds the b-v heading at its truth and compares the wheel average with the
longitudinal speed. Each case's own model fits differently: where it estimates the heading
(strategy 2, and 3 in the batch) the two are fitted together and correlate with the slip,
and eq (14) (strategy 4) compares with the speed magnitude. The simulated body also pitches and rolls on its suspension,
which a constant ``M_BV`` cannot follow. The rows ``wss_scale_model`` and
``bv_{alpha,beta,gamma}_rad_model`` compare the estimates with the case's own optimum
(`vehnav.eval.model_fit`), when `check_at_end` is given it.

A diagnostic for `vehnav bench` and tests: truth is read here, never inside an estimator.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vehnav.solution import SLIP_COLUMNS

CONSTANTS = ("wss_scale", "bv_alpha_rad", "bv_beta_rad", "bv_gamma_rad", "bgy_alpha_rad", "bgy_beta_rad",
             "bgy_gamma_rad")
PROCESSES = ("yrs_bias_radps", "gl1_bias_mps2", "gl2_bias_mps2")
# the batch smoother's residual ionosphere (`vehnav.models.ionosphere`; truth.toml [gnss.iono])
IONO = ("iono_zenith_l1_m", "iono_gradient_east_ppm", "iono_gradient_north_ppm")
# strategy 5's slip compliances (`vehnav.solution.SLIP_COLUMNS`; truth.toml [wheels], `vehnav.sim.slip_truth`)
SLIP = tuple(SLIP_COLUMNS)
NAMES = CONSTANTS + PROCESSES + IONO + SLIP
# truth rows that compare an estimate with a second truth: row -> the estimate's name
ALTERNATES = {"wss_scale_effective": "wss_scale", "wss_scale_model": "wss_scale",
              "bv_alpha_rad_model": "bv_alpha_rad", "bv_beta_rad_model": "bv_beta_rad",
              "bv_gamma_rad_model": "bv_gamma_rad", **{f"{n}_effective": n for n in SLIP}}
ROWS = (("wss_scale", "wss_scale_effective", "wss_scale_model") + CONSTANTS[1:4]
        + ("bv_alpha_rad_model", "bv_beta_rad_model", "bv_gamma_rad_model") + CONSTANTS[4:] + PROCESSES + IONO
        + tuple(r for n in SLIP for r in (n, f"{n}_effective")))


@dataclass(frozen=True)
class CalibrationCheck:
    """Estimate - truth and (estimate - truth) / sigma per state, at one time."""

    t_gps_s: float
    error: dict[str, float]
    z: dict[str, float]


def truth_calibration(truth_toml: Path, truth, i: int) -> dict[str, float]:
    """The true calibration in the estimators' names and conventions at truth row ``i``."""
    tt = tomllib.loads(Path(truth_toml).read_text())
    for table, key in (("wheels", "S_eq22"), ("wheels", "b_to_v_deg"), ("glyrs", "b_to_gy_deg")):
        if key not in tt.get(table, {}):
            raise ValueError(f"{truth_toml}: no [{table}] {key} (the simulator's truth.toml has it; "
                             "is this a simulated drive?)")
    bv = np.radians(tt["wheels"]["b_to_v_deg"])
    bgy = np.radians(tt["glyrs"]["b_to_gy_deg"])
    ex = truth.extras
    c = np.sqrt(0.5)
    out = {"wss_scale": float(tt["wheels"]["S_eq22"])}
    if "S_effective" in tt["wheels"]:
        out["wss_scale_effective"] = float(tt["wheels"]["S_effective"])
    out.update({f"bv_{a}_rad": float(v) for a, v in zip(("alpha", "beta", "gamma"), bv)})
    out.update({f"bgy_{a}_rad": float(v) for a, v in zip(("alpha", "beta", "gamma"), bgy)})
    out.update({f"iono_{k}": float(v) for k, v in tt.get("gnss", {}).get("iono", {}).items()
                if f"iono_{k}" in IONO})
    out.update(_slip_truth(tt["wheels"]))
    if "gl1_bias_mps2" in ex and "yrs_bias_radps" in ex:
        b1, b2 = float(ex["gl1_bias_mps2"][i]), float(ex["gl2_bias_mps2"][i])
        out.update(yrs_bias_radps=float(ex["yrs_bias_radps"][i]), gl1_bias_mps2=(b1 + b2) * c,
                   gl2_bias_mps2=(b2 - b1) * c)
    return out


def _slip_truth(wheels: dict) -> dict[str, float]:
    """The slip-compliance rows from truth.toml's ``[wheels]``: ``slip_lat_rad_per_mps2`` etc.
    (the tyre model's closed form) and ``slip_lat_effective_rad_per_mps2`` etc. (the drive's fit
    with the estimator's regressors) as the rows ``slip_lat_rad_per_mps2_effective`` etc."""
    out = {}
    for n in SLIP:
        what, unit = n.split("_", 2)[1], n.split("_", 2)[2]     # "lat", "rad_per_mps2"
        if n in wheels:
            out[n] = float(wheels[n])
        eff = f"slip_{what}_effective_{unit}"
        if eff in wheels:
            out[f"{n}_effective"] = float(wheels[eff])
    return out


def check_at_end(sol, truth, truth_toml: Path, model_truth: dict[str, float] | None = None) -> CalibrationCheck | None:
    """The solution's last row's calibration vs truth (None: the solution has none).
    ``model_truth``: the rows of `vehnav.eval.model_fit.model_truth` for the strategy."""
    names = [n for n in NAMES if n in sol.calibration and n in sol.calibration_sigma]
    if not names:
        return None
    j = len(sol.t_gps_s) - 1
    i = int(np.argmin(np.abs(truth.t_gps_s - sol.t_gps_s[j])))
    tc = truth_calibration(truth_toml, truth, i)
    tc.update(model_truth or {})
    err, z = {}, {}
    rows = [r for r in ROWS if ALTERNATES.get(r, r) in names]
    for r in rows:
        n = ALTERNATES.get(r, r)
        if r not in tc:
            continue
        e = float(sol.calibration[n][j] - tc[r])
        s = float(sol.calibration_sigma[n][j])
        err[r] = e
        z[r] = e / s if s > 0 else float("inf")
    return CalibrationCheck(float(sol.t_gps_s[j]), err, z)
