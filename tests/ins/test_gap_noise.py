"""IMU bias instability from short GNSS test gaps (`vehnav.ins.gap_noise`): where the gaps
go, the search for the time constant, a simulated drive left alone, and one whose
accelerometer bias wanders faster than drive.toml says (the real drive 0708 is
`tests/e2e/test_real_drives_solve.py`)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.helpers.loose_sim import simulate_loose
from vehnav.config import Outage
from vehnav.ins.gap_noise import bias_tau, gap_nis_ratio, gap_windows, with_gap_noise
from vehnav.io.drive_dir import read_drive


def test_gaps_are_where_the_fixes_cover_their_lead():
    t = np.arange(0.0, 300.0, 0.25)
    t = t[(t < 200.0) | (t >= 203.0)]                             # a 3-s hole in the data
    gaps = gap_windows(t, (Outage(100.0, 140.0),), gap_s=5.0, lead_s=20.0, max_step_s=0.5)
    starts = [g.start_gps_s for g in gaps]
    assert starts[:2] == [60.0, 85.0]                             # 3 leads after the first fix, then a lead apart
    assert all(g.end_gps_s - g.start_gps_s == 5.0 for g in gaps)
    for a in starts:
        assert not 80.0 < a < 160.0 or a == 85.0                  # none in or within a lead after the outage
        assert not 200.0 < a < 223.0                              # nor within a lead after the hole
    assert 160.0 in starts and 223.0 in starts
    assert all(b - a >= 25.0 for a, b in zip(starts, starts[1:]))
    assert gap_windows(t[:200], (), 5.0, 20.0, 0.5) == []         # 50 s: no room after the alignment


def test_time_constant_search_interpolates_to_ratio_one():
    tau, seen = bias_tau(lambda s: (s / 100.0) ** 0.5, 16.0, 10.0)
    assert tau == pytest.approx(100.0) and list(seen) == [1000.0, 300.0, 100.0]
    tau, _ = bias_tau(lambda s: (s / 50.0) ** 0.7, 16.0, 10.0)
    assert tau == pytest.approx(50.0, rel=1e-9)                    # between 100 and 30
    assert bias_tau(lambda s: 0.9, 16.0, 10.0)[0] == 1000.0        # the first step is enough
    assert bias_tau(lambda s: 20.0, 16.0, 10.0)[0] is None         # no fall: left alone
    assert bias_tau(lambda s: {1000.0: 4.0}.get(s, 4.5), 16.0, 10.0)[0] == 1000.0   # falls, then not: the last fall
    assert bias_tau(lambda s: 4.0 + s / 1000.0, 16.0, 10.0)[0] == 10.0   # never at 1: the shortest
    assert bias_tau(lambda s: 4.0 + s / 1000.0, 16.0, 30.0)[0] == 30.0   # ... not below min_bias_tau_s


@pytest.fixture(scope="module")
def loose_drive(tmp_path_factory):
    return read_drive(simulate_loose(tmp_path_factory.mktemp("sim") / "loose", seed=17, duration_s=300.0),
                      with_truth=False)


def test_the_simulators_bias_model_is_left_alone(loose_drive):
    """The simulator's IMU, its bias model declared as generated: the first fix after each
    test gap is consistent (ratio far below the trigger), so nothing changes."""
    opts = loose_drive.config.estimator
    al = opts.alignment
    step = 2.0 / opts.node_rate_hz
    gaps = gap_windows(loose_drive.gnss_fix.t_gps_s, (), al.gap_test_s, al.gap_lead_s, step)
    assert len(gaps) >= al.gap_min_count
    ratio, n = gap_nis_ratio(loose_drive, opts, gaps)
    assert n == len(gaps) and ratio < 1.5
    same, report = with_gap_noise(loose_drive, opts)
    assert same is loose_drive and report is None


def _gauss_markov(rng, n, dt, sigma, tau):
    phi = np.exp(-dt / tau)
    x = np.empty((n, 3))
    x[0] = rng.normal(0.0, sigma, 3)
    w = rng.normal(0.0, sigma * np.sqrt(1.0 - phi * phi), (n, 3))
    for k in range(1, n):
        x[k] = phi * x[k - 1] + w[k]
    return x


def test_a_bias_that_wanders_faster_than_declared_is_found(loose_drive):
    """The same drive with an accelerometer bias added that wanders over drive.toml's own
    sigma x 20 within 30 s (drive.toml unchanged): the test fires and sets a time constant
    near 30 s, and the first fixes after the gaps are then consistent."""
    imu = loose_drive.imu
    spec = loose_drive.config.imu
    dt = float(np.median(np.diff(imu.t_gps_s)))
    wander = _gauss_markov(np.random.default_rng(5), imu.t_gps_s.size, dt, 20.0 * spec.acc_bias_sigma_mps2, 30.0)
    drive = dataclasses.replace(loose_drive, imu=dataclasses.replace(imu, acc_mps2=imu.acc_mps2 + wander))
    drive = dataclasses.replace(drive, config=dataclasses.replace(
        drive.config, imu=dataclasses.replace(spec, acc_bias_sigma_mps2=20.0 * spec.acc_bias_sigma_mps2)))
    opts = drive.config.estimator                                 # declared: sigma right, tau the data sheet's
    raised, report = with_gap_noise(drive, opts)
    print(report)
    assert report is not None and report["median_ratio_declared"] > opts.alignment.gap_nis_trigger
    assert 10.0 <= report["tau_s"] <= 100.0
    assert raised.config.imu.acc_bias_tau_s == pytest.approx(report["tau_s"])
