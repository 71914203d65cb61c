"""Study: strategy 5 ("adaptive") against S1-S4 on held-out paper drives (seeds >= 11).

Per drive directory and strategy, the chosen mode is solved with the default options (plus
``--set section.key=value`` overrides) and the end-of-outage horizontal error, its
normalized square (error / reported sigma, east and north) and the rejection counts are
printed.

    .venv/bin/python studies/adaptive_probe.py DRIVE... [--mode ekf] [--strategies 1 5]
        [--set vehicle.gate_sigma=4]

Used to choose ``VehicleOptions.gate_sigma`` and the slip priors on seeds 11-13 only.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

from vehnav.api import solve
from vehnav.io.drive_dir import read_drive


def end_errors(sol, truth, outages):
    """Per outage ``(end error, (e/sigma)^2 at the end, max inside)`` (`vehnav.eval.metrics`)."""
    from vehnav.eval.metrics import outage_results, position_errors

    return [(o.end_error_m, o.end_norm_sq, o.max_error_m) for o in outage_results(position_errors(sol, truth), outages)]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("drives", nargs="+")
    p.add_argument("--mode", default="ekf")
    p.add_argument("--strategies", type=int, nargs="+", default=[1, 5])
    p.add_argument("--set", action="append", default=[])
    a = p.parse_args()
    res = {}
    for d in a.drives:
        drive = read_drive(d)
        opts = drive.config.estimator
        for kv in a.set:
            key, val = kv.split("=")
            sec, name = key.split(".")
            tab = getattr(opts, sec)
            typ = type(getattr(tab, name))
            val = (val.lower() == "true") if typ is bool else typ(val)
            opts = dataclasses.replace(opts, **{sec: dataclasses.replace(tab, **{name: val})})
        for s in a.strategies:
            r = solve(d, a.mode, s, options=opts)
            rows = end_errors(r.solution, drive.truth, drive.config.outages)
            cal = r.solution.calibration
            extra = ""
            if "slip_lat_rad_per_mps2" in cal:
                extra = (f" k {cal['slip_lat_rad_per_mps2'][-1]:.4f} {cal['slip_drive_per_mps2'][-1]:.4f}"
                         f" {cal['slip_brake_per_mps2'][-1]:.4f} S {cal['wss_scale'][-1]:.4f}")
            rej = r.info.get("vehicle_rejections")
            print(f"{d} {a.mode} S{s}: end " + " ".join(f"{e:.2f}" for e, _, _ in rows)
                  + f" | avg {np.mean([e for e, _, _ in rows]):.2f} | nees " + " ".join(f"{n:.1f}" for _, n, _ in rows)
                  + " | max " + " ".join(f"{m:.2f}" for _, _, m in rows) + extra, flush=True)
            if rej:
                print("   rejections:", json.dumps(rej["rejected"]), [o["rejected"] for o in rej["outages"]], flush=True)
            res[f"{d}:S{s}"] = rows
    return res


if __name__ == "__main__":
    main()
