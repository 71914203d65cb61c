"""`Ephemerides.select` (vectorized over all (query, record) pairs) against the direct
per-satellite rule: healthy records of the satellite, nearest toe, within max(max_age_s,
half the fit interval); -1 if none; ties to the first record in file order."""

from importlib import resources

import numpy as np
import pytest

from vehnav.gnss import ephemeris as E

BRDC10 = resources.files("vehnav.data") / "rinex" / "brdc1820.10n"


def _select_reference(eph, sat, t, max_age_s):
    out = []
    for s, ti in zip(sat, t):
        best, best_dt = -1, np.inf
        for j in range(len(eph)):
            if eph.sat[j] != s or eph.health[j] != 0:
                continue
            half_fit_s = eph.fit_interval_h[j] * 1800.0 if eph.fit_interval_h[j] > 0 else 0.0
            dt = abs(ti - eph.toe_gps_s[j])
            if dt <= max(max_age_s, half_fit_s) and dt < best_dt:
                best, best_dt = j, dt
        out.append(best)
    return np.array(out)


@pytest.mark.parametrize("max_age_s", [E.MAX_AGE_S, 1800.0])
def test_select_matches_the_direct_rule(max_age_s):
    eph = E.load_nav(BRDC10)
    rng = np.random.default_rng(7)
    sats = np.array(eph.sats + ["G99"])                      # one satellite with no record
    t_lo, t_hi = eph.toe_gps_s.min() - 3 * 3600.0, eph.toe_gps_s.max() + 3 * 3600.0
    sat = rng.choice(sats, 400)
    t = rng.uniform(t_lo, t_hi, 400)
    t[:20] = eph.toe_gps_s[rng.integers(0, len(eph), 20)]    # exactly on a toe
    got = eph.select(sat, t, max_age_s)
    ref = _select_reference(eph, sat, t, max_age_s)
    assert (ref == -1).any() and (ref >= 0).sum() > 200     # both outcomes exercised
    np.testing.assert_array_equal(got, ref)
    # broadcasting a single satellite over many times, and the empty query
    np.testing.assert_array_equal(eph.select("G05", t[:50], max_age_s), _select_reference(eph, ["G05"] * 50, t[:50], max_age_s))
    assert eph.select(np.array([], dtype=str), np.array([]), max_age_s).size == 0
