"""Cycle-slip detection for one receiver; every slip starts a new ambiguity arc.

Tests, applied per satellite along time (causal: only past epochs are used, so the same
code serves a real-time estimator):

1. **LLI**: bit 0 of the RINEX loss-of-lock indicator on L1 or L2 (bit 1 is the
   half-cycle/"opposite wavelength factor" flag, bit 2 anti-spoofing: neither is a slip).
2. **Geometry-free jump** (dual frequency): ``GF = lambda1 L1 - lambda2 L2`` [m] is
   geometry- and clock-free and varies with the ionosphere only. It is predicted by a
   straight line fitted to the last ``gf_window`` values of the arc; a residual larger
   than ``max(gf_min_m, gf_k_sigma * rms)`` is a slip, where ``rms`` is the RMS of the
   arc's previous residuals (``gf_init_sigma_m`` until 3 exist), capped at
   ``gf_max_m``. A slip of ``dN1`` and ``dN2`` cycles moves GF by
   ``lambda1 dN1 - lambda2 dN2``: 0.19 m for one L1 cycle, but only 0.054 m for equal
   slips on both frequencies — the hardest case, detectable where the ionosphere is
   quiet (see the tests for what the real 30 s data allow).
3. **Doppler-predicted phase** (any single frequency with Doppler): ``L_k`` predicted
   as ``L_{k-1} - (D_{k-1} + D_k)/2 dt`` (RINEX sign: range rate ``= -lambda D``);
   trapezoid error grows as ``dt^3`` so the test runs only for ``dt <= doppler_max_dt_s``.
4. **Gap**: more than ``max_gap_s`` since the satellite's previous phase epoch starts a
   new arc (nothing can vouch for continuity across it).

Epochs that no test covers (single frequency, no Doppler, no LLI slip) keep the arc but
are counted and reported by a warning (``SlipResult.untested``): LLI is then the only
evidence, and the log says so. Every detection is an ``SlipEvent`` in the result and an
INFO log line.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from vehnav.gnss.signals import LAMBDA_L1_M, LAMBDA_L2_M
from vehnav.io.rinex import ObsData

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SlipConfig:
    use_lli: bool = True
    gf_window: int = 5
    gf_min_m: float = 0.035
    gf_k_sigma: float = 4.0
    gf_init_sigma_m: float = 0.0125
    gf_max_m: float = 0.15
    doppler_threshold_cyc: float = 0.5
    doppler_max_dt_s: float = 2.0
    max_gap_s: float | None = None        # None: 2.5 x the median epoch interval


# The configuration the drive estimators (EKF, iSAM2, batch) share, so that all three see
# the same ambiguity arcs: LLI + geometry-free + gap, the Doppler test off. Measured on the
# simulated paper drive, seed 1 (5 injected rover slips, 3 of them LLI-flagged), by
# ``detect_slips(read_obs("rover.obs"), config)``:
#
#   doppler_threshold_cyc   rover events   base events   true slips found
#   0.5 (default)               1062           942            5
#   2.0                           46            57            5
#   inf (this)                     6             7            5
#
# At 1 Hz the Doppler-predicted phase is noise-limited, not dynamics-limited alone: with
# 0.1 Hz zenith Doppler noise on a 1/sin(el) model the prediction's sigma reaches ~0.5
# cycle at 10 deg, and a manoeuvring rover adds the trapezoid's dt^3 jerk error; every
# false alarm also restarts the geometry-free fit, which then false-alarms in turn (the
# GF counts above). Each false event costs an ambiguity. Real 30 s static data
# (`vehnav.gnss.rtk`) keep the default ``SlipConfig()``.
ESTIMATOR_SLIP_CONFIG = SlipConfig(doppler_threshold_cyc=float("inf"))


@dataclass(frozen=True)
class SlipEvent:
    t_gps_s: float
    epoch: int
    sat: str
    test: str              # "lli", "gf", "doppler-L1", "doppler-L2", "gap"
    statistic: float       # |residual| (m for gf, cycles for doppler, s for gap)
    threshold: float


@dataclass(frozen=True)
class SlipResult:
    arc: np.ndarray                        # (n_epoch, n_sat) arc id, -1 where no L1 phase
    events: list
    untested: dict = field(default_factory=dict)   # sat -> epochs covered by no test

    def slips_of(self, sat: str) -> list:
        return [e for e in self.events if e.sat == sat]


def _line_predict(t, y, t_new):
    if t.size == 1:
        return y[0]
    tm = t.mean()
    dt = t - tm
    b = (dt @ (y - y.mean())) / (dt @ dt)
    return y.mean() + b * (t_new - tm)


def detect_slips(obs: ObsData, config: SlipConfig = SlipConfig()) -> SlipResult:
    """Run the tests of the module docstring on every satellite of ``obs``."""
    t = obs.t_gps_s
    n_ep, n_sat = obs.l1_cyc.shape
    dt_med = float(np.median(np.diff(t))) if n_ep > 1 else 1.0
    max_gap = config.max_gap_s if config.max_gap_s is not None else 2.5 * dt_med
    l1, l2 = obs.l1_cyc, obs.l2_cyc
    gf_all = LAMBDA_L1_M * l1 - LAMBDA_L2_M * l2
    arc = np.full((n_ep, n_sat), -1, dtype=np.int64)
    events: list[SlipEvent] = []
    untested: dict = {}
    next_arc = 0
    for j in range(n_sat):
        sat = str(obs.sats[j])
        cur = -1
        gf_t: list = []
        gf_v: list = []
        gf_res = [0, 0.0]      # count and sum of squares of the arc's gf residuals (a running
        last_k = None          # sum: the mean over the whole list was O(n^2) on 20 Hz base arcs)           # previous epoch with L1 phase in this arc
        n_untested = 0

        def new_arc(k, test, stat, thr):
            nonlocal cur, next_arc, gf_t, gf_v, gf_res
            if cur >= 0 and test:
                ev = SlipEvent(float(t[k]), k, sat, test, float(stat), float(thr))
                events.append(ev)
                log.info("%s: slip %s at t_gps_s=%.3f (%s %.4g > %.4g)", obs.path, sat,
                         t[k], test, stat, thr)
            cur = next_arc
            next_arc += 1
            gf_t, gf_v, gf_res = [], [], [0, 0.0]

        for k in range(n_ep):
            if not np.isfinite(l1[k, j]):
                continue
            if cur < 0:
                new_arc(k, "", 0.0, 0.0)
                last_k = k
                arc[k, j] = cur
                if np.isfinite(gf_all[k, j]):
                    gf_t, gf_v = [t[k]], [gf_all[k, j]]
                continue
            slipped = False
            tested = False
            lli = int(obs.lli1[k, j]) | int(obs.lli2[k, j])
            if config.use_lli and (lli & 1):
                new_arc(k, "lli", float(lli), 1.0)
                slipped = True
            gap = t[k] - t[last_k]
            if not slipped and gap > max_gap:
                new_arc(k, "gap", gap, max_gap)
                slipped = True
            if not slipped:
                # Doppler-predicted phase, each frequency with Doppler at both epochs
                for name, L, Dn in (("L1", l1, obs.d1_hz), ("L2", l2, obs.d2_hz)):
                    kp = last_k
                    if (np.isfinite(L[k, j]) and np.isfinite(L[kp, j]) and np.isfinite(Dn[k, j])
                            and np.isfinite(Dn[kp, j]) and t[k] - t[kp] <= config.doppler_max_dt_s):
                        pred = L[kp, j] - 0.5 * (Dn[kp, j] + Dn[k, j]) * (t[k] - t[kp])
                        r = abs(L[k, j] - pred)
                        tested = True
                        if r > config.doppler_threshold_cyc:
                            new_arc(k, f"doppler-{name}", r, config.doppler_threshold_cyc)
                            slipped = True
                            break
            if not slipped and np.isfinite(gf_all[k, j]) and gf_t:
                tt = np.array(gf_t[-config.gf_window:])
                yy = np.array(gf_v[-config.gf_window:])
                r = abs(gf_all[k, j] - _line_predict(tt, yy, t[k]))
                sig = (np.sqrt(gf_res[1] / gf_res[0]) if gf_res[0] >= 3
                       else config.gf_init_sigma_m)
                thr = min(max(config.gf_min_m, config.gf_k_sigma * sig), config.gf_max_m)
                tested = True
                if r > thr:
                    new_arc(k, "gf", r, thr)
                    slipped = True
                else:
                    gf_res[0] += 1
                    gf_res[1] += r * r
            if not slipped and not tested:
                n_untested += 1
            arc[k, j] = cur
            last_k = k
            if np.isfinite(gf_all[k, j]):
                gf_t.append(t[k])
                gf_v.append(gf_all[k, j])
        if n_untested:
            untested[sat] = n_untested
            log.warning("%s: %s: %d epochs covered by no slip test (no L2 and no Doppler): "
                        "continuity rests on LLI only", obs.path, sat, n_untested)
    return SlipResult(arc=arc, events=events, untested=untested)
