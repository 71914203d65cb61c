"""EKF speed as a multiple of real time on a 30-minute drive (target >= 20x on 2 cores).

    .venv/bin/python benchmarks/ekf_speed.py [--minutes 30] [--strategies 1,2,3,4] [--quick]

The drive: the seeded car-like drive of `vehnav.sim.car_drive` (100 Hz HG1700 IMU,
20 Hz GL/YRS and wheels, 1 Hz dual-frequency DD epochs of 8 satellites, four 40 s
outages), lengthened to ``--minutes``. The time is the filter loop alone (DD formation
from RINEX is `vehnav.gnss`'s and is not in it). Prints a table and writes
``benchmarks/results/ekf_speed.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from vehnav import frames
from vehnav.ekf.run import run_ekf
from vehnav.sim import car_drive as cd
from vehnav.io.output_dir import write_text  # a temporary name, renamed when complete

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--strategies", default="1,2,3,4")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="a 5-min drive (make bench; overrides --minutes)")
    args = ap.parse_args(argv)
    if args.quick:
        args.minutes = 5.0
    dur = 60.0 * args.minutes
    outs = [(f * dur, f * dur + 40.0) for f in (0.2, 0.4, 0.6, 0.8)]
    t0 = time.perf_counter()
    drive, gnss, truth = cd.make_drive(seed=args.seed, duration_s=dur, with_vehicle=True, outages=outs)
    t_gen = time.perf_counter() - t0
    print(f"drive: {args.minutes:.0f} min, {drive.imu.t_gps_s.size} IMU samples, {len(gnss.epochs)} DD epochs "
          f"(generated in {t_gen:.1f} s)")
    rows = []
    for s in [int(x) for x in args.strategies.split(",")]:
        sol, info = run_ekf(drive, s, gnss)
        _, _, r = truth(sol.t_gps_s)
        llh = frames.ecef_to_llh(r)
        Ren = frames.R_e_n(llh[:, 0], llh[:, 1])
        e = np.einsum("nji,nj->ni", Ren, sol.r_e - r)
        ends = []
        for a, b in outs:
            k = np.nonzero(sol.t_gps_s < cd.T_GPS0 + b - 1e-6)[0][-1]
            ends.append(float(np.hypot(e[k, 0], e[k, 1])))
        row = {"strategy": s, "wall_s": info["wall_s"], "drive_s": info["span_s"], "x_realtime": info["x_realtime"],
               "per_step_ms": 1e3 * info["wall_s"] / max(sol.t_gps_s.size - 1, 1), "end_of_outage_m": ends}
        rows.append(row)
        print(f"S{s}: {info['wall_s']:6.1f} s for {info['span_s']:.0f} s of data = {info['x_realtime']:5.1f}x real time "
              f"({row['per_step_ms']:.2f} ms per 20 Hz step); end-of-outage errors "
              + " ".join(f"{x:.2f}" for x in ends) + " m")
    out = HERE / "results" / "ekf_speed.json"
    out.parent.mkdir(exist_ok=True)
    write_text(out, json.dumps({"minutes": args.minutes, "seed": args.seed, "cpus": os.cpu_count(),
                               "python": platform.python_version(), "load_avg": os.getloadavg(), "runs": rows},
                              indent=2))
    print(f"-> {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
