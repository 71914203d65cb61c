"""Loose GNSS: the receiver's own solutions (gnss_fix.csv) prepared for the estimators.

A drive without raw observations or a base station still has a receiver's position
solutions (RTKLIB ``.pos``, u-blox fixes, ...). `load_loose` turns the drive's
`vehnav.drive.GnssFixStream` into `LooseFix` epochs that the filter
(`vehnav.ekf.loose_updates`), the incremental solver and the batch smoother
(`vehnav.graph.loose`) use alike:

* **weights**: each fix's east/north/up sigma times the scale of its quality flag
  (RTKLIB Q: ``[estimator.gnss] loose_scale_fixed | _float | _sbas | _dgps | _single |
  _ppp``; a file without a ``quality`` column counts as fixed), then floored at
  ``loose_sigma_floor_m`` (velocity: ``loose_vel_sigma_floor_mps``); the covariance is
  rotated from ENU into e;
* **velocity**: the file's, taken as the mean over the interval ending at the stamp
  (``loose_velocity_time``), interpolated to the stamps; the last stamp's from the last mean;
  a file with east and north velocity only (speed and course) gives two rows, east and
  north (`LooseFix.velocity_rows`), no vertical information;
* **time**: every fix is moved to the nearest IMU stamp (the graph's nodes and the
  filter's steps are on IMU stamps), its position by ``v * dt`` with the fix velocity, or
  the central difference of the fixes where the file has none (``|dt|`` <= half an IMU
  interval: 5 ms at 100 Hz, 0.1 m at 20 m/s);
* **rate**: one fix per node interval (``[estimator] node_rate_hz``), the one nearest the
  grid time, for all three estimators (the same data in the filter and the graphs);
* **outages**: fixes inside the drive's ``[[outage]]`` windows are dropped (counted).

Nothing is dropped silently: `LooseData.report` counts the fixes per quality, those
decimated, those in outages and those outside the IMU's span.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from vehnav import frames
from vehnav.drive import FIX_QUALITY

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class LooseFix:
    """One loose GNSS epoch at an IMU stamp: the antenna position (and velocity) in e."""

    t_gps_s: float                  # the IMU stamp the fix was moved to [GPS s]
    r_ant_e: np.ndarray             # (3,) antenna position in e [m]
    cov_e_m2: np.ndarray            # (3, 3) its covariance in e [m^2]
    v_ant_e: np.ndarray | None      # (3,) antenna velocity in e [m/s], or None
    cov_v_e_m2: np.ndarray | None   # (3, 3) [m^2/s^2]; (2, 2) of the rows ``vel_rows_e``
    quality: int                    # RTKLIB Q (1 when the file has no quality column)
    n_sat: int                      # satellites used (0 when unknown)
    t_fix_gps_s: float              # the fix's own stamp [GPS s]
    loose: bool = True              # tells the graph builder this is not a DD epoch
    vel_rows_e: np.ndarray | None = None   # (2, 3): east and north in e, when the file has no vertical velocity

    def velocity_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The velocity measurement as rows of the antenna velocity in e: ``(P, z, R)``
        with ``z = P v_fix`` and covariance ``R``; ``P`` is I (3 rows) or the east and
        north axes (2 rows: the file has no vertical velocity)."""
        P = np.eye(3) if self.vel_rows_e is None else self.vel_rows_e
        return P, P @ self.v_ant_e, self.cov_v_e_m2


@dataclass
class LooseData:
    """A drive's loose GNSS data: `LooseFix` epochs outside the outages, and counts.

    ``spp_t_s`` / ``spp_r_e``: every usable fix (before the rate selection) as antenna
    positions, for the alignment (`vehnav.ekf.init.initialize`), the graphs' initial values."""

    epochs: list
    spp_t_s: np.ndarray
    spp_r_e: np.ndarray
    spp_v_e: np.ndarray | None
    report: dict = field(default_factory=dict)
    base_r_e: np.ndarray = field(default_factory=lambda: np.zeros(3))   # no base (the builders' argument)
    slips: tuple = (None, None)


