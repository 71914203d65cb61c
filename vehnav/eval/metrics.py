"""Accuracy metrics of a `Solution` against a drive's `Truth`.

All errors are of the IMU point, expressed in the local ENU frame at the true position:
``e_n = R_n_e (r_est - r_true)``; horizontal error = ``hypot(e_E, e_N)`` [m].
Truth (100 Hz or more) is interpolated linearly to the solution's epochs; epochs outside
the truth's span are reported, not silently dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vehnav import frames
from vehnav.config import Outage
from vehnav.drive import Truth
from vehnav.solution import Solution

# The paper's Table 2: horizontal error [m] at the end of each 40 s outage, strategies 1-4.
PAPER_TABLE2_M = {
    1: (3.42, 1.20, 2.46, 2.32),
    2: (0.40, 0.45, 0.68, 0.16),
    3: (0.09, 0.40, 0.76, 0.30),
    4: (0.10, 0.36, 0.70, 0.40),
}
PAPER_TABLE2_AVG_M = {1: 2.35, 2: 0.42, 3: 0.39, 4: 0.39}
PAPER_TABLE2_IMPROVEMENT_PCT = {2: 82.1, 3: 83.4, 4: 83.4}


@dataclass(frozen=True)
class Errors:
    """Per-epoch errors of a solution at the epochs covered by truth."""

    t_gps_s: np.ndarray          # (n,)
    enu_m: np.ndarray            # (n, 3) position error in ENU
    horizontal_m: np.ndarray     # (n,)
    sigma_enu_m: np.ndarray | None  # (n, 3) the solution's own 1-sigma, if it has one
    n_outside_truth: int         # solution epochs with no truth around them (not evaluated)


def interpolate_truth_position(truth: Truth, t_gps_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mask of epochs inside the truth span, truth positions at those epochs) by linear interpolation."""
    t = np.asarray(t_gps_s, dtype=float)
    inside = (t >= truth.t_gps_s[0]) & (t <= truth.t_gps_s[-1])
    ti = t[inside]
    r = np.column_stack([np.interp(ti, truth.t_gps_s, truth.r_e[:, j]) for j in range(3)])
    return inside, r


def position_errors(sol: Solution, truth: Truth) -> Errors:
    inside, r_true = interpolate_truth_position(truth, sol.t_gps_s)
    llh = frames.ecef_to_llh(r_true)
    R_e_n = frames.R_e_n(llh[:, 0], llh[:, 1])
    d_e = sol.r_e[inside] - r_true
    enu = np.einsum("nji,nj->ni", R_e_n, d_e)
    sig = None if sol.sigma_pos_enu_m is None else sol.sigma_pos_enu_m[inside]
    return Errors(sol.t_gps_s[inside], enu, np.hypot(enu[:, 0], enu[:, 1]), sig, int((~inside).sum()))


def antenna_errors_vs_fixes(sol: Solution, fixes, lever_b) -> Errors:
    """Errors of the solution's antenna (``r + R_e_b lever_b``) against position fixes
    (`vehnav.drive.GnssFixStream`; a real drive's reference when it has no truth: drive
    0708's RTK fixes), in ENU at the fix. A dense solution (rows < 0.1 s apart: the
    filter's 20 Hz) is interpolated linearly to each fix inside its span (1 mm at 3 m/s^2);
    a graph's rows only where a fix is within 0.1 s, moved to it by the row's velocity
    (``v dt``; the rows are on the fixes, or off them by an estimated IMU time offset, or on
    a 1-Hz grid inside outages). ``t_gps_s`` are the fix times (dense) or the rows' (graph);
    ``n_outside_truth`` counts the rows with no fix around them."""
    ant = sol.r_e + np.einsum("nij,j->ni", sol.R_e_b, np.asarray(lever_b, float))
    ft, st = fixes.t_gps_s, sol.t_gps_s
    if np.median(np.diff(st)) < 0.1:
        ok = (ft >= st[0]) & (ft <= st[-1])
        t = ft[ok]
        pos = np.column_stack([np.interp(t, st, ant[:, j]) for j in range(3)])
        sig = None if sol.sigma_pos_enu_m is None else np.column_stack(
            [np.interp(t, st, sol.sigma_pos_enu_m[:, j]) for j in range(3)])
        r_fix = fixes.r_e[ok]
        n_out = int(np.sum((st < ft[0]) | (st > ft[-1])))
    else:
        i = np.clip(np.searchsorted(ft, st), 1, ft.size - 1)
        i = np.where(np.abs(ft[i - 1] - st) < np.abs(ft[i] - st), i - 1, i)
        dt = ft[i] - st
        ok = np.abs(dt) < 0.1      # a row moved by v dt: a dt^2 / 2 < 5 mm at 1 m/s^2
        t, r_fix = st[ok], fixes.r_e[i[ok]]
        sig = None if sol.sigma_pos_enu_m is None else sol.sigma_pos_enu_m[ok]
        pos = ant[ok] + sol.v_e[ok] * dt[ok, None]
        n_out = int((~ok).sum())
    llh = frames.ecef_to_llh(r_fix)
    enu = np.einsum("nji,nj->ni", frames.R_e_n(llh[:, 0], llh[:, 1]), pos - r_fix)
    return Errors(t, enu, np.hypot(enu[:, 0], enu[:, 1]), sig, n_out)


