"""Calibration vs truth (vehnav.eval.calibration): names, units and sign conventions."""

from types import SimpleNamespace

import numpy as np
import pytest

from vehnav.eval.calibration import check_at_end, truth_calibration

TRUTH_TOML = """
[wheels]
S_eq22 = 0.985
S_effective = 0.9825
b_to_v_deg = [0.8, -1.2, 2.5]
[glyrs]
b_to_gy_deg = [-1.5, 1.0, -3.0]
"""


@pytest.fixture()
def truth(tmp_path):
    path = tmp_path / "truth.toml"
    path.write_text(TRUTH_TOML)
    t = np.arange(5.0)
    extras = {"gl1_bias_mps2": np.full(5, 0.03), "gl2_bias_mps2": np.full(5, -0.01),
              "yrs_bias_radps": np.full(5, 0.004)}
    return path, SimpleNamespace(t_gps_s=t, extras=extras)


def test_truth_in_the_estimators_conventions(truth):
    path, tr = truth
    tc = truth_calibration(path, tr, 4)
    assert tc["wss_scale"] == 0.985
    assert tc["wss_scale_effective"] == 0.9825                     # tyre slip included
    assert tc["bv_gamma_rad"] == pytest.approx(np.radians(2.5))
    assert tc["bgy_alpha_rad"] == pytest.approx(np.radians(-1.5))
    assert tc["yrs_bias_radps"] == pytest.approx(0.004)             # the drive's right-handed yaw rate
    c = np.sqrt(0.5)
    assert tc["gl1_bias_mps2"] == pytest.approx((0.03 - 0.01) * c)   # G sensors at +-45 deg
    assert tc["gl2_bias_mps2"] == pytest.approx((-0.01 - 0.03) * c)


def test_error_over_sigma_at_the_last_row(truth):
    path, tr = truth
    tc = truth_calibration(path, tr, 4)
    sig = {n: 0.5 * abs(v) + 1e-3 for n, v in tc.items()}
    cal = {n: np.array([0.0, tc[n] + 2.0 * sig[n]]) for n in tc}       # row 0 wrong, the last row 2 sigma off
    sol = SimpleNamespace(t_gps_s=np.array([0.0, 4.0]), calibration=cal,
                          calibration_sigma={n: np.array([1.0, sig[n]]) for n in tc})
    del cal["wss_scale_effective"]                                    # one estimate, two truths
    c = check_at_end(sol, tr, path)
    assert set(c.z) == set(tc)
    assert all(z == pytest.approx(2.0) for n, z in c.z.items() if n != "wss_scale_effective")
    s = sig["wss_scale"]
    assert c.z["wss_scale_effective"] == pytest.approx((0.985 + 2.0 * s - 0.9825) / s)
    assert check_at_end(SimpleNamespace(t_gps_s=np.array([0.0]), calibration={}, calibration_sigma={}), tr, path) is None


def test_truth_without_the_simulator_tables_is_an_error_naming_the_file(tmp_path, truth):
    _, tr = truth
    path = tmp_path / "truth.toml"
    path.write_text("[wheels]\nS_eq22 = 0.985\n")
    with pytest.raises(ValueError, match=r"truth.toml: no \[wheels\] b_to_v_deg"):
        truth_calibration(path, tr, 0)


def test_slip_compliance_rows_for_a_strategy5_solution(tmp_path, truth):
    """truth.toml's closed-form slip compliances and the drive's fit (``_effective``) are
    rows named as the solution's columns (`vehnav.solution.SLIP_COLUMNS`), both compared
    with the one estimate; a solution without them (strategies 1-4) has no slip rows."""
    from vehnav.solution import SLIP_COLUMNS

    _, tr = truth
    path = tmp_path / "truth5.toml"
    path.write_text(TRUTH_TOML.replace("[glyrs]", "slip_lat_rad_per_mps2 = -0.0044\nslip_drive_per_mps2 = 0.0112\n"
                                       "slip_brake_per_mps2 = 0.0039\nslip_lat_effective_rad_per_mps2 = -0.0045\n"
                                       "slip_drive_effective_per_mps2 = 0.0114\nslip_brake_effective_per_mps2 = 0.0053\n"
                                       "[glyrs]"))
    est = {"slip_lat_rad_per_mps2": -0.0047, "slip_drive_per_mps2": 0.0111, "slip_brake_per_mps2": 0.0060}
    sig = {"slip_lat_rad_per_mps2": 3e-4, "slip_drive_per_mps2": 5e-4, "slip_brake_per_mps2": 4e-4}
    sol = SimpleNamespace(t_gps_s=np.array([0.0, 4.0]),
                          calibration={n: np.array([0.0, est[n]]) for n in SLIP_COLUMNS},
                          calibration_sigma={n: np.array([1.0, sig[n]]) for n in SLIP_COLUMNS})
    c = check_at_end(sol, tr, path)
    assert list(c.z) == ["slip_lat_rad_per_mps2", "slip_lat_rad_per_mps2_effective", "slip_drive_per_mps2",
                         "slip_drive_per_mps2_effective", "slip_brake_per_mps2", "slip_brake_per_mps2_effective"]
    assert c.z["slip_lat_rad_per_mps2"] == pytest.approx((-0.0047 + 0.0044) / 3e-4)
    assert c.z["slip_brake_per_mps2"] == pytest.approx((0.0060 - 0.0039) / 4e-4)
    assert c.z["slip_brake_per_mps2_effective"] == pytest.approx((0.0060 - 0.0053) / 4e-4)
    assert c.error["slip_drive_per_mps2_effective"] == pytest.approx(0.0111 - 0.0114)
    # a truth.toml from before the slip keys: no slip rows, the others unchanged
    old = check_at_end(sol, tr, truth[0])
    assert old is not None and old.z == {}
