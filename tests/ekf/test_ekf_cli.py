"""`vehnav solve --mode ekf`: CSV + GeoJSON + info + options written, the drive read without truth."""

import argparse
import json

import numpy as np

from vehnav.sim import car_drive as cd
from vehnav.cli import solve as solve_cli
from vehnav.ekf import run as ekf_run
from vehnav.io.drive_dir import write_drive
from vehnav.io.solution_csv import read_solution_csv
from vehnav.options import Options


def test_run_solve_writes_solution_and_track(tmp_path, monkeypatch, capsys):
    drive, gnss, _ = cd.make_drive(seed=5, duration_s=60.0, with_vehicle=True, outages=[(45.0, 50.0)])
    root = write_drive(drive, tmp_path / "drive")
    for name in ("rover.obs", "base.obs", "nav.nav"):   # RINEX stand-ins: load_gnss is replaced below
        (root / name).write_text("")
    seen = {}

    def fake_load_gnss(d, options=None):
        seen["truth"] = d.truth
        seen["options"] = options
        return gnss

    monkeypatch.setattr(ekf_run, "load_gnss", fake_load_gnss)
    # no_checks: the GNSS checks read the RINEX files, stand-ins here
    args = argparse.Namespace(drive=str(root), mode="ekf", strategy=3, out=None, quiet=True, options=None,
                              no_checks=True)
    assert solve_cli.run(args) == 0
    assert seen["truth"] is None                      # the estimator never sees truth
    assert seen["options"] == Options()               # the drive has no [estimator] tables: the defaults
    out = root / "solution-ekf-s3"
    sol = read_solution_csv(out / "solution.csv")
    assert sol.t_gps_s.size > 500 and np.all(np.diff(sol.t_gps_s) > 0)
    assert "wss_scale" in sol.calibration and "wss_scale" in sol.calibration_sigma
    assert sol.sigma_pos_enu_m is not None and np.all(sol.sigma_pos_enu_m > 0)
    gj = json.loads((out / "track.geojson").read_text())
    names = [f["properties"]["name"] for f in gj["features"]]
    assert "ekf strategy 3" in names and any(n.startswith("outage") for n in names)
    info = json.loads((out / "info.json").read_text())
    assert info["gnss_epochs_in_outages"] == 5 and info["estimator"] == "ekf" and info["strategy"] == 3
    assert Options.from_toml(out / "options.toml") == Options()
    assert "ekf strategy 3" in capsys.readouterr().out
    assert not list(out.glob(".*tmp*"))               # no temporary file left behind


def test_solve_with_options_from_toml_writes_them_beside_the_solution(tmp_path, monkeypatch):
    """`vehnav.solve` with an options TOML over the drive's: the run uses them (the
    solution differs from the defaults'), `Result.options` and the sidecar hold exactly them."""
    import vehnav

    drive, gnss, _ = cd.make_drive(seed=7, duration_s=40.0, with_vehicle=True)
    root = write_drive(drive, tmp_path / "drive")
    for name in ("rover.obs", "base.obs", "nav.nav"):
        (root / name).write_text("")
    seen = []
    monkeypatch.setattr(ekf_run, "load_gnss", lambda d, options=None: seen.append(d.truth) or gnss)
    f = tmp_path / "my-options.toml"
    f.write_text("[estimator.vehicle]\nnhc_sigma_mps = 0.5\n[estimator.filter]\ncov_steps = 2\n")
    res = vehnav.solve(str(root), "ekf", 2, options=f, checks=False)       # RINEX stand-ins: no GNSS checks
    import dataclasses

    with_truth = dataclasses.replace(vehnav.read_drive(root), truth=object())   # a drive carrying a truth
    ref = vehnav.solve(with_truth, "ekf", 2, checks=False)
    assert seen == [None, None]                                   # never passed to the estimator
    assert res.options.vehicle.nhc_sigma_mps == 0.5 and res.options.filter.cov_steps == 2
    assert ref.options == Options()
    assert not np.allclose(res.solution.sigma_pos_enu_m, ref.solution.sigma_pos_enu_m)   # they were used
    out = res.write(tmp_path / "out")
    side = Options.from_toml(out.parent / "options.toml")
    assert side == res.options
    assert side.to_dict(only_changed=True) == {"filter": {"cov_steps": 2}, "vehicle": {"nhc_sigma_mps": 0.5}}
    from vehnav.eval.evaluate import sidecar

    assert sidecar(out) == ("ekf", 2, res.options)
