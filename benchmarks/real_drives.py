"""Real-drive benchmark (issue 19, item 5): GNSS outages simulated on imported real drives.

    python benchmarks/real_drives.py --d0708 DIR --rav4 DIR [--modes ekf,incremental,batch]
                                     [--out benchmarks/results/real_drives.json]

``DIR``: drive directories written by ``vehnav import gnss-imu`` / ``vehnav import
comma2k19``. Outages are ``[[outage]]`` windows given to the estimators (the fixes inside
are dropped by `vehnav.gnss.loose`): on drive 0708 four of 40 s and four of 15 s, each
followed by at least 30 s of GNSS; on the RAV4 segment one of 20 s. The reference is the
dropped RTK fixes (drive 0708: the solution's antenna against the fixes at its rows, within
0.1 s) or comma.ai's reference pose (the RAV4's truth.csv, the IMU point). Per mode and
strategy (GPS/INS and every constraint strategy the drive supports): horizontal RMS with
GNSS (outside the outages and 10 s after each), each outage's end and maximum error, and how
honest sigma is: the share of reference points inside the solution's 1/2/3-sigma horizontal
ellipses (axis-aligned E/N; 39 / 86 / 99 % if honest), with GNSS and inside the outages
(on drive 0708 only the latter is a test of sigma: with GNSS the reference is the fix the
estimator was fed, whose difference from the estimate has the covariance R - Sigma). Nothing is tuned here. First (unless ``--no-time-offset``) the loose batch
smoother's estimate of the IMU-GNSS time offset, with the outages dropped, is added to
``[imu] time_offset_s`` for every run, as its log message asks a user to do. A reference
with its own clock (the RAV4's ``[truth] time_offset_s``, measured by the importer from the
fixes: `vehnav.io.importers.reference_clock`) is compared on the fixes' clock, the
solutions'; the same numbers on the publisher's stamps are printed beside them
(``publisher_clock`` in the results file). The RAV4 runs twice: with the u-blox east/north
velocity its importer writes ("rav4") and with the position fixes alone ("rav4-pos",
``--no-rav4-pos`` leaves it out): the receiver's velocity makes GPS/INS alone much better,
so the vehicle sensors' gain is shown against both. At the end the issue's targets are
checked against the rows and printed (`targets`; also ``OUT.targets.txt``; ``--targets-of
JSON`` prints them for a results file written earlier, ``--tables-of JSON`` its markdown
tables, those of docs/loose-and-constraints.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

import vehnav
from vehnav import frames
from vehnav.config import Outage
from vehnav.eval.metrics import antenna_errors_vs_fixes, position_errors
from vehnav.io.drive_dir import read_drive
from vehnav.io.output_dir import replace_file, write_text  # a temporary name, renamed when complete

PLAN_0708 = ((60, 40), (130, 15), (175, 40), (245, 15), (290, 40), (360, 15), (405, 40), (475, 15))
PLAN_RAV4 = ((25, 20),)
ELLIPSE_P = (0.393, 0.865, 0.989)        # chi-square 2 dof at 1, 2, 3 sigma


def _with_outages(drive, plan):
    t0 = float(drive.imu.t_gps_s[0])
    outs = tuple(Outage(t0 + a, t0 + a + n, f"{n} s at +{a} s") for a, n in plan)
    return dataclasses.replace(drive, config=dataclasses.replace(drive.config, outages=outs))


RECOVERY_S = 10.0     # "with GNSS" leaves out this long after each outage (as `vehnav evaluate`)


def _metrics(t, enu, sig, outages):
    h = np.hypot(enu[:, 0], enu[:, 1])
    inside = np.zeros(t.size, bool)
    recovering = np.zeros(t.size, bool)
    rows = []
    for o in outages:
        m = (t >= o.start_gps_s) & (t < o.end_gps_s)
        inside |= m
        recovering |= (t >= o.end_gps_s) & (t < o.end_gps_s + RECOVERY_S)
        rows.append({"outage": o.label, "end_m": float(h[m][-1]) if m.any() else float("nan"),
                     "max_m": float(h[m].max()) if m.any() else float("nan")})
    with_gnss = ~inside & ~recovering
    q = (enu[:, 0] / sig[:, 0]) ** 2 + (enu[:, 1] / sig[:, 1]) ** 2
    shares = [float(np.mean(q[with_gnss] <= k * k)) for k in (1, 2, 3)]
    return {"rms_h_with_gnss_m": float(np.sqrt(np.mean(h[with_gnss] ** 2))), "outages": rows,
            "sigma_shares": shares, "sigma_shares_in_outages": [float(np.mean(q[inside] <= k * k)) if inside.any() else float("nan")
                                        for k in (1, 2, 3)]}


def _with_time_offset(drive, name):
    """The drive with the loose batch smoother's IMU-GNSS time offset (S1, on the drive as
    given, outages dropped) added to ``[imu] time_offset_s``, as its log message tells a
    user to do for the filter and the incremental mode."""
    res = vehnav.solve(drive, "batch", 1)
    tau, s_tau = res.info["imu_time_offset_s"], res.info["imu_time_offset_sigma_s"]   # 0 when not determined
    spec = drive.config.imu
    print(f"{name:8s} time offset from the batch smoother: {1e3 * tau:+.1f} +- {1e3 * s_tau:.1f} ms, "
          f"[imu] time_offset_s {spec.time_offset_s:g} -> {spec.time_offset_s + tau:.4f} s", flush=True)
    return drive.with_imu_time_offset(tau), {"imu_time_offset_s": tau, "imu_time_offset_sigma_s": s_tau}


def run_drive(name, root, plan, modes, strategies, reference, time_offset=True, fix_velocity=True):
    full = read_drive(root, with_truth=True)
    if not fix_velocity:       # the position fixes alone
        full = dataclasses.replace(full, gnss_fix=dataclasses.replace(full.gnss_fix, vel_enu_mps=None,
                                                                      sigma_vel_enu_mps=None))
    truth = full.truth
    truth_dt = full.config.truth.time_offset_s if full.config.truth is not None else 0.0
    truth_pub = dataclasses.replace(truth, t_gps_s=truth.t_gps_s - truth_dt) if truth_dt and truth is not None else None
    drive = _with_outages(dataclasses.replace(full, truth=None), plan)
    offset = {}
    if time_offset:
        drive, offset = _with_time_offset(drive, name)
    out = []
    for mode in modes:
        for st in strategies:
            t_w = time.perf_counter()
            res = vehnav.solve(drive, mode, st)
            wall = time.perf_counter() - t_w
            sol = res.solution
            if reference == "fixes":
                e = antenna_errors_vs_fixes(sol, full.gnss_fix, full.config.gnss.antenna_lever_b_m)
            else:
                e = position_errors(sol, truth)
            t, enu, sig = e.t_gps_s, e.enu_m, e.sigma_enu_m
            m = _metrics(t, enu, sig, drive.config.outages)
            m.update(drive=name, mode=mode, strategy=st, x_realtime=res.info["x_realtime"], wall_s=wall, **offset)
            _print(name, mode, st, m)
            if reference == "truth" and truth_pub is not None:
                e = position_errors(sol, truth_pub)
                m["publisher_clock"] = {"truth_time_offset_s": truth_dt,
                                        **_metrics(e.t_gps_s, e.enu_m, e.sigma_enu_m, drive.config.outages)}
                _print(name, "  (publisher's stamps)", "", m["publisher_clock"])
            out.append(m)
    return out


def _print(name, mode, st, m):
    ends = " ".join(f"{r['end_m']:.2f}/{r['max_m']:.2f}" for r in m["outages"])
    rt = f"{m['x_realtime']:5.0f}x" if "x_realtime" in m else "      "
    print(f"{name:8s} {mode:11s} {str(st):10s} RMS {100 * m['rms_h_with_gnss_m']:6.1f} cm  "
          f"1/2/3 sigma {' '.join(f'{100 * s:3.0f}%' for s in m['sigma_shares'])} "
          f"(in outages {' '.join(f'{100 * s:3.0f}%' for s in m['sigma_shares_in_outages'])})  "
          f"{rt}  outages end/max [m]: {ends}", flush=True)


def plot_tracks(drives, path):
    """Each drive's GNSS track (east/north of its first fix) with the outage windows in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(drives), figsize=(6 * len(drives), 5.5), squeeze=False)
    for ax, (name, root, plan) in zip(axes[0], drives):
        d = _with_outages(read_drive(root, with_truth=False), plan)
        fx = d.gnss_fix
        llh0 = fx.llh[0]
        enu = frames.ecef_to_enu(fx.r_e, llh0)
        ax.plot(enu[:, 0], enu[:, 1], "-", color="0.6", lw=1, label="GNSS fixes")
        for o in d.config.outages:
            m = (fx.t_gps_s >= o.start_gps_s) & (fx.t_gps_s < o.end_gps_s)
            ax.plot(enu[m, 0], enu[m, 1], "-", lw=2.5, label=f"outage {o.label}")
        ax.set_aspect("equal")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.set_title(name)
        ax.legend(fontsize=7)
    fig.tight_layout()
    replace_file(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)


