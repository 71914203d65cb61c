"""Wheel speeds logged late, end to end on a simulated drive (loose GNSS, the paper's field
test cut to 400 s, its 40-s outage at +288 s): the lag fit of the comma2k19 importer
(`vehnav.io.importers.speed_lag`) sees a 0.1-s delay against the simulated fixes, and
``[wheels] time_offset_s`` (added to wheels.csv's stamps by `read_drive`) undoes it for the
filter's nhc+wheels, whose outage drift the late wheels spoil.

Measured (2026-12-22, seed 6; seeds 12 and 33 looked at while writing it): the fit gives
-0.005 s for the wheels on time (the simulated wheels' own offset against the fixes, not
modelled by the fit: tyre slip and the 20-Hz interval averages) and +0.095 +- 0.005 s for them 0.1 s late, a move of 0.100 s;
the filter ends the outage at 0.063 m with the wheels on time, 0.553 m with them 0.1 s late,
0.097 m with the measured offset in drive.toml (seed 12: 0.19 / 0.27 / 0.17 m, seed 33:
0.06 / 0.49 / 0.04 m, with the fixture's seed changed). ``pytest -s -n 0 tests/e2e/test_wheel_lag.py``
prints them.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import vehnav
from tests.helpers.loose_sim import simulate_loose
from vehnav.eval.metrics import position_errors
from vehnav.io.drive_dir import read_drive, read_truth, write_drive
from vehnav.io.importers.speed_lag import fit_speed_lag

DELAY_S = 0.1


def _lag(drive):
    w, fx = drive.wheels, drive.gnss_fix
    return fit_speed_lag(w.t_gps_s, w.speed_mps.mean(axis=1), fx.t_gps_s, fx.r_e)


def _outage_end_m(drive, truth):
    res = vehnav.solve(drive, "ekf", "nhc+wheels")
    e = position_errors(res.solution, truth)
    (o,) = drive.config.outages
    inside = (e.t_gps_s >= o.start_gps_s) & (e.t_gps_s < o.end_gps_s)
    return float(e.horizontal_m[inside][-1])


@pytest.fixture(scope="module")
def drives(tmp_path_factory):
    root = simulate_loose(tmp_path_factory.mktemp("sim") / "lag", seed=6, duration_s=400.0)
    on_time = read_drive(root, with_truth=False)
    late = dataclasses.replace(on_time, wheels=dataclasses.replace(on_time.wheels,
                                                                    t_gps_s=on_time.wheels.t_gps_s + DELAY_S))
    return on_time, late, read_truth(root / "truth.csv"), tmp_path_factory.mktemp("late")


def test_lag_fit_sees_the_delay(drives):
    on_time, late, _, _ = drives
    f0, f1 = _lag(on_time), _lag(late)
    assert f0.lag_s is not None and f1.lag_s is not None
    print(f"lag fit: wheels on time {f0.lag_s:+.4f} s, {DELAY_S} s late {f1.lag_s:+.4f} +- {f1.sigma_s:.4f} s")
    assert f1.lag_s - f0.lag_s == pytest.approx(DELAY_S, abs=0.005)
    assert f1.sigma_s < 0.01 and f1.n_pairs > 200


def test_wheels_time_offset_undoes_the_delay_for_the_filter(drives):
    """The late wheels written as logged, with ``[wheels] time_offset_s = -lag`` (as the
    importer writes it): read back, the filter's outage end is within 5 cm of the on-time
    wheels' and at least 5 cm better than the late wheels' without the key."""
    on_time, late, truth, tmp = drives
    lag = _lag(late).lag_s
    cfg = dataclasses.replace(late.config, wheels=dataclasses.replace(late.config.wheels, time_offset_s=-lag))
    root = write_drive(dataclasses.replace(late, config=cfg,
                                           wheels=dataclasses.replace(late.wheels, t_gps_s=late.wheels.t_gps_s - lag)),
                       tmp / "d")
    fixed = read_drive(root, with_truth=False)
    np.testing.assert_allclose(np.loadtxt(root / "wheels.csv", delimiter=",", skiprows=1)[:, 0],
                               late.wheels.t_gps_s, rtol=0, atol=1e-5)          # the file: as logged
    e_on, e_late, e_fixed = (_outage_end_m(d, truth) for d in (on_time, late, fixed))
    print(f"outage end: wheels on time {e_on:.3f} m, {DELAY_S} s late {e_late:.3f} m, "
          f"late with [wheels] time_offset_s = {-lag:.4f} {e_fixed:.3f} m")
    assert e_fixed <= e_on + 0.05
    assert e_late >= e_fixed + 0.05
