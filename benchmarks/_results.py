"""Where a benchmark's numbers go: ``benchmarks/results/<name>.json`` (git-ignored), written
by `write` and collected by ``benchmarks/run_all.py`` into ``benchmarks/results/bench.json``.

A benchmark run as ``python benchmarks/NAME.py`` imports it as ``import _results`` (the
script's directory is first on ``sys.path``).
"""

from __future__ import annotations

import json
from pathlib import Path

RESULTS_DIR = Path(__file__).resolve().parent / "results"


def path(name: str) -> Path:
    """``benchmarks/results/<name>.json``."""
    return RESULTS_DIR / f"{name}.json"


def write(name: str, results: dict) -> Path:
    """Write ``results`` (JSON-able) to `path` ``(name)``, print where, return the path."""
    from vehnav.io.output_dir import write_text

    out = path(name)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text(out, json.dumps(results, indent=2))      # a temporary name, renamed when complete
    print(f"-> {out}")
    return out
