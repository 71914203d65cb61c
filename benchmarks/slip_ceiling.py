"""The ceiling of strategy 5 (issue 17, item 5): the filter's S5 with the simulator's true
tyre slip -- rear side slip beta_r and rear-wheel slip ratio kappa, from truth.csv -- in
place of the slip-compliance model, beside S5 as it is and GPS/INS alone (S1), on the same
simulated paper drives; with ``--modes batch`` the batch smoother's too (the maximum inside
each outage, its criterion). Never a default: truth reaches the estimators only here,
through `vehnav.ekf.run.run_ekf`'s and `vehnav.graph.smoother.solve_batch`'s ``oracle_slip``.

    .venv/bin/python benchmarks/slip_ceiling.py [--seeds 1-10] [--jobs 2] [--modes ekf,batch]

Prints the end-of-outage horizontal error per outage (mean over seeds) and the average of
each, and writes them to benchmarks/results/slip_ceiling.json. What the table says: how much
of the error S5 leaves is the model's (S5 vs the ceiling) and how much is what these
sensors allow at all (the ceiling vs S1).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import _results


def _oracle(truth):
    t = truth.t_gps_s
    beta, kappa = truth.extras["side_slip_rear_rad"], truth.extras["kappa_rear"]

    def slip(t_gps_s):
        return float(np.interp(t_gps_s, t, beta)), float(np.interp(t_gps_s, t, kappa))

    return slip


def one_seed(seed: int, modes=("ekf",)) -> dict:
    from vehnav.eval.metrics import summarize
    from vehnav.ekf.run import run_ekf
    from vehnav.gnss.frontend import load_gnss
    from vehnav.io.drive_dir import read_drive, read_truth
    from vehnav.sim.simulate import simulate_paper

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(simulate_paper(Path(tmp) / f"seed{seed}", seed=seed))
        drive = read_drive(root, with_truth=False)
        truth = read_truth(root / drive.config.files.truth)
        gnss = load_gnss(drive)
        out = {}
        for mode in modes:
            for name, strategy, oracle in (("S1", 1, None), ("S5", 5, None), ("S5 true slip", 5, _oracle(truth))):
                if mode == "ekf":
                    sol, _ = run_ekf(drive, strategy, gnss, oracle_slip=oracle)
                else:
                    from vehnav.graph.smoother import solve_batch

                    sol, _ = solve_batch(drive, strategy, oracle_slip=oracle)
                summ = summarize(sol, truth, drive.config.outages, skip_start_s=60.0, recovery_s=10.0)
                key = name if mode == "ekf" else f"batch {name}"
                # the filter: the end of each outage; the batch smoother: the maximum inside
                out[key] = [o.end_error_m if mode == "ekf" else o.max_error_m for o in summ.outages]
                print(f"seed {seed} {key:19s}: {'end of' if mode == 'ekf' else 'max in'} outages "
                      + " ".join(f"{e:.3f}" for e in out[key]) + " m", flush=True)
        return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1-3", help="seeds, e.g. 1-10 or 1,2 (default 1-3)")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--modes", default="ekf", help="ekf, batch or ekf,batch (the batch: the maximum inside each outage)")
    a = p.parse_args(argv)
    modes = tuple(a.modes.split(","))
    from vehnav.cli.bench import parse_seeds

    seeds = parse_seeds(a.seeds)
    if a.jobs > 1:
        with ProcessPoolExecutor(a.jobs) as ex:
            per_seed = list(ex.map(one_seed, seeds, [modes] * len(seeds)))
    else:
        per_seed = [one_seed(s, modes) for s in seeds]
    names = list(per_seed[0])
    mean = {n: np.mean([r[n] for r in per_seed], axis=0).tolist() for n in names}
    print(f"\nhorizontal error [m] (filter: at the end of each outage; batch: the maximum inside), mean over "
          f"seeds {a.seeds}")
    print("| outage | " + " | ".join(names) + " |")
    print("|---" * (1 + len(names)) + "|")
    for i in range(len(mean[names[0]])):
        print(f"| {i + 1} | " + " | ".join(f"{mean[n][i]:.3f}" for n in names) + " |")
    print("| average | " + " | ".join(f"{np.mean(mean[n]):.3f}" for n in names) + " |")
    _results.write("slip_ceiling", {"seeds": seeds, "end_error_m_mean": mean,
                                    "average_m": {n: float(np.mean(mean[n])) for n in names},
                                    "end_error_m_per_seed": per_seed})
    return 0


if __name__ == "__main__":
    sys.exit(main())
