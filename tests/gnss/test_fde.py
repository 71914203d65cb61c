"""FDE of DD code blunders (`vehnav.gnss.fde`) in the drive estimators' GNSS preparation:
nothing excluded on clean drives, a blunder on a target satellite excluded at exactly its
epochs, one on the reference satellite drops the epoch."""

import shutil

import numpy as np
import pytest

from tests.faults import catalogue as C
from vehnav.gnss import fde
from vehnav.gnss.frontend import load_gnss
from vehnav.io.drive_dir import read_drive


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    from tests.faults.harness import clean_drive

    return clean_drive(tmp_path_factory.mktemp("fde") / "d", seed=18)


@pytest.mark.parametrize("seed", [11, 12])
def test_nothing_excluded_on_clean_drives(tmp_path, seed):
    from tests.faults.harness import clean_drive

    g = load_gnss(read_drive(clean_drive(tmp_path / "d", seed=seed), with_truth=False))
    assert not [k for k in g.report if "FDE" in k]


def _blunder(root, t_rel, pick):
    """+100 m on the code of one satellite at 3 epochs; ``pick(ep_sats) -> sat``."""
    g0 = load_gnss(read_drive(root, with_truth=False))
    t0 = C.t0_of(root)
    ep = min(g0.epochs, key=lambda e: abs(e.t_gps_s - (t0 + t_rel)))
    sat = pick(ep)

    def f(t, sats, g, l1, l2):
        k = int(np.searchsorted(t, ep.t_gps_s - 1e-6))
        j = list(sats).index(sat)
        for q in ("c1_m", "p1_m", "p2_m"):
            g[q][k:k + 3, j] += 100.0
    C._edit_obs(root / "rover.obs", f)
    return ep.t_gps_s, sat, len(g0.epochs)


def test_a_target_blunder_is_excluded_at_its_epochs(clean, tmp_path):
    root = shutil.copytree(clean, tmp_path / "d")
    t_b, sat, n = _blunder(root, 50.0, lambda ep: str(ep.sats[1]))
    g = load_gnss(read_drive(root, with_truth=False))
    assert g.report["code blunders excluded (FDE)"] == 3 and g.report["epochs dropped (FDE)"] == 0
    hit = [ep.t_gps_s for ep in g.epochs if ep.excluded.get(sat, "").startswith("code blunder (FDE")]
    assert hit == [t_b, t_b + 1.0, t_b + 2.0] and len(g.epochs) == n


def test_a_reference_blunder_drops_the_epoch(clean, tmp_path):
    root = shutil.copytree(clean, tmp_path / "d")
    t_b, sat, n = _blunder(root, 50.0, lambda ep: str(ep.ref_sat))
    g = load_gnss(read_drive(root, with_truth=False))
    assert g.report["epochs dropped (FDE)"] == 3 and len(g.epochs) == n - 3
    assert not [ep for ep in g.epochs if t_b - 0.5 < ep.t_gps_s < t_b + 2.5]


def test_without_satellite_keeps_every_array_consistent(clean):
    g = load_gnss(read_drive(clean, with_truth=False))
    ep = g.epochs[40]
    e2 = fde.without_satellite(ep, 2, "test")
    m = ep.D.shape[0]
    assert e2.D.shape == (m - 1, m) and e2.all_sats.size == m and str(ep.all_sats[2]) not in e2.all_sats
    for f in ep.dd_code_m:
        assert np.array_equal(e2.dd_code_m[f], np.delete(ep.dd_code_m[f], 1))
        assert np.array_equal(e2.cov_code_m2[f], np.delete(np.delete(ep.cov_code_m2[f], 1, 0), 1, 1))
    assert e2.excluded[str(ep.all_sats[2])] == "test"