def in_any_outage(t_gps_s: np.ndarray, outages: tuple[Outage, ...] | list[Outage]) -> np.ndarray:
    """Epochs the evaluation counts as inside an outage, ``(start, end]``: the epoch at ``end``
    is the last one before GNSS returns (the estimators drop GNSS on ``[start, end)``,
    `vehnav.gnss.frontend.outage_mask`)."""
    m = np.zeros(np.shape(t_gps_s), dtype=bool)
    for o in outages:
        m |= (t_gps_s > o.start_gps_s) & (t_gps_s <= o.end_gps_s)
    return m


@dataclass(frozen=True)
class OutageResult:
    label: str
    start_gps_s: float
    end_gps_s: float
    end_error_m: float       # horizontal error at the last solution epoch before the outage ends
    max_error_m: float       # maximum horizontal error inside the outage
    t_end_used_gps_s: float  # the epoch taken as "end"
    end_norm_sq: float | None = None   # at that epoch: mean of (e_E / sigma_E)^2 and (e_N / sigma_N)^2


def outage_results(err: Errors, outages, max_gap_s: float = 1.5) -> list[OutageResult]:
    """Table 2 metric per outage: horizontal error at its end, and the maximum inside it.

    The end epoch is the last solution epoch strictly before the outage's end time: at the
    end time itself an estimator may already have used the returning GNSS. If that epoch
    is more than ``max_gap_s`` earlier (the solution does not cover the outage), a
    ValueError says so. With 1 Hz nodes the end epoch is 1 s before the end.
    """
    out = []
    for o in outages:
        inside = (err.t_gps_s > o.start_gps_s) & (err.t_gps_s < o.end_gps_s - 1e-6)
        if not inside.any():
            raise ValueError(f"outage {o.label or o.start_gps_s}: the solution has no epoch inside "
                             f"{o.start_gps_s:.3f} .. {o.end_gps_s:.3f} GPS s")
        idx = np.nonzero(inside)[0]
        k = idx[-1]
        if o.end_gps_s - err.t_gps_s[k] > max_gap_s:
            raise ValueError(f"outage {o.label}: last solution epoch {err.t_gps_s[k]:.3f} is "
                             f"{o.end_gps_s - err.t_gps_s[k]:.2f} s before the outage end")
        norm_sq = None
        if err.sigma_enu_m is not None:
            norm_sq = float(np.mean((err.enu_m[k, :2] / err.sigma_enu_m[k, :2]) ** 2))
        out.append(OutageResult(o.label, o.start_gps_s, o.end_gps_s, float(err.horizontal_m[k]),
                                float(err.horizontal_m[idx].max()), float(err.t_gps_s[k]), norm_sq))
    return out


@dataclass(frozen=True)
class Summary:
    rms_horizontal_with_gnss_m: float   # outside outages and their recovery time
    rms_3d_with_gnss_m: float
    nees_per_axis: tuple[float, float, float] | None   # mean (e_i / sigma_i)^2 outside outages, E N U
    n_epochs: int
    n_outside_truth: int
    outages: list[OutageResult]


