"""Benchmark: GNSS preprocessing speed: DD formation + orbits, SPP, cycle slips, RINEX.

Synthetic base and rover observations (L1/L2 phase and code from the broadcast orbits of
brdc1820.10n, static receivers 2.6 km apart, no atmosphere, 1 h at 1 Hz, 10 satellites)
are built first (not timed); then timed on them: ``form_dd`` (epoch matching, satellite
positions at transmission for both receivers (light time, Sagnac, clocks), elevations,
slip-arc bookkeeping, the millisecond-jump check, DDs and their covariances; target
< 10 s), ``rover_positions_spp`` (SPP of every rover epoch) and ``detect_slips`` (both
receivers). With ``--drive DIR`` (a drive directory, e.g. the 30-min racetrack drive of
``benchmarks/batch_drive_time.py``), also the whole preprocessing of the estimators
(`vehnav.graph.smoother.prepare`: RINEX read, slips, SPP, DDs) by part. Process CPU seconds;
writes ``benchmarks/results/gnss_speed.json``.

    .venv/bin/python benchmarks/gnss_speed.py [--drive DIR]

Measured 2026-12-14 (process CPU s, load 2.3-2.7 on the 2 cores, shared; before =
efb2f83, after = the vectorized preprocessing of branch gnssfast, run back to back):

    synthetic 1 h, 10 sats      before   after        30-min racetrack drive  before  after
    form_dd                     3.65     0.55         load_nav                0.05    0.02
    rover_positions_spp         9.79     0.18         read rover + base       1.37    0.31
    detect_slips (both)         5.25     0.08         SPP                     4.87    0.09
                                                      slips (both)            2.79    0.05
                                                      form_dd                 2.02    0.24
                                                      prepare (all)          10.91    0.71

(``load_nav`` here excludes importing georinex, ~0.6 s, which ``prepare`` paid before in a
fresh process: the RINEX 2 readers no longer need it.)
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from vehnav.frames import C_MPS, ecef_to_llh, enu_to_ecef
from vehnav.gnss.dd import DDConfig, form_dd, rover_positions_spp
from vehnav.gnss.ephemeris import load_nav, transmit_time_and_position
from vehnav.models.signals import LAMBDA_L1_M, LAMBDA_L2_M
from vehnav.gnss.frontend import estimator_slip_config
from vehnav.gnss.slips import detect_slips
from vehnav.options import GnssOptions
from vehnav.gnss.spp import elevation_rad
from vehnav.io.rinex import QUANTITIES, ObsData

from vehnav.data import rinex_path  # noqa: E402
from vehnav.io.output_dir import write_text  # a temporary name, renamed when complete

NAV = rinex_path("brdc1820.10n")
T0 = 1590 * 604800.0 + 4 * 86400.0 + 6 * 3600.0       # 2010-07-01 06:00 GPS


def synthetic(eph, r_e, t, n_sat=10, seed=0):
    rng = np.random.default_rng(seed)
    cand = np.array(eph.sats)
    ok = eph.available(cand, t[0]) & eph.available(cand, t[-1])
    cand = cand[ok]
    mid = transmit_time_and_position(eph, cand, np.full(cand.size, t[t.size // 2]), r_e)
    el = elevation_rad(mid.r_sat_e_rx, r_e)
    sats = cand[np.argsort(-el)[:n_sat]]
    L1 = np.empty((t.size, sats.size))
    L2 = np.empty_like(L1)
    C1 = np.empty_like(L1)
    for j, s in enumerate(sats):
        sol = transmit_time_and_position(eph, s, t, r_e)
        clk = sol.state.clock_for_signal_s("L1")
        rho = sol.range_m - C_MPS * clk
        C1[:, j] = rho + 0.3 * rng.standard_normal(t.size)
        L1[:, j] = (rho + 0.002 * rng.standard_normal(t.size)) / LAMBDA_L1_M + rng.integers(-10**6, 10**6)
        L2[:, j] = (rho + 0.002 * rng.standard_normal(t.size)) / LAMBDA_L2_M + rng.integers(-10**6, 10**6)
    obs = {q: np.full(L1.shape, np.nan) for q in QUANTITIES}
    obs.update(l1_cyc=L1, l2_cyc=L2, c1_m=C1, p2_m=C1.copy())
    z = np.zeros(L1.shape, dtype=np.int8)
    return ObsData(path="synthetic", version=3.03, marker="SYN", approx_r_e=r_e, interval_s=1.0,
                   t_gps_s=t, sats=sats, obs=obs, lli1=z, lli2=z.copy())


def cpu_s(f, *a, **kw):
    """(result, process CPU seconds) of ``f(*a, **kw)``."""
    c0 = time.process_time()
    out = f(*a, **kw)
    return out, time.process_time() - c0


def drive_parts(root: Path) -> dict:
    """CPU seconds of each part of `vehnav.graph.smoother.prepare` on a drive directory."""
    from vehnav.gnss.ephemeris import load_nav as load
    from vehnav.graph.smoother import prepare
    from vehnav.io.drive_dir import read_drive
    from vehnav.io.rinex import read_obs

    drive = read_drive(root, with_truth=False)
    g = drive.config.gnss
    t = {}
    eph, t["load_nav"] = cpu_s(load, drive.nav)              # first: georinex's import
    rover, t["read_rover"] = cpu_s(read_obs, drive.rover_obs)
    base, t["read_base"] = cpu_s(read_obs, drive.base_obs)
    spp, t["spp"] = cpu_s(rover_positions_spp, rover, eph)
    (sr, sb), t["slips"] = cpu_s(lambda: (detect_slips(rover, estimator_slip_config()),
                                          detect_slips(base, estimator_slip_config())))
    cfg = DDConfig.from_spec(g, averaging_window_s=GnssOptions().smoother_averaging_window_s)
    base_e = np.asarray(g.base_ecef_m if g.base_ecef_m is not None else base.approx_r_e, float)
    _, t["form_dd"] = cpu_s(form_dd, rover, base, eph, base_e, spp, cfg, arcs_rover=sr.arc,
                            arcs_base=sb.arc)
    _, t["prepare"] = cpu_s(prepare, drive)
    return t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drive", default=None, help="also time `prepare` on this drive directory")
    args = ap.parse_args()
    eph = load_nav(NAV)
    t = T0 + np.arange(3600.0)
    r_base = np.array([-2430697.0, -4704189.0, 3544329.0])
    r_rover = enu_to_ecef(np.array([2100.0, -1500.0, 5.0]), ecef_to_llh(r_base))   # ~2.6 km
    base = synthetic(eph, r_base, t, seed=1)
    rover = synthetic(eph, r_rover, t, seed=2)
    series, dt_s = cpu_s(form_dd, rover, base, eph, r_base, r_rover_e=r_rover, config=DDConfig())
    _, spp_s = cpu_s(rover_positions_spp, rover, eph)
    _, slips_s = cpu_s(lambda: (detect_slips(rover), detect_slips(base)))
    n_dd = sum(ep.sats.size for ep in series.epochs)
    result = {"benchmark": "gnss_speed", "seconds": dt_s, "target_s": 10.0,
              "spp_seconds": spp_s, "slips_seconds": slips_s,
              "epochs": len(series.epochs), "satellites": int(rover.sats.size),
              "dd_rows_per_freq": n_dd, "python": platform.python_version(),
              "machine": platform.machine()}
    print(f"DD formation + orbits, {len(series.epochs)} epochs x {rover.sats.size} satellites "
          f"(1 h, 1 Hz, L1+L2): {dt_s:.2f} s CPU (target < 10 s); SPP of every rover epoch "
          f"{spp_s:.2f} s; cycle slips (both receivers) {slips_s:.2f} s")
    if args.drive:
        parts = drive_parts(Path(args.drive))
        result["drive"] = {"path": args.drive, "cpu_s": parts}
        print(f"drive {args.drive}: " + ", ".join(f"{k} {v:.2f} s" for k, v in parts.items()) + " (CPU)")
    out = Path(__file__).resolve().parent / "results" / "gnss_speed.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text(out, json.dumps(result, indent=2))
    print(f"wrote {out}")
    return 0 if dt_s < 10.0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