def coupling(drive, options=None) -> str:
    """``"tight"`` or ``"loose"``: ``[estimator.gnss] coupling`` resolved for ``drive``.

    ``auto`` is loose when the drive has gnss_fix.csv and no RINEX, tight otherwise. Asking
    for a coupling whose files the drive lacks is a `ValueError` naming the file."""
    opts = (options or drive.config.estimator).gnss
    has_rinex = drive.rover_obs is not None and drive.base_obs is not None and drive.nav is not None
    has_fix = drive.gnss_fix is not None
    want = opts.coupling
    if want == "auto":
        want = "loose" if has_fix and not has_rinex else "tight"
    f = drive.config.files
    if want == "loose" and not has_fix:
        raise ValueError(f"{drive.root}: GNSS coupling 'loose' needs {f.gnss_fix} ([sensors] gnss_fix = true)")
    if want == "loose" and drive.config.gnss is None:
        raise ValueError(f"{drive.root}: GNSS coupling 'loose' needs the [gnss] table (its antenna_lever_b_m)")
    if want == "tight" and not has_rinex:
        missing = "the GNSS files" if has_fix else f"{f.rover_obs}, {f.base_obs}, {f.nav} or {f.gnss_fix}"
        raise ValueError(f"{drive.root}: GNSS coupling 'tight' needs {f.rover_obs}, {f.base_obs} and {f.nav} "
                         f"([sensors] gnss = true); the drive has no {missing}" +
                         (" (use --gnss loose)" if has_fix else ""))
    return want


def quality_scales(gnss_options) -> dict[int, float]:
    """Sigma scale per RTKLIB quality flag, from `vehnav.options.GnssOptions`."""
    return {q: getattr(gnss_options, f"loose_scale_{name}") for q, name in FIX_QUALITY.items()}


def enu_cov_to_e(R_e_n: np.ndarray, sigma_enu: np.ndarray) -> np.ndarray:
    """(n, 3, 3) covariances in e of independent east/north/up errors with sigmas (n, 3)."""
    return np.einsum("nij,nj,nkj->nik", R_e_n, sigma_enu ** 2, R_e_n)


def _fix_velocity_e(fix, r_e: np.ndarray, R_e_n: np.ndarray, interval: bool = True) -> np.ndarray:
    """Antenna velocity in e at each fix's stamp: the file's (with ``interval``, each the mean
    over the interval ending at its stamp, i.e. at mid-interval, interpolated back to the
    stamps), else central differences of the positions."""
    if fix.vel_enu_mps is not None:
        v_enu = fix.vel_enu_mps if not fix.horizontal_velocity_only else np.column_stack(
            [fix.vel_enu_mps, np.zeros(fix.t_gps_s.size)])   # no vertical velocity: 0 here, not used (two rows)
        v_e = np.einsum("nij,nj->ni", R_e_n, v_enu)
        if interval and fix.t_gps_s.size > 1:
            t = fix.t_gps_s
            t_mid = t - 0.5 * np.r_[np.median(np.diff(t)), np.diff(t)]
            v_e = np.column_stack([np.interp(t, t_mid, v_e[:, j]) for j in range(3)])
        return v_e
    if r_e.shape[0] < 2:
        return np.zeros_like(r_e)
    return np.gradient(r_e, fix.t_gps_s, axis=0)


def _select_per_node(t: np.ndarray, step_s: float) -> np.ndarray:
    """Indices of one fix per ``step_s`` slot of a grid from the first fix: the nearest to
    the slot's time (a file at the node rate keeps every fix)."""
    slot = np.round((t - t[0]) / step_s).astype(np.int64)
    dist = np.abs(t - (t[0] + slot * step_s))
    order = np.lexsort((dist, slot))
    first = np.r_[True, slot[order][1:] != slot[order][:-1]]
    return np.sort(order[first])


def correlation_scale(spec, step_s: float, window_s: float) -> float:
    """Variance scale of a fix for an estimator that averages over ``window_s`` fixes
    ``step_s`` apart: ``(1 - share) + share f(N, exp(-step/tau))`` with the drive's
    ``[gnss] fix_correlated_share`` and ``fix_tau_s`` (`vehnav.gnss.dd_covariance.correlation_inflation`)."""
    from vehnav.gnss.dd_covariance import correlation_inflation

    share = spec.fix_correlated_share
    if share == 0.0:
        return 1.0
    n = max(1, int(round(window_s / step_s)))
    return (1.0 - share) + share * correlation_inflation(n, float(np.exp(-step_s / spec.fix_tau_s)))