def summarize(sol: Solution, truth: Truth, outages, *, skip_start_s: float = 0.0, recovery_s: float = 0.0) -> Summary:
    """Errors with GNSS (outside the outage windows, minus ``recovery_s`` after each and the
    first ``skip_start_s`` of the drive) and the per-outage Table 2 metrics."""
    return summarize_errors(position_errors(sol, truth), outages, skip_start_s=skip_start_s, recovery_s=recovery_s)


def summarize_errors(err: Errors, outages, *, skip_start_s: float = 0.0, recovery_s: float = 0.0) -> Summary:
    """`summarize` of errors already computed (against truth, `position_errors`, or against
    a real drive's fixes, `antenna_errors_vs_fixes`)."""
    t = err.t_gps_s
    excluded = in_any_outage(t, outages) | (t < t[0] + skip_start_s)
    for o in outages:
        excluded |= (t > o.end_gps_s) & (t <= o.end_gps_s + recovery_s)
    keep = ~excluded
    if not keep.any():
        raise ValueError("no epoch with GNSS left to evaluate")
    e = err.enu_m[keep]
    nees = None
    if err.sigma_enu_m is not None:
        s = err.sigma_enu_m[keep]
        nees = tuple(float(x) for x in np.mean((e / s) ** 2, axis=0))
    return Summary(float(np.sqrt(np.mean(err.horizontal_m[keep] ** 2))), float(np.sqrt(np.mean(np.sum(e**2, axis=1)))),
                   nees, int(t.size), err.n_outside_truth, outage_results(err, outages) if outages else [])


def table2_markdown(end_errors_m: dict[int, list[float]], title: str = "vehnav", with_paper: bool = True,
                    max_errors_m: dict[int, list[float]] | None = None) -> str:
    """The paper's Table 2 layout: rows = outages, columns = strategies, then the average and
    the % improvement over strategy 1; the paper's published values beside ours."""
    strategies = sorted(end_errors_m)
    n_out = max(len(v) for v in end_errors_m.values())
    head = "| outage | " + " | ".join(f"S{s} {title}" + (f" | S{s} paper" if with_paper else "") for s in strategies) + " |"
    sep = "|---" * (1 + len(strategies) * (2 if with_paper else 1)) + "|"
    rows = [head, sep]

    def cell(v):
        return "—" if v is None or not np.isfinite(v) else f"{v:.2f}"

    for i in range(n_out):
        cells = []
        for s in strategies:
            v = end_errors_m[s][i] if i < len(end_errors_m[s]) else None
            if max_errors_m is not None and v is not None:
                cells.append(f"{cell(v)} (max {cell(max_errors_m[s][i])})")
            else:
                cells.append(cell(v))
            if with_paper:
                cells.append(cell(PAPER_TABLE2_M.get(s, (None,) * 4)[i] if i < 4 else None))
        rows.append(f"| {i + 1} | " + " | ".join(cells) + " |")
    avg = {s: float(np.mean(end_errors_m[s])) for s in strategies}
    full = n_out == 4
    # the paper's average over the same outages as ours (its published figures when all four)
    paper_avg = {s: (PAPER_TABLE2_AVG_M[s] if full else float(np.mean(PAPER_TABLE2_M[s][:n_out])))
                 for s in strategies if s in PAPER_TABLE2_M}
    cells = []
    for s in strategies:
        cells.append(cell(avg[s]))
        if with_paper:
            cells.append(cell(paper_avg.get(s)))
    label = "average" if full else f"average of outage{'s' if n_out > 1 else ''} 1{'-' + str(n_out) if n_out > 1 else ''}"
    rows.append(f"| {label} | " + " | ".join(cells) + " |")
    if 1 in avg:
        cells = []
        for s in strategies:
            cells.append("—" if s == 1 else f"{100.0 * (1.0 - avg[s] / avg[1]):.1f}")
            if with_paper:
                if s == 1 or s not in paper_avg:
                    cells.append("—")
                else:
                    pct = PAPER_TABLE2_IMPROVEMENT_PCT[s] if full else 100.0 * (1.0 - paper_avg[s] / paper_avg[1])
                    cells.append(f"{pct:.1f}")
        rows.append("| [%] over S1 | " + " | ".join(cells) + " |")
    return "\n".join(rows)
