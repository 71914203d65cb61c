"""IMU noise from the loose GNSS innovations (`vehnav.ins.innovation_noise`): the search for
the factor, and a simulated loose drive left alone (the real drive 0708, where it raises
the noise, is `tests/e2e/test_real_drives_solve.py`)."""

from __future__ import annotations

import pytest

from tests.helpers.loose_sim import simulate_loose
from vehnav.ins.innovation_noise import nis_ratio, noise_scale, with_innovation_noise
from vehnav.io.drive_dir import read_drive


def test_scale_search_interpolates_to_nis_one():
    k, seen = noise_scale(lambda f: 4.0 / f, 10.0)                  # NIS ~ 1/k: 4
    assert k == pytest.approx(4.0) and list(seen) == [1.0, 2.0, 4.0]
    k, _ = noise_scale(lambda f: 1.46 * f ** -0.45, 10.0)
    assert k == pytest.approx(1.46 ** (1 / 0.45), rel=1e-9)
    assert noise_scale(lambda f: 0.8, 10.0)[0] == 1.0                # consistent already
    assert noise_scale(lambda f: 2.0 + 0.01 * f, 10.0)[0] == 1.0     # no fall with the noise: left alone
    assert noise_scale(lambda f: 100.0 / f, 10.0)[0] == 10.0         # clipped


@pytest.fixture(scope="module")
def loose_drive(tmp_path_factory):
    return read_drive(simulate_loose(tmp_path_factory.mktemp("sim") / "loose", seed=13, duration_s=150.0),
                      with_truth=False)


def test_the_simulators_noise_is_left_alone(loose_drive):
    """The simulator's drive, its IMU noise declared as generated: no change, no report
    (the NIS ratio is far below the trigger: the declared fix errors are time-correlated)."""
    opts = loose_drive.config.estimator
    assert nis_ratio(loose_drive, opts) < 0.5
    same, report = with_innovation_noise(loose_drive, opts)
    assert same is loose_drive and report is None
