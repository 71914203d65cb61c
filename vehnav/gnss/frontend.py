"""The one GNSS front end: RINEX -> cycle slips -> SPP -> double differences -> outage masking.

Every estimator takes its GNSS data from here: the RTK solver (`vehnav.gnss.rtk`), the
filter (`vehnav.ekf.run`), the incremental solver (`vehnav.graph.online`) and the batch
smoother (`vehnav.graph.smoother`). They differ only in the DD covariance's averaging window
(`vehnav.options.GnssOptions`) and, for the batch smoother estimating the residual
ionosphere, in leaving the ionosphere out of that covariance.

Cycle slips are detected on the whole files: a slip starts a new arc, hence a new
ambiguity. The outages are the estimator's, not the data's: `without_outages` drops the
epochs inside a drive's ``[[outage]]`` windows after the DDs are formed.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np

log = logging.getLogger(__name__)


@dataclass
class GnssData:
    """A drive's GNSS observations, ready for an estimator."""

    epochs: list                # `vehnav.gnss.dd.DDEpoch`, time ordered
    spp_t_s: np.ndarray         # rover epochs [GPS s]
    spp_r_e: np.ndarray         # (n, 3) SPP antenna positions in e [m], NaN where SPP failed
    base_r_e: np.ndarray        # (3,) base antenna in e [m]
    report: dict = field(default_factory=dict)   # DD exclusions by reason (`vehnav.gnss.dd.DDSeries`)
    slips: tuple = (None, None)                  # (rover, base) `vehnav.gnss.slips.SlipResult`


def outage_mask(t_s, outages) -> np.ndarray:
    """True where a time [GPS s] is inside one of the ``[[outage]]`` windows ``[start, end)``
    (the estimators' convention: GNSS from ``start`` is dropped, from ``end`` used again)."""
    t_s = np.asarray(t_s, float)
    m = np.zeros(t_s.shape, dtype=bool)
    for o in outages:
        m |= (t_s >= o.start_gps_s) & (t_s < o.end_gps_s)
    return m


def in_outage(t_s: float, outages) -> bool:
    """`outage_mask` for one time."""
    return bool(outage_mask(t_s, outages))


def without_outages(gnss: GnssData, outages) -> GnssData:
    """``gnss`` without the DD epochs and SPP fixes inside ``outages``."""
    keep = ~outage_mask(gnss.spp_t_s, outages)
    ep_out = outage_mask([ep.t_gps_s for ep in gnss.epochs], outages)
    return dataclasses.replace(gnss, epochs=[ep for ep, out in zip(gnss.epochs, ep_out) if not out],
                               spp_t_s=gnss.spp_t_s[keep], spp_r_e=gnss.spp_r_e[keep])


def read_gnss(rover_path, base_path, nav_path, base_r_e, dd_config, slip_config=None) -> GnssData:
    """The pipeline on a file pair: read, slips -> arcs, SPP, `vehnav.gnss.dd.form_dd`.

    ``base_r_e``: the base antenna in e [m]; None takes the base header's APPROX POSITION
    (logged; a `ValueError` naming the file when it has none). ``dd_config``:
    `vehnav.gnss.dd.DDConfig`; ``slip_config``: `vehnav.gnss.slips.SlipConfig` (None: its
    defaults).
    """
    from vehnav.gnss.dd import form_dd, rover_positions_spp
    from vehnav.gnss.ephemeris import load_nav
    from vehnav.gnss.slips import SlipConfig, detect_slips
    from vehnav.io.rinex import read_obs

    rover, base, eph = read_obs(rover_path), read_obs(base_path), load_nav(nav_path)
    if base_r_e is None:
        if base.approx_r_e is None:
            raise ValueError(f"{base_path}: no APPROX POSITION XYZ: give the base position")
        base_r_e = base.approx_r_e
        log.info("base position from the %s header: %s", base_path, base_r_e)
    base_r_e = np.asarray(base_r_e, float)
    slip_config = slip_config or SlipConfig()
    slips_r, slips_b = detect_slips(rover, slip_config), detect_slips(base, slip_config)
    spp = rover_positions_spp(rover, eph)
    series = form_dd(rover, base, eph, base_r_e, spp, dd_config, arcs_rover=slips_r.arc, arcs_base=slips_b.arc)
    return GnssData(series.epochs, np.asarray(rover.t_gps_s, float), spp, base_r_e, series.report,
                    (slips_r, slips_b))


def estimator_slip_config(options=None):
    """The `vehnav.gnss.slips.SlipConfig` the drive estimators share (all three see the same
    arcs), from `vehnav.options.GnssOptions` (default: its defaults)."""
    from vehnav.gnss.slips import SlipConfig
    from vehnav.options import GnssOptions

    return SlipConfig(doppler_threshold_cyc=(options or GnssOptions()).slip_doppler_threshold_cyc)


def load_gnss(drive, options=None, smoother: bool = False, estimate_iono: bool = False) -> GnssData:
    """A drive's GNSS data with its ``[gnss]`` noise spec (time-correlated part included).

    ``options``: `vehnav.options.Options` (default: the drive's ``[estimator]``);
    ``smoother``: the batch smoother's averaging window, else the filter's;
    ``estimate_iono``: the estimator estimates the residual ionosphere, so the DD
    covariance leaves it out. All epochs are returned, outages included (`without_outages`),
    after the code FDE (`vehnav.gnss.fde.screen_code`: DD code blunders excluded, counted in
    ``report``).
    """
    from vehnav.gnss.dd import DDConfig

    if drive.rover_obs is None or drive.base_obs is None or drive.nav is None or drive.config.gnss is None:
        raise ValueError(f"{drive.root}: the drive has no rover/base RINEX, navigation file or [gnss] table")
    opts = (options or drive.config.estimator).gnss
    g = drive.config.gnss
    window_s = opts.smoother_averaging_window_s if smoother else opts.filter_averaging_window_s
    dcfg = DDConfig.from_spec(g, averaging_window_s=window_s)
    if estimate_iono:
        dcfg = dataclasses.replace(dcfg, iono_gradient_ppm=0.0, iono_zenith_l1_m=0.0)
    gnss = read_gnss(drive.rover_obs, drive.base_obs, drive.nav, g.base_ecef_m, dcfg, estimator_slip_config(opts))
    from vehnav.gnss.fde import screen_code

    report = dict(gnss.report)
    epochs = screen_code(gnss.epochs, gnss.spp_t_s, gnss.spp_r_e, gnss.base_r_e, report)
    return dataclasses.replace(gnss, epochs=epochs, report=report)
