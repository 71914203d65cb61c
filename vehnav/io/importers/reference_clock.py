"""The clock of a publisher's reference track against the GNSS fixes of the same drive.

A reference pose that comes with a recording (comma2k19's ``global_pose``) is stamped by
the publisher's own clock mapping, and the fixes by the receiver's time tags. When the
two clocks differ by ``delta``, every fix sits ``v delta`` along the track from the
reference at the same stamp: an estimator that follows the fixes (its solution is on the
fixes' clock) is then judged against a reference that is off by ``v delta`` -- 2 m at
17 m/s for ``delta`` = 0.12 s -- whatever it does. `fit_clock_offset` measures ``delta``
so that the importer can put the reference on the fixes' clock (``[truth] time_offset_s``,
`vehnav.config.TruthSpec`). It uses the reference and the fixes only; no estimator reads
either the reference or this number.

The fit is the least-squares ``delta`` of ``fix(t) = ref(t + delta)`` over the horizontal
components, Gauss-Newton on the reference's velocity (re-interpolated at ``t + delta``
each step). A constant along-track offset between the two points (an antenna-to-camera
lever arm along the car, a receiver bias) is indistinguishable from a clock offset on a
drive at steady speed and is absorbed in ``delta`` (0.4 m at 17 m/s: 24 ms): the aim is
the alignment that makes the two tracks agree, not the clock alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vehnav import frames

MOVING_MPS = 3.0       # the fit needs motion: fixes where the reference moves faster than this
MIN_MOVING_FIXES = 10  # ... at least this many of them
MAX_ITER = 20
STEP_TOL_S = 1e-5


@dataclass(frozen=True)
class ClockFit:
    """``delta_s``: fixes(t) = reference(t + delta_s) (None: not measured, ``why`` says why);
    horizontal RMS of fix minus reference [m] at delta 0 and at ``delta_s``; fixes used."""

    delta_s: float | None
    rms_before_m: float
    rms_after_m: float
    n_fixes: int
    why: str = ""


def _horizontal_differences(t_fix, r_fix_e, t_ref, r_ref_e, v_ref_e, delta):
    """(fix - reference, reference velocity), both horizontal ENU (n, 2), at the fixes whose
    ``t + delta`` is inside the reference's span."""
    t = t_fix + delta
    inside = (t >= t_ref[0]) & (t <= t_ref[-1])
    r = np.column_stack([np.interp(t[inside], t_ref, r_ref_e[:, j]) for j in range(3)])
    v = np.column_stack([np.interp(t[inside], t_ref, v_ref_e[:, j]) for j in range(3)])
    llh = frames.ecef_to_llh(r)
    R_e_n = frames.R_e_n(llh[:, 0], llh[:, 1])
    d_n = np.einsum("nji,nj->ni", R_e_n, r_fix_e[inside] - r)
    v_n = np.einsum("nji,nj->ni", R_e_n, v)
    return d_n[:, :2], v_n[:, :2]


def _rms(d) -> float:
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) if d.size else float("nan")


def fit_clock_offset(t_fix, r_fix_e, t_ref, r_ref_e, v_ref_e) -> ClockFit:
    """The clock offset ``delta`` of the fixes against the reference (module docstring).

    ``t_fix`` (n,) and ``r_fix_e`` (n, 3): fix stamps [s] and ECEF positions [m];
    ``t_ref``, ``r_ref_e``, ``v_ref_e``: the reference's stamps (increasing), ECEF positions
    and velocities. Not measured (``delta_s`` None) when fewer than `MIN_MOVING_FIXES`
    fixes fall where the reference moves faster than `MOVING_MPS`.
    """
    t_fix, r_fix_e = np.asarray(t_fix, float), np.asarray(r_fix_e, float)
    d0, v0 = _horizontal_differences(t_fix, r_fix_e, t_ref, r_ref_e, v_ref_e, 0.0)
    rms0 = _rms(d0)
    moving = np.hypot(v0[:, 0], v0[:, 1]) > MOVING_MPS
    if moving.sum() < MIN_MOVING_FIXES:
        return ClockFit(None, rms0, rms0, int(d0.shape[0]),
                        f"{int(moving.sum())} fixes where the reference moves faster than {MOVING_MPS:g} m/s "
                        f"(at least {MIN_MOVING_FIXES} needed)")
    delta = 0.0
    for _ in range(MAX_ITER):
        d, v = _horizontal_differences(t_fix, r_fix_e, t_ref, r_ref_e, v_ref_e, delta)
        step = float(np.sum(d * v) / np.sum(v * v))      # d(fix - ref(t + delta))/d delta = -v
        delta += step
        if abs(step) < STEP_TOL_S:
            break
    d, _ = _horizontal_differences(t_fix, r_fix_e, t_ref, r_ref_e, v_ref_e, delta)
    return ClockFit(delta, rms0, _rms(d), int(d.shape[0]))
