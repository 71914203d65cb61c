"""A drive with IMU gaps as parts solved one after the other (`vehnav.api.solve`).

The estimators integrate a continuous IMU stream; across a gap of more than
`vehnav.io.plausibility.MAX_IMU_GAP_INTERVALS` sample intervals nothing measures the motion
(interpolating a 2-s gap in a turn put the filter 5 m off at the next outage end, against
0.77 m clean). So the drive is split at each gap into parts that are drives of their own
(every stream cut to the part's time span; the RINEX files are shared, the estimators take
the epochs inside their IMU span), each part is solved from its own alignment, and the
solutions are joined: no row inside a gap, a status column ``part`` (1, 2, ...).
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from vehnav.drive import Drive
from vehnav.io.plausibility import MAX_IMU_GAP_INTERVALS
from vehnav.solution import Solution

log = logging.getLogger(__name__)

MIN_PART_S = 20.0     # a part shorter than this is not solved: too short to align (in motion: GNSS velocity) and fix


def imu_gaps(drive: Drive) -> list[tuple[float, float]]:
    """``(last stamp before, first stamp after)`` of each gap in the IMU stream."""
    t = drive.imu.t_gps_s
    if t.size < 3:
        return []
    d = np.diff(t)
    bad = np.flatnonzero(d > MAX_IMU_GAP_INTERVALS * float(np.median(d)))
    return [(float(t[k]), float(t[k + 1])) for k in bad]


def _cut(stream, t0: float, t1: float):
    if stream is None:
        return None
    m = (stream.t_gps_s >= t0) & (stream.t_gps_s <= t1)
    kw = {}
    for f in dataclasses.fields(stream):
        v = getattr(stream, f.name)
        if isinstance(v, np.ndarray) and v.shape[:1] == stream.t_gps_s.shape:
            kw[f.name] = v[m]
        elif isinstance(v, dict):
            kw[f.name] = {k: (x[m] if isinstance(x, np.ndarray) and x.shape[:1] == stream.t_gps_s.shape else x)
                          for k, x in v.items()}
        else:
            kw[f.name] = v
    return type(stream)(**kw)


def split(drive: Drive, gaps) -> list[Drive]:
    """The parts between the gaps, each a `Drive` with every stream cut to its span."""
    t = drive.imu.t_gps_s
    edges = [float(t[0])] + [x for g in gaps for x in g] + [float(t[-1])]
    parts = []
    for t0, t1 in zip(edges[0::2], edges[1::2]):
        parts.append(dataclasses.replace(drive, **{n: _cut(getattr(drive, n), t0, t1)
                                                    for n in ("imu", "wheels", "glyrs", "gnss_fix", "truth")}))
    return parts


def join(solutions: list[Solution]) -> Solution:
    """The parts' solutions one after the other (same estimator and strategy), with a
    ``part`` status column (1, 2, ...)."""
    def cat(get):
        vals = [get(s) for s in solutions]
        return None if any(v is None for v in vals) else np.concatenate(vals)

    def cat_dict(name):
        # a column one part lacks (a state it did not estimate) is NaN there, never dropped
        keys = sorted(set().union(*(getattr(s, name) for s in solutions)))
        missing = {k: [i + 1 for i, s in enumerate(solutions) if k not in getattr(s, name)] for k in keys}
        for k, parts in missing.items():
            if parts:
                log.warning("solution: %s column %s is missing from part(s) %s: NaN there", name, k,
                            ", ".join(map(str, parts)))
        return {k: np.concatenate([getattr(s, name)[k] if k in getattr(s, name) else np.full(s.t_gps_s.size, np.nan)
                                   for s in solutions]) for k in keys}

    status = cat_dict("status")
    status["part"] = np.concatenate([np.full(s.t_gps_s.size, float(i + 1)) for i, s in enumerate(solutions)])
    return Solution(cat(lambda s: s.t_gps_s), cat(lambda s: s.r_e), cat(lambda s: s.v_e), cat(lambda s: s.q_e_b),
                    cat(lambda s: s.sigma_pos_enu_m), cat(lambda s: s.sigma_vel_enu_mps),
                    cat(lambda s: s.sigma_rpa_rad), cat_dict("calibration"), cat_dict("calibration_sigma"), status,
                    label=solutions[0].label)
