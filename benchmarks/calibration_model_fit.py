"""Diagnostic (issue 6): the WSS calibration each case's model *can* recover on a simulated
drive, next to the simulator's physical truth.

The paper's WSS model (eqs (12)-(14), (22), (24)) has no drive-wheel slip: the simulated
rear-drive car's rear wheels read ``(1 + e)(1 + kappa)`` times their longitudinal speed.
A constant ``S`` and ``M_BV`` then cannot match the truth; what an estimator converges to
is the constant calibration that best fits the model to the drive. This script computes
that fit from the noise-free truth (``truth.csv``: speed, the rear side slip ``beta_r``,
``kappa_rear``; ``truth.toml``: ``e``, ``b_to_v_deg``), one least-squares problem per case,
the rows of the case's WSS factor at 1 Hz above 0.5 m/s, each with its sigma:

* case I (strategy 2): the longitudinal row ``S v_WSS - (R v)_y`` (sigma ``sigma_wss /
  sqrt 2``) and the lateral non-holonomic row ``0 - (R v)_x`` (``NHC_SIGMA_MPS``), over
  ``(S, b-v heading)``;
* case II (strategy 3): the longitudinal row only: the lateral row compares the GL/YRS
  velocity rotated by the estimated ``R_v_b`` with the INS velocity rotated by the same
  matrix, which does not depend on the heading (`vehnav.ekf.updates`,
  ``CASE2_HOLD_BV_HEADING``), over ``(S, heading)`` -- the heading through the rear axle's
  lateral velocity ``v tan(beta_r)``, which correlates with the drive slip ``kappa``;
* the fit with the heading held at the truth (the ``S_effective`` of ``truth.toml``);
* the same two cases with a drive-slip term the paper does not have, ``S v_WSS / (1 +
  kappa_model)`` with ``kappa_model = k f`` or ``k+ max(f, 0) + k f`` (traction and braking
  slopes: the car drives its rear wheels and brakes them 35 %), ``f`` the forward specific
  force in v from the IMU (the 1-s mean of the samples, the truth's b-v mounting): what a
  slip-slope state would buy. The IMU does not sense the resistive forces (rolling
  resistance, drag) that the tyres carry at constant speed, so their share of the slip
  stays in ``S`` with any such term: ``S_eq22`` (the radius alone) is not recoverable from
  the wheel speeds and the IMU, only an effective scale.

``v`` is the rear-axle velocity in the true v frame ``(v tan beta_r, v, 0)`` (rigid body:
the longitudinal speed is the same at every point); ``R`` the b-v heading error as the
estimators rotate (`vehnav.models.misalignment.dcm` about the truth). The vertical row and
the b-v roll/pitch are left out (no vertical velocity in v: they fit to the truth).

    python benchmarks/calibration_model_fit.py DRIVE_DIR [DRIVE_DIR ...]
    python benchmarks/calibration_model_fit.py --bench BENCH_DIR     # a `vehnav bench --out` directory

``--bench``: the fit for the bench's first drive (the paper drive's motion is the same for
every seed; the noise differs) and, per mode and strategy 2 / 3, the end-of-drive estimates
of its ``results.json`` as ``(estimate - fit) / sigma`` per seed (the sigmas the bench
reports), next to ``(estimate - truth) / sigma``.

Prints and writes ``benchmarks/results/calibration_model_fit.json``. Not a test: the
numbers explain the calibration rows of `vehnav bench` that miss the physical truth.
"""

from __future__ import annotations

import argparse
import json
import tomllib
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from vehnav.ekf.updates import NHC_SIGMA_MPS
from vehnav.models import misalignment as MIS


def _forward_specific_force(imu, R_v_b, t_q, window_s: float = 1.0):
    """Mean forward (v-frame y) specific force [m/s^2] of the IMU samples in ``(t - window_s,
    t]`` at each ``t_q``."""
    f_y = imu.acc_mps2 @ R_v_b[1]
    c = np.concatenate([[0.0], np.cumsum(f_y)])
    hi = np.searchsorted(imu.t_gps_s, t_q, side="right")
    lo = np.searchsorted(imu.t_gps_s, t_q - window_s, side="right")
    return (c[hi] - c[lo]) / np.maximum(hi - lo, 1)


