import json

import numpy as np

from vehnav import frames
from vehnav.io.solution_csv import read_solution_csv, write_geojson_track, write_solution_csv
from vehnav.solution import Solution


def _solution(n=20, seed=0):
    rng = np.random.default_rng(seed)
    llh0 = np.array([np.radians(51.08), np.radians(-114.13), 1100.0])
    r = frames.enu_to_ecef(np.cumsum(rng.normal(size=(n, 3)), axis=0), llh0)
    rpa = np.column_stack([rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, n), rng.uniform(0, 6.2, n)])
    llh = frames.ecef_to_llh(r)
    q = frames.quat_from_dcm(frames.R_e_b_from_rpa(llh[:, 0], llh[:, 1], *rpa.T))
    return Solution(961977600.0 + np.arange(n), r, rng.normal(size=(n, 3)), q,
                    np.full((n, 3), 0.01), np.full((n, 3), 0.02), np.full((n, 3), 1e-3),
                    {"wss_scale": 1.015 + 0 * r[:, 0], "bv_gamma_rad": np.full(n, 0.03)},
                    {"wss_scale": np.full(n, 1e-3), "bv_gamma_rad": np.full(n, 1e-3)},
                    {"fix": np.full(n, 2.0)}), rpa


def test_solution_csv_columns_and_round_trip(tmp_path):
    sol, rpa = _solution()
    p = write_solution_csv(sol, tmp_path / "s.csv")
    header = p.read_text().split("\n")[0].split(",")
    assert header[:10] == ["t_gps_s", "x_m", "y_m", "z_m", "lat_deg", "lon_deg", "h_m", "ve_mps", "vn_mps", "vu_mps"]
    assert "azimuth_deg" in header and "bv_gamma_deg" in header and "sigma_bv_gamma_deg" in header and "fix" in header
    back = read_solution_csv(p)
    assert np.array_equal(back.r_e, sol.r_e)
    np.testing.assert_allclose(back.v_e, sol.v_e, atol=1e-12)
    np.testing.assert_allclose(back.rpa(), rpa, atol=1e-9)
    np.testing.assert_allclose(back.calibration["bv_gamma_rad"], 0.03, rtol=1e-14)
    np.testing.assert_allclose(back.calibration_sigma["wss_scale"], 1e-3)
    assert np.array_equal(back.status["fix"], sol.status["fix"])
    np.testing.assert_allclose(back.sigma_rpa_rad, 1e-3, rtol=1e-14)


def test_geojson_linestring_is_lon_lat_h(tmp_path):
    sol, _ = _solution()
    p = write_geojson_track(tmp_path / "t.geojson", {"batch": sol.r_e})
    doc = json.loads(p.read_text())
    (feat,) = doc["features"]
    assert feat["geometry"]["type"] == "LineString"
    lon, lat, h = feat["geometry"]["coordinates"][0]
    llh = frames.ecef_to_llh(sol.r_e[0])
    assert abs(lat - np.degrees(llh[0])) < 1e-8 and abs(lon - np.degrees(llh[1])) < 1e-8 and abs(h - llh[2]) < 1e-8
    assert feat["properties"]["n_points"] == 20
