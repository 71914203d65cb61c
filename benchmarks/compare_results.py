"""Compare two ``vehnav bench`` results.json files value by value, timing aside.

A refactor that changes no number must leave every accuracy value of the bench the same:
end-of-outage and in-outage errors, RMS with GNSS, NEES, calibration z-scores, the
incremental/batch criteria. Run times and real-time factors are left out (they depend on
the machine's load). Prints how many values were compared and every difference; exit
status 1 when any value differs (target: none).

    python benchmarks/compare_results.py BEFORE/results.json AFTER/results.json

BEFORE from an older commit: check out a worktree and run the bench from a directory that
is *not* a checkout, or ``python -m`` puts the current directory's ``vehnav`` first on
``sys.path``, ahead of ``PYTHONPATH``, and both runs are of the new code::

    git worktree add /tmp/old REV
    (cd /tmp && PYTHONPATH=/tmp/old python -m vehnav.cli bench --seeds 1 --duration-s 300 --out /tmp/before -q)
    (cd /tmp && PYTHONPATH=/tmp/old python -c "import vehnav; print(vehnav.__file__)")   # /tmp/old/...
"""

from __future__ import annotations

import argparse
import json
import sys

# keys (or key parts) that hold timing, not accuracy
TIMING = ("seconds", "realtime", "real_time", "x_real", "time_s", "wall", "cpu")
# keys that describe the run, not its numbers
META = ("simulator", "options", "report")


def compare(a, b, path: str = "", out: list | None = None) -> tuple[int, list]:
    """``(number of values compared, [(path, a, b), ...] that differ)``."""
    out = [] if out is None else out
    n = 0
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if path == "" and k in META:
                continue
            if k not in a or k not in b:
                out.append((f"{path}/{k}", a.get(k, "<missing>"), b.get(k, "<missing>")))
                continue
            m, _ = compare(a[k], b[k], f"{path}/{k}", out)
            n += m
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append((path, f"{len(a)} items", f"{len(b)} items"))
        for i, (x, y) in enumerate(zip(a, b)):
            m, _ = compare(x, y, f"{path}[{i}]", out)
            n += m
    elif not any(t in path.lower() for t in TIMING):
        n += 1
        if a != b:
            out.append((path, a, b))
    return n, out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("before")
    p.add_argument("after")
    a = p.parse_args(argv)
    with open(a.before) as f1, open(a.after) as f2:
        n, diffs = compare(json.load(f1), json.load(f2))
    print(f"compared {n} accuracy values (timing aside): {len(diffs)} differ")
    for path, x, y in diffs[:200]:
        print(f"  {path}: {x!r} -> {y!r}")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
