"""RINEX 2.11 GPS observation writer (the simulator's rover.obs and base.obs).

Observation types ``L1 L2 C1 P1 P2 D1 D2 S1 S2``; each value F14.3 followed by the
loss-of-lock indicator (LLI, phases only, blank when 0) and the signal-strength indicator
(phases, 1-9 from the SNR); blanks where a satellite is not tracked. Epoch headers list
up to 12 satellites per line (continuation lines as the format requires). Navigation
files are not written: the simulator copies the real broadcast file it used.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vehnav import gpstime

OBS_TYPES = ("L1", "L2", "C1", "P1", "P2", "D1", "D2", "S1", "S2")
_FIELDS = ("l1_cyc", "l2_cyc", "c1_m", "p1_m", "p2_m", "d1_hz", "d2_hz", "snr1_dbhz", "snr2_dbhz")


def _hline(content: str, label: str) -> str:
    if len(content) > 60:
        raise ValueError(f"RINEX header content too long for {label!r}: {content!r}")
    return f"{content:<60s}{label:<20s}"


def _epoch_fields(t_gps_s: float):
    d = gpstime.datetime_from_t_gps_s(t_gps_s)
    sec = d.second + d.microsecond * 1e-6
    return d, sec


def write_obs(path: str | Path, t_gps_s, sats, obs: dict[str, np.ndarray], lli1, lli2, approx_r_e,
              marker: str, interval_s: float, receiver: str = "VEHNAV SIM", antenna_delta_hen_m=(0.0, 0.0, 0.0),
              comments: tuple[str, ...] = ()) -> Path:
    """Write GPS observations ``obs[name]`` (epoch x satellite, NaN = blank) as RINEX 2.11.

    ``obs`` keys are the project's quantity names (``l1_cyc c1_m ...``, see
    `vehnav.io.rinex`); ``sats`` are ids like ``"G05"``. Epochs with no satellite are skipped.
    """
    path = Path(path)
    t = np.asarray(t_gps_s, float)
    vals = np.stack([np.asarray(obs[f], float) for f in _FIELDS], axis=-1)  # (ne, ns, 9)
    lli = np.stack([np.asarray(lli1, int), np.asarray(lli2, int)], axis=-1)
    d0, s0 = _epoch_fields(t[0])
    created = gpstime.datetime_from_t_gps_s(t[0])
    h = [
        _hline(f"{2.11:9.2f}{'':11s}{'O':<20s}{'G':<20s}", "RINEX VERSION / TYPE"),
        _hline(f"{'vehnav.sim':<20s}{'vehnav':<20s}{created:%Y%m%d %H%M%S} GPS", "PGM / RUN BY / DATE"),
        *[_hline(c[:60], "COMMENT") for c in comments],
        _hline(marker[:60], "MARKER NAME"),
        _hline(f"{'vehnav':<20s}{'vehnav':<40s}", "OBSERVER / AGENCY"),
        _hline(f"{'SIM0001':<20s}{receiver[:20]:<20s}{'1.0':<20s}", "REC # / TYPE / VERS"),
        _hline(f"{'SIM0001':<20s}{'VEHNAV SIM':<20s}", "ANT # / TYPE"),
        _hline("".join(f"{x:14.4f}" for x in approx_r_e), "APPROX POSITION XYZ"),
        _hline("".join(f"{x:14.4f}" for x in antenna_delta_hen_m), "ANTENNA: DELTA H/E/N"),
        _hline(f"{1:6d}{1:6d}", "WAVELENGTH FACT L1/2"),
        _hline(f"{len(OBS_TYPES):6d}" + "".join(f"{'':4s}{o:>2s}" for o in OBS_TYPES), "# / TYPES OF OBSERV"),
        _hline(f"{interval_s:10.3f}", "INTERVAL"),
        _hline(f"{d0.year:6d}{d0.month:6d}{d0.day:6d}{d0.hour:6d}{d0.minute:6d}{s0:13.7f}{'':5s}GPS",
               "TIME OF FIRST OBS"),
        _hline("", "END OF HEADER"),
    ]
    out = ["\n".join(h)]
    have = np.isfinite(vals).any(axis=-1)
    # per (epoch, sat, type) field text, built column-wise: 14.3f value + LLI + SSI
    ne, ns, nt = vals.shape
    flat = vals.reshape(-1, nt)
    ssi = np.where(np.isfinite(vals[..., 7:9]), np.clip(np.nan_to_num(vals[..., 7:9]) // 6, 1, 9), 0).astype(int)
    ssi = ssi.reshape(-1, 2)
    lli_f = lli.reshape(-1, 2)
    cols = []
    for q in range(nt):
        v = flat[:, q]
        txt = [f"{x:14.3f}" if x == x else " " * 14 for x in v.tolist()]
        if q < 2:
            li = [str(a) if a else " " for a in lli_f[:, q].tolist()]
            si = [str(a) if a else " " for a in ssi[:, q].tolist()]
            txt = [a + b + c if a[-1] != " " else " " * 16 for a, b, c in zip(txt, li, si)]
        else:
            txt = [a + "  " for a in txt]
        cols.append(txt)
    rows = ["".join(f) for f in zip(*cols[:5])], ["".join(f) for f in zip(*cols[5:])]
    for k in range(t.size):
        js = np.flatnonzero(have[k])
        if js.size == 0:
            continue
        d, sec = _epoch_fields(t[k])
        ids = [sats[j] for j in js]
        head = f" {d.year % 100:02d} {d.month:2d} {d.day:2d} {d.hour:2d} {d.minute:2d}{sec:11.7f}  0{len(ids):3d}"
        lines = [head + "".join(ids[:12])]
        for i in range(12, len(ids), 12):
            lines.append(" " * 32 + "".join(ids[i:i + 12]))
        for j in js:
            r = k * ns + j
            lines.append(rows[0][r].rstrip())
            lines.append(rows[1][r].rstrip())
        out.append("\n".join(lines))
    path.write_text("\n".join(out) + "\n", encoding="ascii")
    return path