def _truth(root: Path, step_s: float = 1.0, imu=None):
    import pandas as pd

    cols = ["t_gps_s", "speed_mps", "side_slip_cg_rad", "side_slip_rear_rad", "kappa_rear"]
    t = pd.read_csv(root / "truth.csv", usecols=cols)
    dt = float(np.median(np.diff(t.t_gps_s.values[:100])))
    t = t.iloc[::max(int(round(step_s / dt)), 1)]
    tt = tomllib.loads((root / "truth.toml").read_text())
    v = t.speed_mps.values * np.cos(t.side_slip_cg_rad.values)       # longitudinal, any point
    lat = v * np.tan(t.side_slip_rear_rad.values)                      # at the rear axle
    w = (1.0 + tt["wheels"]["radius_scale_error"]) * v * (1.0 + t.kappa_rear.values)
    ang = np.radians(tt["wheels"]["b_to_v_deg"])
    f = (np.zeros_like(v) if imu is None
         else _forward_specific_force(imu, MIS.dcm(ang), t.t_gps_s.values, step_s))
    m = v > 0.5
    return v[m], lat[m], w[m], ang, tt, f[m]


def fit(root: Path) -> dict:
    from vehnav.io.drive_dir import read_drive

    drive = read_drive(root, with_truth=False)
    cfg = drive.config
    v, lat, w, ang, tt, f = _truth(root, imu=drive.imu)
    sig_wss = cfg.wheels.sigma_mps / np.sqrt(2.0)
    V = np.stack([lat, v, np.zeros_like(v)], -1)
    R0 = MIS.dcm(ang)

    def pred(dh):
        R = MIS.dcm(ang + np.array([0.0, 0.0, dh])) @ R0.T           # estimated v <- true v
        return V @ R.T

    def res_case(p, case, slip=None):
        S, dh = p[:2]
        P = pred(dh)
        kappa = 0.0 if slip is None else slip @ p[2:]
        r = [(S * w / (1.0 + kappa) - P[:, 1]) / sig_wss]
        if case == 1:
            r.append(-P[:, 0] / NHC_SIGMA_MPS)
        return np.concatenate(r)

    out = {"S_eq22": tt["wheels"]["S_eq22"], "S_effective_truth_toml": tt["wheels"].get("S_effective"),
           "b_to_v_heading_deg": float(np.degrees(ang[2])),
           "mean_kappa_rear": float(np.mean(w / ((1 + tt["wheels"]["radius_scale_error"]) * v)) - 1.0),
           "corr_kappa_tan_beta_r": float(np.corrcoef(w / v, lat / v)[0, 1])}
    S_fixed = float(v @ w / (w @ w))
    out["heading_held"] = {"S": S_fixed}
    for case in (1, 2):
        sol = least_squares(res_case, x0=[S_fixed, 0.0], args=(case,), xtol=1e-14, ftol=1e-14)
        out[f"case{case}"] = {"S": float(sol.x[0]), "heading_minus_truth_deg": float(np.degrees(sol.x[1]))}
    # what a slip-slope term would buy (module docstring)
    kappa = w / ((1.0 + tt["wheels"]["radius_scale_error"]) * v) - 1.0
    slips = {"k f": f[:, None], "k+ f+ + k f": np.stack([np.maximum(f, 0.0), f], -1)}
    out["slip_term"] = {}
    for name, X in slips.items():
        A = np.concatenate([np.ones((v.size, 1)), X], 1)
        coef, *_ = np.linalg.lstsq(A, kappa, rcond=None)
        r = kappa - A @ coef
        row = {"kappa_r2": float(1.0 - r.var() / kappa.var()), "kappa_fit_offset": float(coef[0]),
               "kappa_fit_slopes_s2pm": coef[1:].tolist()}
        for case in (1, 2):
            sol = least_squares(res_case, x0=[S_fixed, 0.0] + [0.0] * X.shape[1], args=(case, X),
                                xtol=1e-14, ftol=1e-14)
            row[f"case{case}"] = {"S": float(sol.x[0]), "heading_minus_truth_deg": float(np.degrees(sol.x[1])),
                                  "slopes_s2pm": sol.x[2:].tolist()}
        out["slip_term"][name] = row
    return out


