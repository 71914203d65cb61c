"""Study: is the closed form of the slip compliances (`vehnav.sim.slip_truth`) what the
simulator's tyre model does? Regress its true rear side slip and rear slip ratio on the
true ``f^v`` of the IMU, over the linear tyre range of the paper drive (the truth does not
depend on the seed: the seed draws only sensor errors).

    .venv/bin/python studies/slip_truth_check.py

Prints (1) the closed form; (2) the fit with exactly the estimator's regressors (truth.toml's
``_effective`` keys) for three linear ranges; (3) the steady-state lateral slope (turns with
``|d f_x / dt| < 0.05 m/s^3``); (4) the slip ratio over the rear tyres' force per unit mass
in bins of ``f_y``, with the kink at zero tyre force (``f_y = -(1 + g k_theta) R / m``,
``R`` rolling resistance + drag), against the closed form's slope; (5) the fit of (2)
with the regressors' kink moved off ``f_y = 0``.

Found (2026-12-21, docs/slip-truth.md): closed form k_lat -4.442e-3 rad per m/s^2,
k_drive 1.1224e-2, k_brake 3.929e-3 per m/s^2. The estimator's regressors on the paper
drive: 1.016 / 1.012 / 1.358 of it (rear tyre use <= 0.3, truth.toml's), 1.007 / 1.092 /
1.500 (<= 0.15), 1.022 / 0.988 / 1.282 (<= 0.5). Steady turns: 1.004 (the tyre's low-speed
regularization ``sqrt(1 + (1 m/s / u)^2)``). Binned: traction 0.998 / 1.016 below 0.6 m/s^2,
0.93-0.94 at 0.6-1.5 (load transfer, pitch transients), braking 0.97-1.01 beyond 0.6 m/s^2
(0.77 in -0.6..-0.3, where the dynamic terms of f^v smear samples across the kink). The
closed form is the tyre's slope; k_brake's fit is not, because the kink sits at -0.15 to
-0.23 m/s^2 of f_y, not at 0. With the regressors' kink moved to the true road load the
fit's k_brake is 0.836 of the closed form, to a constant 0.15 m/s^2 0.943 (k_drive 0.985,
0.994): a what-if for the estimator's model, on the truth only.
"""

from __future__ import annotations

import numpy as np

from vehnav.sim import slip_truth as st
from vehnav.sim.library import paper_scenario
from vehnav.sim.scenario import build


def steady_lateral_ratio(s: dict, t: np.ndarray, cf: st.SlipCompliances) -> tuple[float, int]:
    """``tan(beta_r) = k f_x + c3 f_x^3`` on steady cornering samples (dry road, > 5 m/s):
    ``k`` / the closed form and the sample count."""
    f, v = s["f_v_mps2"], s["v_fwd_mps"]
    dfx = np.gradient(f[:, 0], t)
    sel = (v > 5.0) & (np.abs(dfx) < 0.05) & (np.abs(f[:, 0]) > 0.3) & (s["mu"] > 0.8)
    x = f[sel, 0]
    k = np.linalg.lstsq(np.column_stack([x, x**3]), s["tan_beta_rear"][sel], rcond=None)[0][0]
    return float(k / cf.lat_rad_per_mps2), int(sel.sum())


def binned_longitudinal(s: dict, p, cf: st.SlipCompliances):
    """Rows ``(lo, hi, n, ratio)``: mean kappa / mean x / the closed form's slope, with
    ``x = f_y + (1 + g k_theta) R / m`` (zero at zero tyre force), dry road, > 3 m/s."""
    g = st.G_MPS2
    f, v, kap = s["f_v_mps2"], s["v_fwd_mps"], s["kappa_rear"]
    resist = p.drag_coeff_kgpm * v**2 + p.rolling_resistance * p.mass_kg * g * np.tanh(v / 0.1)
    x = f[:, 1] + (1.0 + g * p.pitch_gain_rad_per_mps2) * resist / p.mass_kg
    ok = (v > 3.0) & (s["mu"] > 0.8)
    rows = []
    for lo, hi in ((-1.5, -1.0), (-1.0, -0.6), (-0.6, -0.3), (0.1, 0.3), (0.3, 0.6), (0.6, 1.0), (1.0, 1.5)):
        q = ok & (x >= lo) & (x < hi)
        if q.sum():
            slope = cf.drive_per_mps2 if lo >= 0 else cf.brake_per_mps2
            rows.append((lo, hi, int(q.sum()), float(kap[q].mean() / x[q].mean() / slope)))
    return rows


def kink_shift_fit(s: dict, p, cf: st.SlipCompliances):
    """``(label, k_drive, k_brake)`` / the closed form, fitted as `drive_fit` but with the
    regressors' kink moved from ``f_y = 0`` to ``-r``: the true road load, or a constant."""
    g = st.G_MPS2
    f, v = s["f_v_mps2"], s["v_fwd_mps"]
    sel = (v >= 3.0) & (st.rear_tyre_use(p, f, s["mu"]) <= 0.3) & (s["demand_use"] <= 0.9)
    road = (p.drag_coeff_kgpm * v**2 + p.rolling_resistance * p.mass_kg * g) / p.mass_kg * (1 + g * p.pitch_gain_rad_per_mps2)
    out = []
    for label, r in (("0", 0.0 * road), ("the true road load", road), ("0.15 m/s^2", np.full_like(v, 0.15))):
        x, w = f[sel, 1] + r[sel], v[sel]
        A = np.column_stack([np.ones_like(x), np.maximum(x, 0.0), np.minimum(x, 0.0)])
        c = np.linalg.lstsq(A * w[:, None], s["kappa_rear"][sel] * w, rcond=None)[0]
        out.append((label, float(c[1] / cf.drive_per_mps2), float(c[2] / cf.brake_per_mps2)))
    return out


def main():
    b = build(paper_scenario())
    p = b.params
    cf = st.closed_form(p)
    print(f"closed form: k_lat {cf.lat_rad_per_mps2:.4e} rad per m/s^2, k_drive {cf.drive_per_mps2:.4e}, "
          f"k_brake {cf.brake_per_mps2:.4e} per m/s^2")
    t = np.arange(1, int(round(b.dyn.t_s[-1] * 20.0)) + 1) / 20.0          # the wheel epochs
    s = st.truth_samples(b, t)
    print("fit with the estimator's regressors, / closed form (k_lat, k_drive, k_brake):")
    for use in (0.15, 0.3, 0.5):
        k = st.drive_fit(p, **s, rng=st.LinearRange(max_rear_use=use))
        print(f"  rear tyre use <= {use:.2f}: {k.lat_rad_per_mps2 / cf.lat_rad_per_mps2:.3f} "
              f"{k.drive_per_mps2 / cf.drive_per_mps2:.3f} {k.brake_per_mps2 / cf.brake_per_mps2:.3f}")
    r, n = steady_lateral_ratio(s, t, cf)
    print(f"steady cornering: k_lat / closed form {r:.3f} ({n} samples)")
    print("slip ratio per tyre force / closed form, by bin of x = f_y + (1 + g k_theta) R / m [m/s^2]:")
    for lo, hi, n, ratio in binned_longitudinal(s, p, cf):
        print(f"  [{lo:+.1f}, {hi:+.1f}): {n:6d} samples  {ratio:.3f}")
    print("the estimator's regressors with the kink moved to f_y = -r, / closed form (k_drive, k_brake):")
    for label, kd, kb in kink_shift_fit(s, p, cf):
        print(f"  r = {label}: {kd:.3f} {kb:.3f}")


if __name__ == "__main__":
    main()
