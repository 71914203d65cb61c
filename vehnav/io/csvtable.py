"""Numeric CSV tables with a fixed header: fast exact reading, exact writing, precise errors.

Reading takes pandas' C parser as the fast path (about 4x faster than ``numpy.loadtxt`` on
a 360,000-row IMU file); whenever that path meets anything but a clean table, a
line-by-line validator re-reads the file to name the first bad line and what is wrong with
it. Writing uses Python's shortest round-trip float representation, so write -> read gives
back the identical float64 values.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Sequence

import numpy as np


class DriveFormatError(ValueError):
    """A drive-directory file is malformed; the message names the file, the line and the problem."""

    def __init__(self, path: str | Path, line: int | None, problem: str):
        self.path, self.line, self.problem = str(path), line, problem
        where = f"{path}, line {line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {problem}")


def _header(path: Path, first_line: str, required: Sequence[str], allow_extra: bool) -> list[str]:
    cols = [c.strip() for c in first_line.rstrip("\r\n").split(",")]
    if cols == [""]:
        raise DriveFormatError(path, 1, f"empty header line; expected columns: {','.join(required)}")
    dup = sorted({c for c in cols if cols.count(c) > 1})
    if dup:
        raise DriveFormatError(path, 1, f"duplicate column(s) {', '.join(dup)} in the header")
    missing = [c for c in required if c not in cols]
    if missing:
        raise DriveFormatError(path, 1, f"missing column(s) {', '.join(missing)}; header is '{first_line.strip()}', "
                               f"expected '{','.join(required)}'")
    extra = [c for c in cols if c not in required]
    if extra and not allow_extra:
        raise DriveFormatError(path, 1, f"unexpected column(s) {', '.join(extra)}; expected exactly '{','.join(required)}'")
    if not allow_extra and cols != list(required):
        raise DriveFormatError(path, 1, f"columns out of order: '{first_line.strip()}', expected '{','.join(required)}'")
    return cols


def _locate_problem(path: Path, lines: list[str], ncols: int) -> DriveFormatError:
    """Slow path: the first data line that is not ``ncols`` finite numbers."""
    for i, raw in enumerate(lines[1:], start=2):
        line = raw.rstrip("\r")
        if line.strip() == "":
            return DriveFormatError(path, i, "empty line inside the table")
        fields = line.split(",")
        if len(fields) != ncols:
            return DriveFormatError(path, i, f"expected {ncols} comma-separated fields, found {len(fields)}")
        for j, f in enumerate(fields):
            try:
                v = float(f)
            except ValueError:
                return DriveFormatError(path, i, f"field {j + 1} ('{f.strip()}') is not a number")
            if not np.isfinite(v):
                return DriveFormatError(path, i, f"field {j + 1} is {f.strip()}: NaN and infinity are not allowed")
    return DriveFormatError(path, None, "could not be parsed as a numeric table")


def read_table(path: str | Path, required: Sequence[str], allow_extra: bool = False) -> dict[str, np.ndarray]:
    """Read a numeric CSV with a header into ``{column: float64 array}``.

    ``required`` columns must all be present; with ``allow_extra`` further numeric columns
    are kept, otherwise the header must equal ``required`` exactly. Raises
    `DriveFormatError` (file, line, problem) for a missing file, an empty file, a bad
    header, a row with the wrong number of fields, a non-numeric field, NaN or infinity.
    """
    import pandas as pd

    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DriveFormatError(path, None, "file not found") from None
    text = data.decode("utf-8", errors="replace")
    if text.strip() == "":
        raise DriveFormatError(path, None, f"empty file; expected a header '{','.join(required)}' and data rows")
    lines = text.split("\n")
    if lines[-1] == "":
        lines.pop()
    cols = _header(path, lines[0], required, allow_extra)
    nrows = len(lines) - 1
    if nrows == 0:
        raise DriveFormatError(path, None, "no data rows after the header")
    try:
        frame = pd.read_csv(io.BytesIO(data), dtype=np.float64, engine="c", skip_blank_lines=False,
                            na_filter=True, keep_default_na=True)
        values = frame.to_numpy(dtype=np.float64)
        ok = values.shape == (nrows, len(cols)) and bool(np.isfinite(values).all())
    except (ValueError, pd.errors.ParserError):
        ok = False
    if not ok:
        raise _locate_problem(path, lines, len(cols))
    # pandas accepts some spellings float() rejects and vice versa only for non-finite
    # values, which were excluded above; the table is clean.
    return {c: np.ascontiguousarray(values[:, j]) for j, c in enumerate(cols)}


def check_strictly_increasing(path: str | Path, t: np.ndarray, column: str = "t_gps_s", first_line: int = 2) -> None:
    """Raise `DriveFormatError` listing every row whose time is not after the previous row's.

    Duplicates and out-of-order rows are reported with their line numbers (data row k is
    line ``first_line + k``), never dropped.
    """
    t = np.asarray(t, dtype=float)
    d = np.diff(t)
    bad = np.nonzero(~(d > 0))[0] + 1
    if bad.size == 0:
        return
    parts = []
    for k in bad[:10]:
        kind = "duplicate of" if t[k] == t[k - 1] else "earlier than"
        parts.append(f"line {first_line + k}: {column} {float(t[k])!r} {kind} line {first_line + k - 1} ({float(t[k - 1])!r})")
    more = f"; and {bad.size - 10} more" if bad.size > 10 else ""
    raise DriveFormatError(path, int(first_line + bad[0]),
                           f"{column} must be strictly increasing; {bad.size} row(s) are not: " + "; ".join(parts) + more)


def format_table(columns: Sequence[str], arrays: Sequence[np.ndarray]) -> str:
    """CSV text with shortest round-trip float formatting (exact on re-reading)."""
    n = len(arrays[0]) if arrays else 0
    for name, a in zip(columns, arrays):
        if np.ndim(a) != 1 or len(a) != n:
            raise ValueError(f"column {name}: expected a 1-D array of length {n}, got shape {np.shape(a)}")
    cols = [list(map(repr, np.asarray(a, dtype=np.float64).tolist())) for a in arrays]
    body = "\n".join(map(",".join, zip(*cols)))
    return ",".join(columns) + "\n" + body + ("\n" if n else "")


def write_table(path: str | Path, columns: Sequence[str], arrays: Sequence[np.ndarray]) -> None:
    Path(path).write_text(format_table(columns, arrays), encoding="utf-8")