SIGMA_BAND = (0.70, 0.99)      # the 2-sigma share band on real data


def targets(rows) -> list[str]:
    """The issue's must-show checks (issue 19) against the rows, one line each: the batch
    smoother's RMS with GNSS on drive 0708, its maximum inside each outage against half the
    filter's end (per drive and strategy), the constraints' cut of the filter's drift (0708:
    NHC + ZUPT on the 15-s outages, 2x; RAV4: the wheels + NHC, 5x), the 2-sigma share in
    the band (0708: inside the outages, where the dropped fix is independent of the
    estimate; RAV4: with GNSS and inside the outage) and the speed on drive 0708."""
    by = {(r["drive"], r["mode"], str(r["strategy"])): r for r in rows}
    out = []

    def mark(ok):
        return "met" if ok else "NOT met"

    for drive in dict.fromkeys(r["drive"] for r in rows):
        rs = [r for r in rows if r["drive"] == drive]
        b1 = by.get((drive, "batch", "1"))
        if drive == "0708" and b1:
            out.append(f"{drive}: batch RMS with GNSS {100 * b1['rms_h_with_gnss_m']:.1f} cm (<= 2 cm): "
                       f"{mark(b1['rms_h_with_gnss_m'] <= 0.02)}")
        for st in dict.fromkeys(str(r["strategy"]) for r in rs):
            b, e = by.get((drive, "batch", st)), by.get((drive, "ekf", st))
            if b and e:
                pairs = [(x["max_m"], y["end_m"]) for x, y in zip(b["outages"], e["outages"])]
                n_ok = sum(bm <= 0.5 * fe for bm, fe in pairs)
                worst = max(pairs, key=lambda p: p[0] / p[1])
                # a filter end below the filter's own error with GNSS is inside the reference's
                # agreement with the fixes: the ratio then tells little (said, not excused)
                floor = e["rms_h_with_gnss_m"]
                below = [fe for _, fe in pairs if fe < floor]
                note = (f"; {len(below)} of the filter's ends below its own RMS with GNSS, {floor:.2f} m, against this "
                        "reference" if below else "")
                out.append(f"{drive} {st}: batch max <= filter end / 2 in {n_ok} of {len(pairs)} outages "
                           f"(worst {worst[0]:.2f} against {worst[1]:.2f} / 2{note}): {mark(n_ok == len(pairs))}")
        s1 = by.get((drive, "ekf", "1"))
        aided, need = (("nhc", 2.0) if drive == "0708" else ("nhc+wheels", 5.0))
        ea = by.get((drive, "ekf", aided))
        if s1 and ea:
            keep = [i for i, o in enumerate(s1["outages"]) if drive != "0708" or o["outage"].startswith("15 s")]
            m1 = float(np.mean([s1["outages"][i]["end_m"] for i in keep]))
            ma = float(np.mean([ea["outages"][i]["end_m"] for i in keep]))
            out.append(f"{drive}: filter {aided} against S1, mean end {m1:.2f} -> {ma:.2f} m, {m1 / ma:.1f}x "
                       f"(>= {need:g}x): {mark(m1 / ma >= need)}")
        shares = []
        for r in rs:
            sh = [r["sigma_shares_in_outages"][1]] + ([] if drive == "0708" else [r["sigma_shares"][1]])
            shares += [(r["mode"], str(r["strategy"]), x) for x in sh]
        inside = [x for x in shares if SIGMA_BAND[0] <= x[2] <= SIGMA_BAND[1]]
        out.append(f"{drive}: 2-sigma share in [{SIGMA_BAND[0]:.0%}, {SIGMA_BAND[1]:.0%}] in {len(inside)} of "
                   f"{len(shares)} ({', '.join(f'{100 * x[2]:.0f}' for x in shares)} %): "
                   f"{mark(len(inside) == len(shares))}")
        if drive == "0708":
            out.append(f"{drive}: speed " + ", ".join(f"{r['mode']} {r['strategy']} {r['x_realtime']:.0f}x" for r in rs)
                       + " real time")
    return out


