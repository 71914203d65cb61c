"""The IMU's bias instability as short GNSS gaps show it.

A MEMS data sheet's bias random walk (drive 0708's: time constants of 50-160 days at the
initial-uncertainty sigma) describes the bias over hours in a lab; on a car the bias moves
with temperature and vibration within a minute. With GNSS every fix hides that (the filter
follows the bias it cannot see), so the 4-Hz innovations of `vehnav.ins.innovation_noise`
do not show it; an outage does: the error grows far beyond the reported sigma within
seconds (drive 0708 with the data sheet's model: (e/sigma)^2 of 14-56 four seconds into the
outages). The test here makes its own short outages where the drive has GNSS and looks at
the first fix after each.

`with_gap_noise` (loose GNSS only; after `innovation_noise`):

1. gaps of ``AlignmentOptions.gap_test_s`` (5 s) where the drive has fixes, each after at
   least ``gap_lead_s`` (20 s) of fixes with no outage or gap (`gap_windows`); the
   drive's own ``[[outage]]`` windows stay dropped, and the fix that ends one of them is not
   used (a benchmark's outage is never part of the test);
2. the loose filter (strategy 1) on the drive with these gaps; the NIS/dof of the first
   position fix after each gap (`gap_nis`): their median over a consistent filter's (0.789,
   chi-square with 3 dof) is the detection ratio, their mean the fit statistic, both 1 when
   consistent;
3. with at least ``gap_min_count`` (8) gaps and a detection ratio above ``gap_nis_trigger``
   (2.5: the 99.9th percentile of that median over 8 consistent samples is 2.6, over 10 it
   is 2.4; the median, so that one blunder does not trigger it), both biases' Gauss-Markov
   time constants are shortened to a common ``tau_b`` (the data sheet's sigma kept: the bias
   wanders over its own range within ``tau_b``) for ``tau_b`` = 1000, 300, 100, 30, 10 s
   until the fit statistic (``gap_fit_statistic``: the mean by default) is at most 1,
   ``log`` of it interpolated linearly in ``log tau_b`` between the last two; never below
   ``min_bias_tau_s``; logged. The mean, because the sigma is to hold in mean square: a
   bias that wanders faster in part of a drive shows in a few gaps only, which the median
   ignores (the measurements: docs/options.md). ``"median"`` fits the typical gap instead.

Nothing here sees a reference or a benchmark's outage data, and there is no fitted number:
the gap length and lead are chosen from the filter's settling after a gap (a few seconds
at 4 Hz), the trigger from the chi-square. Cost: one filter run, and 2-5 more when
triggered (drive 0708: 5).
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

from vehnav.config import Outage
from vehnav.ins.innovation_noise import CHI2_3_MEDIAN_PER_DOF

log = logging.getLogger(__name__)

TAU_STEPS_S = (1000.0, 300.0, 100.0, 30.0, 10.0)


def gap_windows(t_fix_s: np.ndarray, outages, gap_s: float, lead_s: float, max_step_s: float) -> list[Outage]:
    """Test gaps ``[a, a + gap_s)`` over fixes stamped ``t_fix_s`` (sorted), on a 1-s grid of
    ``a``: each where the fixes outside ``outages`` cover the ``lead_s`` before it (no two
    more than ``max_step_s`` apart, none of the span uncovered longer) and one follows
    within ``max_step_s`` of its end; the first at least ``3 lead_s`` after the first fix
    (the filter's alignment), each next one a whole lead after the last."""
    t = np.asarray(t_fix_s, float)
    free = np.ones(t.size, bool)
    for o in outages:
        free &= ~((t >= o.start_gps_s) & (t < o.end_gps_s))
    t = t[free]
    if t.size < 2:
        return []

    def window(lo, hi):                     # the fixes in [lo, hi), by bisection (long drives)
        return t[np.searchsorted(t, lo):np.searchsorted(t, hi)]

    def covered(lo, hi):
        s = window(lo, hi)
        return s.size > 1 and s[0] - lo <= max_step_s and hi - s[-1] <= max_step_s and np.diff(s).max() <= max_step_s

    gaps = []
    a = np.ceil(t[0] + 3.0 * lead_s)
    while a + gap_s < t[-1]:
        if window(a + gap_s, a + gap_s + max_step_s).size and covered(a - lead_s, a):
            gaps.append(Outage(float(a), float(a + gap_s), f"gap test at +{a - t[0]:.0f} s"))
            a += gap_s + lead_s
        else:
            a += 1.0
    return gaps


def gap_nis(drive, options, gaps) -> np.ndarray:
    """The NIS/dof of the first position fix after each of ``gaps`` that has one right after
    it, the loose filter (strategy 1) run with the gaps as outages besides the drive's own."""
    from vehnav.ekf.run import run_ekf

    cfg = drive.config
    with_gaps = dataclasses.replace(drive, config=dataclasses.replace(cfg, outages=tuple(cfg.outages) + tuple(gaps)))
    sink: list = []
    run_ekf(with_gaps, 1, options=options, nis_sink=sink)
    if not sink:
        return np.empty(0)
    t, nis = np.asarray(sink, float).T
    end = np.array([g.end_gps_s for g in gaps])
    k = np.searchsorted(t, end)
    ok = k < t.size
    ok[ok] = t[k[ok]] - end[ok] < end[ok] - np.array([g.start_gps_s for g in gaps])[ok]   # a fix right after it
    return nis[k[ok]]


def gap_nis_ratio(drive, options, gaps) -> tuple[float, int]:
    """``(ratio, n)``: the median of `gap_nis` (n of them) over a consistent filter's."""
    nis = gap_nis(drive, options, gaps)
    return _fit_statistic(nis, "median"), int(nis.size)


def _fit_statistic(nis: np.ndarray, how: str) -> float:
    """1 when consistent: the mean NIS/dof, or the median's ratio (`gap_nis_ratio`)."""
    if not nis.size:
        return float("nan")
    return float(np.mean(nis)) if how == "mean" else float(np.median(nis)) / CHI2_3_MEDIAN_PER_DOF


def _with_bias_tau(drive, tau_s: float):
    spec = drive.config.imu
    return drive.with_imu_spec(gyro_bias_tau_s=min(spec.gyro_bias_tau_s, tau_s),
                               acc_bias_tau_s=min(spec.acc_bias_tau_s, tau_s))


def bias_tau(ratio_at, first_ratio: float, min_tau_s: float) -> tuple[float | None, dict]:
    """The common bias time constant with ratio 1: ``ratio_at(tau)`` at `TAU_STEPS_S` (those
    at or above ``min_tau_s``) until it is at most 1, then ``log ratio`` interpolated
    linearly in ``log tau`` between the last two steps (the first step itself when it
    already reaches 1; ``first_ratio`` is the data sheet's model's). A step where the
    ratio does not fall ends the search at the step before it (a median over ~10 gaps
    scatters; the shorter time constants are not what lowers it); the smallest step when
    1 is never reached. Returns ``(tau or None, {tau: ratio})``; None when the first step
    does not fall."""
    seen: dict = {}
    prev_tau, prev = None, first_ratio
    for tau in (s for s in TAU_STEPS_S if s >= min_tau_s):
        r = ratio_at(tau)
        seen[tau] = r
        if not r < prev:
            return prev_tau, seen
        if r <= 1.0:
            if prev_tau is None:
                return tau, seen
            a, b = math.log(prev), math.log(r)
            x = math.log(prev_tau) + (math.log(tau) - math.log(prev_tau)) * a / (a - b)
            return float(max(math.exp(x), min_tau_s)), seen
        prev_tau, prev = tau, r
    return (prev_tau, seen) if prev_tau is not None else (None, seen)


def with_gap_noise(drive, options):
    """``(drive, report)``: the drive with its [imu] bias time constants shortened as the
    module docstring says (unchanged, report None, when not loose GNSS or not triggered;
    a report with ``"tau_s": None`` and a warning when too few gaps fit or the ratio does not
    fall)."""
    from vehnav.gnss.loose import coupling

    al = options.alignment
    if (not al.imu_bias_from_gaps or drive.imu is None or drive.config.imu is None
            or drive.gnss_fix is None or coupling(drive, options) != "loose"):
        return drive, None
    # a hole in the fixes: longer than two node intervals or two fix intervals (one missing fix is not one)
    step_s = max(2.0 / options.node_rate_hz, 2.0 * float(np.median(np.diff(drive.gnss_fix.t_gps_s))))
    gaps = gap_windows(drive.gnss_fix.t_gps_s, drive.config.outages, al.gap_test_s, al.gap_lead_s, step_s)
    if len(gaps) < al.gap_min_count:
        log.info("IMU bias instability not tested: %d GNSS gap tests fit (%d needed)", len(gaps), al.gap_min_count)
        return drive, None
    nis0 = gap_nis(drive, options, gaps)
    n, r0 = int(nis0.size), _fit_statistic(nis0, "median")        # the detection ratio
    if not r0 > al.gap_nis_trigger:
        return drive, None
    how = al.gap_fit_statistic
    f0 = _fit_statistic(nis0, how)
    tau, seen = bias_tau(lambda s: _fit_statistic(gap_nis(_with_bias_tau(drive, s), options, gaps), how), f0,
                         al.min_bias_tau_s)
    report = {"gaps": n, "median_ratio_declared": r0, "fit_statistic": how,
              "fit": {"declared": f0, **{f"{k:g}": v for k, v in seen.items()}}, "tau_s": tau}
    steps = ", ".join(f"{v:.2f} at {k:g} s" for k, v in seen.items())
    what = "mean NIS/dof" if how == "mean" else "median NIS ratio"
    if tau is None:
        log.warning("GNSS gap tests (%d gaps of %.0f s): median NIS ratio %.2f with drive.toml's IMU bias model; %s "
                    "%.2f, not lowered by shorter bias time constants (%s): left as declared", n, al.gap_test_s, r0,
                    what, f0, steps)
        return drive, report
    spec = drive.config.imu
    log.warning("GNSS gap tests (%d gaps of %.0f s; median NIS ratio %.2f with drive.toml's bias model; %s %.2f, %s) "
                "call for IMU bias time constants of %.0f s: gyro_bias_tau_s %.3g -> %.3g, acc_bias_tau_s %.3g -> "
                "%.3g (the bias sigmas as declared)", n, al.gap_test_s, r0, what, f0, steps, tau,
                spec.gyro_bias_tau_s, min(spec.gyro_bias_tau_s, tau), spec.acc_bias_tau_s,
                min(spec.acc_bias_tau_s, tau))
    return _with_bias_tau(drive, tau), report
