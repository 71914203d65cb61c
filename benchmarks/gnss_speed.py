"""Benchmark: DD formation + satellite orbits for 1 h of 1 Hz data, 10 satellites.

Synthetic base and rover observations (L1/L2 phase and code from the broadcast orbits of
brdc1820.10n, static receivers 2.6 km apart, no atmosphere) are built first (not timed); then
``form_dd`` is timed: epoch matching, satellite positions at transmission for both
receivers (light time, Sagnac, clocks), elevations, slip-arc bookkeeping, the
millisecond-jump check, DDs and their covariances. Target < 10 s. Prints the seconds
and writes ``benchmarks/results/gnss_speed.json``.

    .venv/bin/python benchmarks/gnss_speed.py
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np

from vehnav.frames import C_MPS, ecef_to_llh, enu_to_ecef
from vehnav.gnss.dd import DDConfig, form_dd
from vehnav.gnss.ephemeris import load_nav, transmit_time_and_position
from vehnav.gnss.signals import LAMBDA_L1_M, LAMBDA_L2_M
from vehnav.gnss.spp import elevation_rad
from vehnav.io.rinex import QUANTITIES, ObsData

from vehnav.data import rinex_path  # noqa: E402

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


def main() -> int:
    eph = load_nav(NAV)
    t = T0 + np.arange(3600.0)
    r_base = np.array([-2430697.0, -4704189.0, 3544329.0])
    r_rover = enu_to_ecef(np.array([2100.0, -1500.0, 5.0]), ecef_to_llh(r_base))   # ~2.6 km
    base = synthetic(eph, r_base, t, seed=1)
    rover = synthetic(eph, r_rover, t, seed=2)
    t0 = time.perf_counter()
    series = form_dd(rover, base, eph, r_base, r_rover_e=r_rover, config=DDConfig())
    dt_s = time.perf_counter() - t0
    n_dd = sum(ep.sats.size for ep in series.epochs)
    result = {"benchmark": "gnss_speed", "seconds": dt_s, "target_s": 10.0,
              "epochs": len(series.epochs), "satellites": int(rover.sats.size),
              "dd_rows_per_freq": n_dd, "python": platform.python_version(),
              "machine": platform.machine()}
    print(f"DD formation + orbits, {len(series.epochs)} epochs x {rover.sats.size} satellites "
          f"(1 h, 1 Hz, L1+L2): {dt_s:.2f} s (target < 10 s)")
    out = Path(__file__).resolve().parent / "results" / "gnss_speed.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    print(f"wrote {out}")
    return 0 if dt_s < 10.0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
