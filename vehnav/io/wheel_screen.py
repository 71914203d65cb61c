"""Wheel-speed samples the WSS update must not see: spikes, and a rear wheel that disagrees.

`vehnav.api.solve` calls `screen_wheels` before the estimator; the estimators' WSS updates
(the filter's, the graph's) then read the screened stream, unchanged where nothing is found
(the same `Drive` object is returned). Each repair is logged as a warning with its count.

1. **Spikes**: a sample more than `SPIKE_MPS` (3 m/s) from the median of its own
   `SPIKE_WINDOW` (5) neighbouring samples (itself included) is replaced by that median: at
   20 Hz, 3 m/s between neighbours is 60 m/s^2, beyond a road wheel's acceleration (a wheel
   locking or spinning up changes by less per sample).
2. **A rear wheel that disagrees** (the paper's WSS model uses the rear wheels): per sample,
   a rear wheel more than ``max(DISAGREE_MPS, DISAGREE_REL x speed)`` (1 m/s, 25 %) from
   the front wheel on its side while the other rear wheel agrees with its own front
   wheel is left out: its value is replaced by the other rear wheel's plus the front
   axle's left-right difference (``rl = rr + (fl - fr)``), the same turn geometry, so the
   rear-axle mean becomes that of the good rear wheel. Needs all four columns; a wheel dead
   for the whole drive is also reported by `vehnav.io.gnss_plausibility`.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

log = logging.getLogger(__name__)

SPIKE_MPS = 3.0
SPIKE_WINDOW = 5
DISAGREE_MPS = 1.0
DISAGREE_REL = 0.25
_NAMES = ("fl_mps", "fr_mps", "rl_mps", "rr_mps")


def despike(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(speeds with spikes replaced by their running median, mask of the replaced samples);
    ``v`` (n, k) columns treated one by one."""
    h = SPIKE_WINDOW // 2
    if v.shape[0] < SPIKE_WINDOW:
        return v, np.zeros(v.shape, dtype=bool)
    pad = np.pad(v, ((h, h), (0, 0)), mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(pad, SPIKE_WINDOW, axis=0)     # (n, k, w)
    med = np.median(win, axis=-1)
    spike = np.abs(v - med) > SPIKE_MPS
    return np.where(spike, med, v), spike


def rear_disagreement(v: np.ndarray) -> np.ndarray:
    """(n, 2) mask: rear-left / rear-right samples that disagree with their side's front
    wheel while the other rear wheel agrees with its own (module docstring)."""
    fl, fr, rl, rr = v.T
    tol_l = np.maximum(DISAGREE_MPS, DISAGREE_REL * np.abs(fl))
    tol_r = np.maximum(DISAGREE_MPS, DISAGREE_REL * np.abs(fr))
    bad_l = np.abs(rl - fl) > tol_l
    bad_r = np.abs(rr - fr) > tol_r
    return np.stack([bad_l & ~bad_r, bad_r & ~bad_l], axis=1)


def screen_wheels(drive):
    """``drive`` with its wheel speeds screened (module docstring), or ``drive`` itself when
    nothing was found or it has no four-wheel stream."""
    w = drive.wheels
    if w is None or w.speed_mps.ndim != 2 or w.speed_mps.shape[1] != 4:
        return drive
    v, spike = despike(np.asarray(w.speed_mps, float))
    bad = rear_disagreement(v)
    if not spike.any() and not bad.any():
        return drive
    where = f"{drive.root}/{drive.config.files.wheels}" if drive.root is not None else "wheels.csv"
    for j in np.flatnonzero(spike.any(axis=0)):
        k = np.flatnonzero(spike[:, j])
        log.warning("%s: %d %s sample(s) more than %g m/s from their %d-sample median replaced by it (first at "
                    "line %d, t_gps_s %r: %.3f m/s)", where, k.size, _NAMES[j], SPIKE_MPS, SPIKE_WINDOW,
                    int(k[0]) + 2, float(w.t_gps_s[k[0]]), float(w.speed_mps[k[0], j]))
    v = v.copy()
    fl, fr = v[:, 0].copy(), v[:, 1].copy()
    for side, (j, other) in enumerate(((2, 3), (3, 2))):
        k = np.flatnonzero(bad[:, side])
        if k.size == 0:
            continue
        v[k, j] = v[k, other] + (fl[k] - fr[k] if j == 2 else fr[k] - fl[k])
        log.warning("%s: %s left out of the WSS update in %d of %d samples (%.0f %%): more than %g m/s or %.0f %% "
                    "from %s while %s agrees with %s; replaced by %s plus the front axle's left-right difference",
                    where, _NAMES[j], k.size, v.shape[0], 100.0 * k.size / v.shape[0], DISAGREE_MPS,
                    100 * DISAGREE_REL, _NAMES[j - 2], _NAMES[other], _NAMES[other - 2], _NAMES[other])
    return dataclasses.replace(drive, wheels=dataclasses.replace(w, speed_mps=v))