def load_loose(drive, options=None, smoother: bool = False) -> LooseData:
    """The drive's gnss_fix.csv as `LooseFix` epochs (module docstring), outages dropped.

    ``options``: `vehnav.options.Options` (default: the drive's ``[estimator]``);
    ``smoother``: the time-correlated share inflated over the smoother's averaging window
    (``[estimator.gnss] loose_smoother_window_s``), else the filter's (``filter_averaging_window_s``)."""
    opts = options or drive.config.estimator
    g = opts.gnss
    fix, imu_t = drive.gnss_fix, drive.imu.t_gps_s
    n_all = fix.t_gps_s.size
    q = fix.quality if fix.quality is not None else np.ones(n_all, dtype=np.int64)
    report = {"fixes": int(n_all), "by_quality": {FIX_QUALITY[int(k)]: int(np.sum(q == k)) for k in np.unique(q)}}
    inside = (fix.t_gps_s >= imu_t[0]) & (fix.t_gps_s <= imu_t[-1])
    report["outside_imu_span"] = int(np.sum(~inside))
    fix, q = fix.select(inside), q[inside]
    if fix.t_gps_s.size < 2:
        raise ValueError(f"{drive.root}: fewer than two GNSS fixes inside the IMU's time span")
    llh = fix.llh
    r_e = frames.llh_to_ecef(llh)
    R_e_n = frames.R_e_n(llh[:, 0], llh[:, 1])
    v_e = _fix_velocity_e(fix, r_e, R_e_n, g.loose_velocity_time == "interval")
    # to the nearest IMU stamp
    i = np.clip(np.searchsorted(imu_t, fix.t_gps_s), 1, imu_t.size - 1)
    i = np.where(np.abs(imu_t[i - 1] - fix.t_gps_s) <= np.abs(imu_t[i] - fix.t_gps_s), i - 1, i)
    t_node = imu_t[i]
    r_node = r_e + v_e * (t_node - fix.t_gps_s)[:, None]
    # weights: sigma x quality scale, floored
    scale = np.array([quality_scales(g)[int(k)] for k in q])
    sig = np.maximum(fix.sigma_enu_m * scale[:, None], g.loose_sigma_floor_m)
    window_s = g.loose_smoother_window_s if smoother else g.filter_averaging_window_s
    var_scale = correlation_scale(drive.config.gnss, 1.0 / opts.node_rate_hz, window_s)
    report["variance_scale"] = var_scale
    cov = enu_cov_to_e(R_e_n, sig) * var_scale
    use_vel = fix.vel_enu_mps is not None and g.loose_use_velocity
    cov_v = rows_v = None
    if use_vel:
        sig_v = np.maximum(fix.sigma_vel_enu_mps * scale[:, None], g.loose_vel_sigma_floor_mps)
        if fix.horizontal_velocity_only:       # two rows, east and north: P = (R_e_n's E, N columns)^T
            rows_v = np.transpose(R_e_n[:, :, :2], (0, 2, 1))
            cov_v = np.einsum("nj,jk->njk", sig_v ** 2, np.eye(2))
        else:
            cov_v = enu_cov_to_e(R_e_n, sig_v)
    # the IMU stamps must stay unique (two fixes on one stamp: keep the first)
    uniq = np.r_[True, np.diff(t_node) > 0]
    report["same_imu_stamp"] = int(np.sum(~uniq))
    from vehnav.gnss.frontend import outage_mask

    out = outage_mask(t_node, drive.config.outages)
    report["in_outages"] = int(np.sum(out & uniq))
    ok = uniq & ~out
    idx_ok = np.flatnonzero(ok)
    sel = idx_ok[_select_per_node(t_node[idx_ok], 1.0 / opts.node_rate_hz)]
    report["not_at_node_rate"] = int(idx_ok.size - sel.size)
    report["used"] = int(sel.size)
    n_sat = fix.n_sat if fix.n_sat is not None else np.zeros(fix.t_gps_s.size, dtype=np.int64)
    epochs = [LooseFix(float(t_node[j]), r_node[j].copy(), cov[j].copy(), v_e[j].copy() if use_vel else None,
                       cov_v[j].copy() if use_vel else None, int(q[j]), int(n_sat[j]), float(fix.t_gps_s[j]),
                       vel_rows_e=rows_v[j].copy() if rows_v is not None else None)
              for j in sel]
    log.info("loose GNSS: %s", report)
    return LooseData(epochs, t_node[ok].copy(), r_node[ok].copy(), v_e[ok].copy() if use_vel else None, report)


def fix_status(ep: LooseFix) -> int:
    """The solution's ``fix`` column for a loose epoch: 2 for an RTK-fixed solution, else 1."""
    return 2 if ep.quality == 1 else 1
