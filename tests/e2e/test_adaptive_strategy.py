"""Strategy 5 ("adaptive") on the first 330 s of a simulated paper drive (seed 21, outside
every tuning set): the 40-s outage 1 holds the launch with a 20-deg rear slide on mu = 0.3.

What must hold: the violation test rejects the lateral constraint during the slide (and
almost never with GNSS), S5 ends the outage far closer than GPS/INS alone and than the
paper's case I (S2), its sigma there is not overconfident, the slip compliances come out
with the sign and size of the simulated car's tyres, and the incremental solver makes the
same decisions as the filter."""

import numpy as np
import pytest

from vehnav.api import solve
from vehnav.eval.metrics import outage_results, position_errors
from vehnav.io.drive_dir import read_truth


@pytest.fixture(scope="module")
def drive_dir(tmp_path_factory):
    from vehnav.sim.simulate import simulate_paper

    root = tmp_path_factory.mktemp("adaptive") / "paper330"
    simulate_paper(root, seed=21, duration_s=330.0)
    return root


@pytest.fixture(scope="module")
def runs(drive_dir):
    return {(m, s): solve(drive_dir, m, s)
            for m, s in (("ekf", 1), ("ekf", 2), ("ekf", 5), ("incremental", 5), ("batch", 5))}


def _outage1(res, drive_dir):
    truth = read_truth(drive_dir / "truth.csv")
    err = position_errors(res.solution, truth)
    from vehnav.io.drive_dir import read_drive

    o = read_drive(drive_dir, with_truth=False).config.outages[0]
    return outage_results(err, [o])[0]


def test_slide_rejected_and_outage_error_small(runs, drive_dir):
    r5, r2, r1 = runs["ekf", 5], runs["ekf", 2], runs["ekf", 1]
    rej = r5.info["vehicle_rejections"]
    out1 = rej["outages"][0]
    e5, e2, e1 = (_outage1(r, drive_dir) for r in (r5, r2, r1))
    print(f"\nend of outage 1: S1 {e1.end_error_m:.2f} S2 {e2.end_error_m:.2f} S5 {e5.end_error_m:.2f} m; "
          f"S5 (e/sigma)^2 {e5.end_norm_sq:.2f}; rejections {rej}")
    assert out1["rejected"]["lateral"] >= 2                  # the slide
    assert rej["rejected"]["lateral"] - out1["rejected"]["lateral"] <= 3   # ordinary driving: (almost) never
    assert e5.end_error_m < 0.5 * e1.end_error_m
    assert e5.end_error_m < e2.end_error_m
    assert e5.end_norm_sq < 4.0                              # not overconfident when GNSS is gone


def test_slip_compliances_estimated_with_sign_and_size(runs):
    cal = runs["ekf", 5].solution.calibration
    sig = runs["ekf", 5].solution.calibration_sigma
    k_lat, k_drive = cal["slip_lat_rad_per_mps2"][-1], cal["slip_drive_per_mps2"][-1]
    # the simulated rear-drive sedan (vehnav.sim.dynamics): rear slip m l_f / (L C_r) = 0.0049 rad
    # per m/s^2, outward (negative in v); driven-wheel slip ~ 1 / (20 g l_f / L) = 0.012 per m/s^2
    assert -0.008 < k_lat < -0.002 and sig["slip_lat_rad_per_mps2"][-1] < 0.002
    assert 0.004 < k_drive < 0.02


def test_incremental_makes_the_filters_decisions(runs, drive_dir):
    ri, re = runs["incremental", 5], runs["ekf", 5]
    a, b = ri.info["vehicle_rejections"], re.info["vehicle_rejections"]
    assert abs(a["outages"][0]["rejected"]["lateral"] - b["outages"][0]["rejected"]["lateral"]) <= 1
    ei, ee = _outage1(ri, drive_dir), _outage1(re, drive_dir)
    assert abs(ei.end_error_m - ee.end_error_m) < 0.25 * max(ee.end_error_m, 0.4)


def test_incremental_calibration_is_the_filters(runs):
    """The b-v angles at the drive's end: the incremental solver's equal to the filter's
    within a quarter of the filter's sigma, with the same sigma within 20 %. The roll and
    the heading trade off through the side slip (``k_lat g``), so the heading's sigma
    carries the roll's; iSAM2 fixes the drive-wide keys' linearization point at the first
    marginalization (k_lat 0, roll 0 there), and without `anchored_linearization` the
    solver's heading sigma was half the filter's and its angles 0.9-1.5 sigma away."""
    ci, ce = runs["incremental", 5].solution, runs["ekf", 5].solution
    for a in ("alpha", "beta", "gamma"):
        n = f"bv_{a}_rad"
        x_i, x_e = ci.calibration[n][-1], ce.calibration[n][-1]
        s_i, s_e = ci.calibration_sigma[n][-1], ce.calibration_sigma[n][-1]
        print(f"\n{n}: incremental {x_i:+.5f} +- {s_i:.5f}, filter {x_e:+.5f} +- {s_e:.5f}")
        assert abs(x_i - x_e) < 0.25 * s_e
        assert abs(s_i / s_e - 1.0) < 0.2


def test_batch_rejects_the_slide_and_bridges_the_outage(runs, drive_dir):
    """The batch smoother's robust-then-gated pass: the slide's lateral rows out, the outage
    bridged to decimetres (GNSS on both sides), the compliances estimated as the filter's."""
    rb = runs["batch", 5]
    rej = rb.info["vehicle_rejections"]
    assert rej["outages"][0]["rejected"]["lateral"] >= 2
    assert rej["rejected"]["lateral"] - rej["outages"][0]["rejected"]["lateral"] <= 3
    e = _outage1(rb, drive_dir)
    assert e.max_error_m < 0.3
    k_lat = rb.solution.calibration["slip_lat_rad_per_mps2"][-1]
    assert -0.008 < k_lat < -0.002


def test_batch_wss_scale_is_the_tyres(runs, drive_dir):
    """The batch's WSS scale against the tyre's ``S_eq22`` within 3 sigma, and equal to the
    filter's within half a sigma (one drive-wide constant, the same model and data): the
    rows' ``f^v`` is rotated by the estimated b-v angles (when it was the GNSS/INS
    solution's prior angles, a 0.8-deg pitch mounting put 0.14 m/s^2 of gravity into
    ``f_y^v``, which the WSS scale took as drive slip: 1.5e-3, about 4 sigma, below the
    filter's)."""
    import tomllib

    with open(drive_dir / "truth.toml", "rb") as fh:
        s_true = tomllib.load(fh)["wheels"]["S_eq22"]
    for mode in ("batch", "ekf"):
        sol = runs[mode, 5].solution
        s, sig = sol.calibration["wss_scale"][-1], sol.calibration_sigma["wss_scale"][-1]
        print(f"\n{mode} S {s:.6f} +- {sig:.6f}, tyre {s_true:.6f}: z {(s - s_true) / sig:+.2f}")
        assert abs(s - s_true) < 3.0 * sig
    s_b, s_f = (runs[m, 5].solution.calibration["wss_scale"][-1] for m in ("batch", "ekf"))
    assert abs(s_b - s_f) < 0.5 * runs["batch", 5].solution.calibration_sigma["wss_scale"][-1]
