"""One-off diagnostics of the real drives behind docs/importers.md and docs/loose-and-constraints.md.

    python studies/real_drive_diagnostics.py lags RAV4_DIR
    python studies/real_drive_diagnostics.py perturb D0708_DIR MODE STRATEGY SPEC [SPEC ...]
    python studies/real_drive_diagnostics.py outages DRIVE_DIR
    python studies/real_drive_diagnostics.py drift RAV4_DIR [MODES]

``lags``: on a `vehnav import comma2k19` drive, the time lags between its clocks: the fixes
against the reference (`vehnav.io.importers.reference_clock`, publisher's stamps), the u-blox
speed against the reference's speed, the u-blox position-differenced speed against its own
speed, and the IMU's forward specific force (its stamps as logged, without ``[imu]
time_offset_s``) against the time derivative of both speeds
(least squares over a 5-ms lag grid; with 0.3-s and 1-s smoothing, to show how little the
last pair is determined); then the wheel speeds' lag against the fixes
(`vehnav.io.importers.speed_lag`, the importer's fit) over the whole drive, its thirds and
per axle, and the mean fix-minus-reference offset (east, north) on the fixes' clock.

``outages``: the benchmark's outage windows of a drive (0708 or, with wheels.csv, the RAV4)
with the fixes' speed and the course change over each (from the fixes' velocity).

``drift``: the RAV4 with the benchmark's outage, per mode (default ekf,incremental,batch)
and strategy: the error's drift inside the outage (the error minus its value at the
outage's first row) against the sigma's growth, ``sqrt(sigma(t)^2 - sigma(t0)^2)`` per
axis, and the share of rows inside its 1/2/3-sigma ellipses -- sigma's honesty with the
error the reference shares with the fixes taken out (approximately: the drift and the
start error are treated as uncorrelated).

``perturb``: drive 0708 with the benchmark's outages and its time offset (as
`benchmarks/real_drives.py`), solved once per SPEC: ``lever:L`` (the constraint point
``L`` m forward of the IMU, ``[vehicle] nhc_lever_b_m``), ``ant:x,y,z`` (the IMU -> antenna
lever arm in b, ``[gnss] antenna_lever_b_m``), ``dt:s`` (the IMU stamps moved by ``s``
beyond the bench's time offset), ``aJ:s`` / ``gJ:s`` (accelerometer /
gyro axis J of b scaled by 1 + s), ``none``; prints each outage's end / max against the
RTK fixes (and, for the filter, the mean NIS/dof of its fix innovations with GNSS). Nothing
here is used by an estimator: these are the checks the docs quote.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import vehnav  # noqa: E402
from real_drives import PLAN_0708, PLAN_RAV4, _metrics, _with_outages, _with_time_offset  # noqa: E402
from vehnav.config import VehicleSpec  # noqa: E402
from vehnav.eval.metrics import antenna_errors_vs_fixes, position_errors  # noqa: E402
from vehnav.io.drive_dir import read_drive, read_truth, time_offsets  # noqa: E402
from vehnav import frames  # noqa: E402
from vehnav.io.importers.reference_clock import fit_clock_offset  # noqa: E402
from vehnav.io.importers.speed_lag import fit_speed_lag  # noqa: E402
from vehnav.strategies import parse  # noqa: E402

GRID_S = 0.01
LAGS_S = np.arange(-0.4, 0.4001, 0.005)


def _best_lag(ta, xa, tb, xb, t):
    """The lag d minimizing mean((xa(t) - xb(t + d))^2) after removing each mean."""
    a = np.interp(t, ta, xa)
    cost = [np.mean(((a - a.mean()) - (b - b.mean())) ** 2) for b in (np.interp(t + d, tb, xb) for d in LAGS_S)]
    return float(LAGS_S[int(np.argmin(cost))])


def _smoothed_rate(t, x, width_s=1.0):
    g = np.arange(t[0], t[-1], GRID_S)
    k = int(width_s / GRID_S)
    xs = np.convolve(np.interp(g, t, x), np.ones(k) / k, "same")
    return g, np.gradient(xs, g)


def lags(root: Path) -> None:
    d = read_drive(root, with_truth=False)
    tr = read_truth(root / d.config.files.truth)                    # the publisher's stamps
    fx = d.gnss_fix
    if fx.vel_enu_mps is None:
        raise SystemExit(f"{root}: gnss_fix.csv has no velocity (import with [ublox] velocity = true)")
    fit = fit_clock_offset(fx.t_gps_s, fx.r_e, tr.t_gps_s, tr.r_e, tr.v_e)
    print(f"fixes match the reference {fit.delta_s:+.3f} s later (RMS {fit.rms_before_m:.2f} -> {fit.rms_after_m:.2f} m)")
    sp_fix = np.hypot(fx.vel_enu_mps[:, 0], fx.vel_enu_mps[:, 1])
    sp_ref = np.linalg.norm(tr.v_e, axis=1)
    t = np.arange(max(fx.t_gps_s[0], tr.t_gps_s[0]) + 2, min(fx.t_gps_s[-1], tr.t_gps_s[-1]) - 2, GRID_S)
    print(f"u-blox speed(t + d) = reference speed(t): d = {_best_lag(tr.t_gps_s, sp_ref, fx.t_gps_s, sp_fix, t):+.3f} s")
    tm = 0.5 * (fx.t_gps_s[1:] + fx.t_gps_s[:-1])
    sp_pos = np.linalg.norm(np.diff(fx.r_e, axis=0), axis=1) / np.diff(fx.t_gps_s)
    print(f"u-blox speed(t + d) = its position-differenced speed(t): d = {_best_lag(tm, sp_pos, fx.t_gps_s, sp_fix, t):+.3f} s")
    logged = time_offsets(d.config)                                 # drive.toml's offsets, undone below
    ti = d.imu.t_gps_s - logged["imu"]                              # the IMU as logged (boot clock)
    gi = np.arange(ti[0], ti[-1], GRID_S)
    for width in (0.3, 1.0):                                       # smoothing of both sides [s]
        k = int(width / GRID_S)
        fi = np.convolve(np.interp(gi, ti, d.imu.acc_mps2[:, 1]), np.ones(k) / k, "same")   # b: Y forward
        for name, (ts, sp) in {"reference": (tr.t_gps_s, sp_ref), "u-blox": (fx.t_gps_s, sp_fix)}.items():
            gr, dv = _smoothed_rate(ts, sp, width)
            tt = t[(t > gr[0] + 1) & (t < gr[-1] - 1) & (t > gi[0] + 1) & (t < gi[-1] - 1)]
            print(f"d({name} speed)/dt(t + d) = IMU forward specific force(t), {width:g}-s smoothing: "
                  f"d = {_best_lag(gi, fi, gr, dv, tt):+.3f} s")


    w = d.wheels
    t_w = w.t_gps_s - logged["wheels"]                              # wheels.csv as logged
    t0 = fx.t_gps_s[0]
    for name, cols in (("four wheels", [0, 1, 2, 3]), ("rear axle", [2, 3]), ("front axle", [0, 1])):
        v = w.speed_mps[:, cols].mean(axis=1)
        parts = []
        for lo, hi in ((0, 20), (20, 40), (40, 60)):
            m = (fx.t_gps_s >= t0 + lo) & (fx.t_gps_s < t0 + hi)
            parts.append(f"{fit_speed_lag(t_w, v, fx.t_gps_s[m], fx.r_e[m]).lag_s:+.3f}")
        f = fit_speed_lag(t_w, v, fx.t_gps_s, fx.r_e)
        print(f"wheel speeds ({name}) match the fixes' speed {f.lag_s:+.3f} +- {f.sigma_s:.3f} s later "
              f"(thirds {' '.join(parts)} s)")
    ref = np.column_stack([np.interp(fx.t_gps_s + fit.delta_s, tr.t_gps_s, tr.r_e[:, j]) for j in range(3)])
    llh = frames.ecef_to_llh(ref[0])
    d_n = (fx.r_e - ref) @ frames.R_e_n(llh[0], llh[1])
    print(f"fixes minus reference on the fixes' clock: mean east {d_n[:, 0].mean():+.2f} m, north "
          f"{d_n[:, 1].mean():+.2f} m")


def outages(root: Path) -> None:
    d = read_drive(root, with_truth=False)
    plan = PLAN_RAV4 if d.wheels is not None else PLAN_0708
    fx = d.gnss_fix
    t = fx.t_gps_s - d.imu.t_gps_s[0]
    course = np.unwrap(np.arctan2(fx.vel_enu_mps[:, 0], fx.vel_enu_mps[:, 1]))
    speed = np.hypot(fx.vel_enu_mps[:, 0], fx.vel_enu_mps[:, 1])
    for a, n in plan:
        m = (t >= a) & (t < a + n)
        turn = np.degrees(course[m] - course[m][0])
        print(f"{n} s at +{a} s: speed {speed[m].min():.1f}-{speed[m].max():.1f} m/s, course change "
              f"{turn[-1]:+.0f} deg (range {turn.min():+.0f} .. {turn.max():+.0f})")


def drift(root: Path, modes: str) -> None:
    full = read_drive(root, with_truth=True)
    base = _with_outages(dataclasses.replace(full, truth=None), PLAN_RAV4)
    (o,) = base.config.outages
    for mode in modes.split(","):
        for st in (1, "nhc", "nhc+wheels"):
            e = position_errors(vehnav.solve(base, mode, st).solution, full.truth)
            inside = np.flatnonzero((e.t_gps_s >= o.start_gps_s) & (e.t_gps_s < o.end_gps_s))
            de = e.enu_m[inside, :2] - e.enu_m[inside[0], :2]
            s2 = e.sigma_enu_m[inside, :2] ** 2 - e.sigma_enu_m[inside[0], :2] ** 2
            ok = np.all(s2 > 0, axis=1)
            q = np.sum(de[ok] ** 2 / s2[ok], axis=1)
            print(f"{mode:11s} {str(st):10s} drift at the end {np.hypot(*de[-1]):.2f} m (E {de[-1, 0]:+.2f}, N "
                  f"{de[-1, 1]:+.2f}), sigma's growth E {np.sqrt(max(s2[-1, 0], 0)):.2f} N "
                  f"{np.sqrt(max(s2[-1, 1], 0)):.2f} m (sigma at the start {e.sigma_enu_m[inside[0], 0]:.2f} m); "
                  f"drift inside 1/2/3 sigma {' '.join(f'{100 * np.mean(q <= k * k):.0f}%' for k in (1, 2, 3))} "
                  f"({ok.sum()} rows)", flush=True)


def perturb(root: Path, mode: str, strategy: str, specs) -> None:
    full = read_drive(root, with_truth=False)
    base, _ = _with_time_offset(_with_outages(full, PLAN_0708), "0708")
    for spec in specs:
        d = base
        if spec.startswith("lever:"):
            v = d.config.vehicle or VehicleSpec()
            lever = (0.0, float(spec.split(":")[1]), 0.0)
            d = dataclasses.replace(d, config=dataclasses.replace(d.config, vehicle=dataclasses.replace(v, nhc_lever_b_m=lever)))
        elif spec.startswith("dt:"):          # the IMU stamps moved by dt [s] beyond the bench's offset
            d = d.with_imu_time_offset(float(spec.split(":")[1]))
        elif spec.startswith("ant:"):         # the IMU -> antenna lever arm [x, y, z] in b [m]
            lever = tuple(float(x) for x in spec.split(":")[1].split(","))
            d = dataclasses.replace(d, config=dataclasses.replace(
                d.config, gnss=dataclasses.replace(d.config.gnss, antenna_lever_b_m=lever)))
        elif spec != "none":
            axis, s = spec.split(":")
            acc, gyro = d.imu.acc_mps2.copy(), d.imu.gyro_radps.copy()
            (acc if axis[0] == "a" else gyro)[:, int(axis[1])] *= 1.0 + float(s)
            d = dataclasses.replace(d, imu=dataclasses.replace(d.imu, acc_mps2=acc, gyro_radps=gyro))
        res = vehnav.solve(d, mode, parse(strategy))
        e = antenna_errors_vs_fixes(res.solution, full.gnss_fix, d.config.gnss.antenna_lever_b_m)
        m = _metrics(e.t_gps_s, e.enu_m, e.sigma_enu_m, d.config.outages)
        nis = res.info.get("nis_per_dof") or {}                  # the filter's fix innovations, NIS / dof
        nis_txt = "".join(f"NIS/dof {k} {v['mean']:.3f} " for k, v in nis.items() if isinstance(v, dict) and "mean" in v)
        print(f"{spec:10s} {mode} {strategy}: {nis_txt}RMS with GNSS {100 * m['rms_h_with_gnss_m']:.2f} cm; "
              + " ".join(f"{r['end_m']:.2f}/{r['max_m']:.2f}" for r in m["outages"]),
              flush=True)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) >= 2 and argv[0] == "lags":
        lags(Path(argv[1]))
    elif len(argv) >= 2 and argv[0] == "drift":
        drift(Path(argv[1]), argv[2] if len(argv) > 2 else "ekf,incremental,batch")
    elif len(argv) >= 2 and argv[0] == "outages":
        outages(Path(argv[1]))
    elif len(argv) >= 5 and argv[0] == "perturb":
        perturb(Path(argv[1]), argv[2], argv[3], argv[4:])
    else:
        raise SystemExit(__doc__)
    return 0


if __name__ == "__main__":
    sys.exit(main())
