"""``vehnav bench --jobs 2`` runs its seeds on the fleet's Dask engine: the same results as
one seed after the other (`benchmarks/compare_results.py`: every accuracy value equal)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[2]


def bench(out, jobs):
    code = "import sys; from vehnav.cli import main; sys.exit(main())"
    subprocess.run([sys.executable, "-c", code, "bench", "--seeds", "1,2", "--modes", "batch", "--strategies", "1",
                    "--duration-s", "130", "--jobs", str(jobs), "--out", str(out), "--quiet"],
                   check=True, capture_output=True)
    return json.loads((out / "results.json").read_text())


def test_bench_on_two_dask_workers_equals_the_serial_bench(tmp_path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from compare_results import compare
    finally:
        sys.path.pop(0)
    serial, dask2 = bench(tmp_path / "serial", 1), bench(tmp_path / "dask", 2)
    n, diffs = compare(serial, dask2)
    assert n > 20 and diffs == []
    assert dask2["modes"]["batch"]["1"]["seeds"] == [1, 2]