def tables(rows) -> list[str]:
    """The markdown tables of docs/loose-and-constraints.md from the rows: per drive, mode and
    strategy the RMS with GNSS, the sigma shares, the real-time factor and each outage's
    end / max; for a reference on its own clock the same on the publisher's stamps."""
    def pct(xs):
        return " / ".join(f"{100 * x:.0f} %" for x in xs)

    out = []
    for drive in dict.fromkeys(r["drive"] for r in rows):
        rs = [r for r in rows if r["drive"] == drive]
        labels = [o["outage"] for o in rs[0]["outages"]]
        for clock in ("solutions", "publisher"):
            if clock == "publisher" and "publisher_clock" not in rs[0]:
                continue
            sub = [r if clock == "solutions" else {**r["publisher_clock"], "mode": r["mode"],
                                                    "strategy": r["strategy"]} for r in rs]
            rt = clock == "solutions"
            out += ["", f"{drive}" + (" (the reference on the publisher's stamps)" if not rt else ""),
                    "| mode | strategy | RMS with GNSS | 1σ / 2σ / 3σ with GNSS | in the outages |"
                    + (" x real time |" if rt else "") + "".join(f" {lb} |" for lb in labels),
                    "|---" * (5 + rt + len(labels)) + "|"]
            for r in sub:
                out.append(f"| {r['mode']} | {r['strategy']} | {100 * r['rms_h_with_gnss_m']:.1f} cm | "
                           f"{pct(r['sigma_shares'])} | {pct(r['sigma_shares_in_outages'])} |"
                           + (f" {r['x_realtime']:.0f} |" if rt else "")
                           + "".join(f" {o['end_m']:.2f} / {o['max_m']:.2f} |" for o in r["outages"]))
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--d0708", help="drive directory of `vehnav import gnss-imu` of gnss-imu-drive-0708")
    p.add_argument("--rav4", help="drive directory of `vehnav import comma2k19` of comma2k19-rav4-seg40")
    p.add_argument("--modes", default="ekf,incremental,batch")
    p.add_argument("--out", default="benchmarks/results/real_drives.json")
    p.add_argument("--plot", default=None, help="also write each drive's track with its outages (PNG)")
    p.add_argument("--no-rav4-pos", action="store_true", help="leave out the RAV4 run on its position fixes alone")
    p.add_argument("--no-time-offset", action="store_true",
                   help="run on drive.toml's [imu] time_offset_s (default: add the batch smoother's estimate first)")
    p.add_argument("--targets-of", metavar="JSON", help="only print the targets of a results file written earlier")
    p.add_argument("--tables-of", metavar="JSON", help="only print the markdown tables of a results file")
    a = p.parse_args(argv)
    if a.targets_of or a.tables_of:
        print("\n".join(targets(json.loads(Path(a.targets_of).read_text())) if a.targets_of else
                        tables(json.loads(Path(a.tables_of).read_text()))))
        return 0
    if a.plot:
        drives = [(n, r, pl) for n, r, pl in (("drive 0708", a.d0708, PLAN_0708), ("RAV4 segment", a.rav4, PLAN_RAV4))
                  if r]
        plot_tracks(drives, a.plot)
        print(f"wrote {a.plot}")
    modes = a.modes.split(",")
    rows = []
    if a.d0708:
        rows += run_drive("0708", a.d0708, PLAN_0708, modes, [1, "nhc"], "fixes", not a.no_time_offset)
    if a.rav4:
        rows += run_drive("rav4", a.rav4, PLAN_RAV4, modes, [1, "nhc", "nhc+wheels"], "truth", not a.no_time_offset)
        if not a.no_rav4_pos:
            rows += run_drive("rav4-pos", a.rav4, PLAN_RAV4, modes, [1, "nhc", "nhc+wheels"], "truth",
                              not a.no_time_offset, fix_velocity=False)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text(out, json.dumps(rows, indent=1))
    print(f"wrote {out}")
    lines = targets(rows)
    print("\nthe issue's targets:\n" + "\n".join(f"  {ln}" for ln in lines))
    write_text(out.with_suffix(".targets.txt"), "\n".join(lines) + "\n")
    print(f"wrote {out.with_suffix('.targets.txt')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