def against_bench(bench_dir: Path, r: dict) -> dict:
    """``(estimate - fit) / sigma`` per seed for strategies 2 (case I) and 3 (case II)."""
    res = json.loads((bench_dir / "results.json").read_text())
    out = {}
    for mode, by_s in res["modes"].items():
        for s, case in (("2", "case1"), ("3", "case2")):
            cal = (by_s.get(s) or {}).get("calibration")
            if not cal or "wss_scale" not in cal:
                continue
            row = {}
            for name, truth, fitted in (("wss_scale", r["S_eq22"], r[case]["S"]),
                                        ("bv_gamma_rad", np.radians(r["b_to_v_heading_deg"]),
                                         np.radians(r["b_to_v_heading_deg"] + r[case]["heading_minus_truth_deg"]))):
                err = np.asarray(cal[name]["error_per_seed"], float)
                z = np.asarray(cal[name]["z_per_seed"], float)
                with np.errstate(divide="ignore", invalid="ignore"):
                    sig = err / z
                    z_fit = (truth + err - fitted) / sig
                row[name] = {"z_truth": z.tolist(), "z_fit": z_fit.tolist(),
                             "within_3_sigma_truth": int(np.sum(np.abs(z) <= 3)),
                             "within_3_sigma_fit": int(np.sum(np.abs(z_fit) <= 3)), "n": int(z.size)}
            out[f"{mode} S{s}"] = row
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("drives", nargs="*")
    ap.add_argument("--bench", help="a `vehnav bench --out` directory (drive-seed*/ and results.json)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "calibration_model_fit.json"))
    a = ap.parse_args(argv)
    drives = list(a.drives)
    if a.bench:
        drives = drives or [str(sorted(Path(a.bench).glob("drive-seed*"))[0])]
    if not drives:
        ap.error("give drive directories or --bench")
    results = {}
    for d in drives:
        r = fit(Path(d))
        results[str(d)] = r
        print(f"{d}: S_eq22 {r['S_eq22']:.6f}; mean rear drive slip {100 * r['mean_kappa_rear']:.3f} %, "
              f"corr(kappa, tan beta_r) {r['corr_kappa_tan_beta_r']:+.2f}\n"
              f"  heading held at the truth: S {r['heading_held']['S']:.6f}\n"
              f"  case I  (S2): S {r['case1']['S']:.6f}, b-v heading {r['case1']['heading_minus_truth_deg']:+.3f} deg from the truth\n"
              f"  case II (S3): S {r['case2']['S']:.6f}, b-v heading {r['case2']['heading_minus_truth_deg']:+.3f} deg from the truth",
              flush=True)
        for name, row in r["slip_term"].items():
            print(f"  with a slip term kappa = {name} (IMU forward specific force f; R^2 of kappa "
                  f"{row['kappa_r2']:.2f}, offset {100 * row['kappa_fit_offset']:.3f} %):\n"
                  + "\n".join(f"    case {c}: S {row[f'case{i}']['S']:.6f} ({1e6 * (row[f'case{i}']['S'] - r['S_eq22']):+.0f} "
                               f"ppm from S_eq22), b-v heading {row[f'case{i}']['heading_minus_truth_deg']:+.3f} deg from the truth"
                               for i, c in ((1, "I "), (2, "II"))), flush=True)
    if a.bench:
        cmp = against_bench(Path(a.bench), results[drives[0]])
        results["bench"] = {"dir": str(a.bench), "z": cmp}
        for key, row in cmp.items():
            print(f"{key:15s} " + "; ".join(
                f"{n}: truth z mean {np.nanmean(v['z_truth']):+.1f} [{v['within_3_sigma_truth']}/{v['n']}], "
                f"fit z mean {np.nanmean(v['z_fit']):+.1f} [{v['within_3_sigma_fit']}/{v['n']}]" for n, v in row.items()))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(results, indent=1))
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
