"""Wheel-speed screening before the WSS update (`vehnav.io.wheel_screen`)."""

import logging

import numpy as np

from vehnav.io import wheel_screen as W


def _wheels(n=400, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.05
    v = np.clip(12.0 * np.sin(0.02 * t), 0, None)
    turn = 0.3 * np.sin(0.1 * t)                             # left-right difference in turns
    cols = [v + turn + 0.6, v - turn + 0.6, v + turn, v - turn]        # fronts faster (steering radius)
    return t, np.stack(cols, axis=1) + rng.normal(0, 0.05, (n, 4))


def test_a_spike_is_replaced_by_its_neighbours_median():
    _, v = _wheels()
    bad = v.copy()
    bad[200, 2] = 40.0
    out, spike = W.despike(bad)
    assert spike.sum() == 1 and spike[200, 2]
    assert abs(out[200, 2] - v[200, 2]) < 0.2
    assert np.array_equal(np.delete(out.ravel(), 200 * 4 + 2), np.delete(bad.ravel(), 200 * 4 + 2))


def test_clean_wheels_are_untouched():
    _, v = _wheels()
    out, spike = W.despike(v)
    assert not spike.any() and np.array_equal(out, v)
    assert not W.rear_disagreement(v).any()


def test_a_dead_rear_wheel_is_replaced_from_the_other_rear_and_the_front_difference():
    _, v = _wheels()
    bad = v.copy()
    bad[:, 2] = 0.0
    mask = W.rear_disagreement(bad)
    moving = v[:, 0] > 4.0 / 0.75            # beyond the 1 m/s / 25 % tolerance
    assert mask[moving, 0].all() and not mask[:, 1].any()


def test_screen_wheels_returns_the_same_drive_when_clean_and_logs_counts(caplog):
    from types import SimpleNamespace

    from vehnav.drive import WheelStream

    t, v = _wheels()
    cfg = SimpleNamespace(files=SimpleNamespace(wheels="wheels.csv"))
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class D:
        wheels: object
        config: object
        root: object = None
    d = D(WheelStream(t + 1.0, v), cfg)
    assert W.screen_wheels(d) is d
    bad = v.copy()
    bad[:, 3] = 0.0
    with caplog.at_level(logging.WARNING, logger="vehnav.io.wheel_screen"):
        d2 = W.screen_wheels(D(WheelStream(t + 1.0, bad), cfg))
    moving = W.rear_disagreement(bad)[:, 1]
    fixed = d2.wheels.speed_mps[moving, 3]
    # the rear-right reconstructed from three wheels' noise (each 0.05 m/s): sigma 0.1 m/s, 5 sigma
    assert np.max(np.abs(fixed - v[moving, 3])) < 5 * 0.1
    assert f"rr_mps left out of the WSS update in {int(moving.sum())} of" in caplog.text
