"""RINEX 2.xx GPS navigation records read without georinex: its result, without its import.

Once observations are parsed by `vehnav.io.rinex_obs2`, georinex is needed only for the
navigation file, and importing it (with xarray and pandas) costs ~0.6 s of CPU — more
than reading, SPP, slip detection and DD formation of a 30-min drive together. A RINEX 2
GPS nav file is a few hundred 8-line records, so ``read_nav2_grid`` repeats georinex's
``rinexnav2`` algorithm in plain Python: the epoch/ToC line by its ``_timenav`` formula,
each record as the text ``line1[22:79] + lines2-8[3:79]`` with ``D`` exponents turned into
``E``, cut into 19-character ``float`` fields in the order of its field list (a short
record fills fewer fields, as there), one grid (ToC x satellite) with NaN elsewhere, and a
satellite with two records at the same ToC left out entirely (logged, as georinex does).

``None`` — and georinex reads the file, its errors translated by
`vehnav.io.rinex.read_nav_dataset` as before — for anything else: RINEX 3, a record line
whose date georinex could not read, a field that is not a number, a header line holding
"END OF HEADER" early. Hand-written because no library but georinex reads RINEX 2 nav;
``tests/io/test_rinex_nav2.py`` checks it against georinex on every nav file the project has.
"""

from __future__ import annotations

import logging
from datetime import datetime

import numpy as np

from vehnav.io.rinex_obs2 import LabelledGrid

log = logging.getLogger(__name__)

# georinex's names of the 29 broadcast fields of a GPS record, in file order
FIELDS = ("SVclockBias", "SVclockDrift", "SVclockDriftRate", "IODE", "Crs", "DeltaN", "M0",
          "Cuc", "Eccentricity", "Cus", "sqrtA", "Toe", "Cic", "Omega0", "Cis", "Io", "Crc",
          "omega", "OmegaDot", "IDOT", "CodesL2", "GPSWeek", "L2Pflag", "SVacc", "health",
          "TGD", "IODC", "TransTime", "FitIntvl")
_LF = 19                      # characters per field (D19.12)


def _toc(ln: str) -> datetime:
    """georinex's ``_timenav`` (nav2.py): 2-digit year pivot 80."""
    year = int(ln[3:5])
    if 80 <= year <= 99:
        year += 1900
    elif year < 80:
        year += 2000
    else:
        raise ValueError(f"unknown year format {year}")
    return datetime(year=year, month=int(ln[6:8]), day=int(ln[9:11]), hour=int(ln[12:14]),
                    minute=int(ln[15:17]), second=int(float(ln[17:20])),
                    microsecond=int(float(ln[17:22]) % 1 * 1000000))


def read_nav2_grid(path, lines: list[str], end: int) -> LabelledGrid | None:
    """GPS records of a RINEX 2 nav file as georinex's ``load(path, use="G")`` returns them;
    ``None`` outside the plain case (module docstring). ``lines``: the file's lines (already
    structure-checked: 8-line records), ``end``: index of END OF HEADER."""
    if not (2.0 <= float(lines[0][:9]) < 3.0) or str(path).endswith(".nc"):
        return None
    if any("END OF HEADER" in ln for ln in lines[:end]):
        return None
    svs, times, raws = [], [], []
    i, n = end + 1, len(lines)
    while i < n:
        ln = lines[i]
        if not ln.strip():
            i += 1
            continue
        try:
            toc = _toc(ln)
        except Exception:      # noqa: BLE001 (georinex would skip or fail: let it)
            return None
        if i + 8 > n:
            return None
        svs.append(f"G{ln[:2]}".replace(" ", "0"))
        times.append(toc)
        raws.append((ln[22:79] + "".join(lines[i + r][3:79] for r in range(1, 8))).replace("D", "E"))
        i += 8
    if not svs:
        return None
    svu = sorted(set(svs))
    t = np.array(times, dtype="datetime64[ns]")
    tu = np.unique(t)
    data = np.full((len(FIELDS), tu.size, len(svu)), np.nan)
    sv_a = np.array(svs)
    for j, sv in enumerate(svu):
        rows = np.flatnonzero(sv_a == sv)
        if np.unique(t[rows]).size != rows.size:
            log.warning("%s: duplicate times detected, skipping SV %s", path, sv)
            continue
        for r in rows:
            raw = raws[r]
            try:
                vec = [float(raw[k * _LF:(k + 1) * _LF]) for k in range(min(len(FIELDS), len(raw) // _LF))]
            except ValueError:
                return None
            data[:len(vec), np.searchsorted(tu, t[r]), j] = vec
    return LabelledGrid(tu, np.array(svu), {f: data[k] for k, f in enumerate(FIELDS)}, {})
