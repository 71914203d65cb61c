"""Both real drives end to end from the repository alone (no ../shared): cuts kept in
tests/io/importers/data (drive 0708's first 100 s, the RAV4 segment's first 30 s; their
licences beside them) through ``vehnav import`` -> ``vehnav solve`` (ekf, incremental,
batch; the constraint strategy each drive's sensors allow) -> ``vehnav evaluate`` (drive
0708 against its own RTK fixes, the RAV4 against comma.ai's pose on the fixes' clock).

Measured (2026-12-22): drive 0708 cut, nhc, horizontal RMS with GNSS 1.2 / 1.6 / 1.0 cm
(ekf / incremental / batch; against the fixes the estimator was fed); RAV4 cut,
nhc+wheels, 0.35 / 0.34 / 0.34 m against the reference (0.42 / 0.43 / 0.41 m before the
importer's boot-clock offset, `[imu]` / `[wheels] time_offset_s` = -0.096 s on this cut)."""

from __future__ import annotations

import json

import pytest

from tests.io.importers.conftest import DATA
from vehnav.cli import main

CUTS = {"0708": ("gnss-imu", DATA / "gnss-imu-100s", "nhc", 0.05),
        "rav4": ("comma2k19", DATA / "comma2k19-30s", "nhc+wheels", 1.0)}


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    root = tmp_path_factory.mktemp("cuts")
    for name, (fmt, src, _, _) in CUTS.items():
        assert main(["import", fmt, str(src), str(root / name)]) == 0
    return root


@pytest.mark.parametrize("mode", ["ekf", "incremental", "batch"])
@pytest.mark.parametrize("name", list(CUTS))
def test_import_solve_evaluate(imported, tmp_path, capsys, name, mode):
    _, _, strategy, tol_m = CUTS[name]
    drive = imported / name
    out = tmp_path / "sol"
    assert main(["solve", str(drive), "--mode", mode, "--strategy", strategy, "-q", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(drive), str(out / "solution.csv"), "--no-plot"]) == 0
    text = capsys.readouterr().out
    rep = json.loads((out / "evaluation.json").read_text())["solution"]
    assert rep["reference"] == ("gnss_fix" if name == "0708" else "truth")
    if name == "rav4":
        assert "[truth] time_offset_s = -0.11" in text      # the reference on the fixes' clock
    print(f"{name} {mode} {strategy}: horizontal RMS with GNSS {100 * rep['rms_horizontal_with_gnss_m']:.2f} cm")
    assert rep["rms_horizontal_with_gnss_m"] < tol_m
