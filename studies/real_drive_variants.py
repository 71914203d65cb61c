"""One-off: an imported real drive solved with one setting changed, against its reference.

    python studies/real_drive_variants.py DRIVE MODE [--strategy S] [--node-rate-hz R]
        [--add-time-offset-s DT] [--no-innovation-noise] [--no-gap-noise] [--no-time-offset]
        [--outages 0708|rav4]

DRIVE: a directory of `vehnav import gnss-imu` (reference: its RTK fixes) or `vehnav import
comma2k19` (reference: truth.csv). Prints the horizontal RMS with GNSS, the 1/2/3-sigma
shares, each outage's end / max and the batch's time offset -- the numbers of
docs/loose-and-constraints.md's "Real drives" and docs/importers.md's node-rate rule (the
4-Hz vs 1-Hz comparisons, the time-offset scan, the RAV4 at 5 Hz). Uses the benchmark's
comparison (`benchmarks/real_drives.py`)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import vehnav  # noqa: E402
from real_drives import PLAN_0708, PLAN_RAV4, _metrics, _with_outages  # noqa: E402
from vehnav.eval.metrics import antenna_errors_vs_fixes, position_errors  # noqa: E402
from vehnav.io.drive_dir import read_drive  # noqa: E402
from vehnav.strategies import parse  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("drive")
    p.add_argument("mode", choices=("ekf", "incremental", "batch"))
    p.add_argument("--strategy", default="1")
    p.add_argument("--node-rate-hz", type=float)
    p.add_argument("--add-time-offset-s", type=float, default=0.0)
    p.add_argument("--no-innovation-noise", action="store_true")
    p.add_argument("--no-gap-noise", action="store_true", help="no bias instability test (vehnav.ins.gap_noise)")
    p.add_argument("--no-time-offset", action="store_true", help="the batch does not estimate the offset")
    p.add_argument("--outages", choices=("0708", "rav4"))
    a = p.parse_args(argv)
    full = read_drive(a.drive, with_truth=True)
    d = dataclasses.replace(full, truth=None).with_imu_time_offset(a.add_time_offset_s)
    d = _with_outages(d, {"0708": PLAN_0708, "rav4": PLAN_RAV4, None: ()}[a.outages])
    o = d.config.estimator
    o = dataclasses.replace(
        o, node_rate_hz=a.node_rate_hz or o.node_rate_hz,
        alignment=dataclasses.replace(o.alignment, imu_noise_from_innovations=not a.no_innovation_noise,
                                      imu_bias_from_gaps=not a.no_gap_noise),
        batch=dataclasses.replace(o.batch, loose_time_offset_sigma_s=0.0 if a.no_time_offset
                                  else o.batch.loose_time_offset_sigma_s))
    res = vehnav.solve(d, a.mode, parse(a.strategy), options=o)
    if full.truth is None:
        e = antenna_errors_vs_fixes(res.solution, full.gnss_fix, full.config.gnss.antenna_lever_b_m)
    else:
        e = position_errors(res.solution, full.truth)
    t, enu, sig = e.t_gps_s, e.enu_m, e.sigma_enu_m
    m = _metrics(t, enu, sig, d.config.outages)
    outs = " ".join(f"{r['end_m']:.2f}/{r['max_m']:.2f}" for r in m["outages"])
    print(f"{a.mode} {a.strategy} node rate {o.node_rate_hz:g} Hz, IMU offset added {a.add_time_offset_s:+.3f} s: "
          f"RMS {100 * m['rms_h_with_gnss_m']:.2f} cm, 1/2/3 sigma "
          f"{' '.join(f'{100 * s:.0f}%' for s in m['sigma_shares'])}"
          + (f" (in outages {' '.join(f'{100 * s:.0f}%' for s in m['sigma_shares_in_outages'])})" if outs else "")
          + f", batch time offset "
          f"{res.info.get('imu_time_offset_s')}, noise {res.info.get('imu_noise_from_innovations')}, "
          f"bias {res.info.get('imu_bias_from_gaps')}"
          + (f", outages end/max [m] {outs}" if outs else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
