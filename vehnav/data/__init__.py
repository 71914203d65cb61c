"""Data shipped with vehnav (so a fresh machine needs nothing else):

``rinex/brdc1820.10n``  a real GPS broadcast ephemeris day (2010-07-01), the simulator's constellation;
``rinex/07590920.05o``, ``30400920.05o`` (+ ``.05n``)  two real GPS stations ~3.3 km apart,
L1/C1/L2/P2, 30 s, 1 h: a real short baseline for the GNSS tests and the RTK check.
"""

from pathlib import Path

RINEX_DIR = Path(__file__).resolve().parent / "rinex"


def rinex_path(name: str) -> Path:
    """Path of a shipped RINEX file; FileNotFoundError naming the folder if it is absent."""
    p = RINEX_DIR / name
    if not p.is_file():
        raise FileNotFoundError(f"{p}: not shipped with vehnav (have: {', '.join(sorted(x.name for x in RINEX_DIR.iterdir()))})")
    return p
