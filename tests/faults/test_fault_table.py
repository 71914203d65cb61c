"""The fault table (issue 18): one test per fault on a corrupted copy of a short simulated
drive (`tests.faults.table.ROWS`): vehnav refuses it with one line and exit 2, or survives it
with the solution error bounded against the clean drive's, or warns with the number. A fault
not handled yet is an ``xfail(strict=True)`` with its reason."""

import pytest

from tests.faults.harness import clean_drive
from tests.faults.table import ROWS, parked_scenario, run_row


@pytest.fixture(scope="module")
def drives(tmp_path_factory):
    base = tmp_path_factory.mktemp("fault-drives")
    return {"faults": clean_drive(base / "faults"), "parked": clean_drive(base / "parked", scenario=parked_scenario())}


@pytest.fixture(scope="module")
def clean_cache():
    return {}


def _param(row):
    marks = [pytest.mark.xfail(strict=True, reason=row.xfail)] if row.xfail else []
    return pytest.param(row, id=row.fault, marks=marks)


@pytest.mark.parametrize("row", [_param(r) for r in ROWS])
def test_fault(row, drives, clean_cache, tmp_path):
    does, effect = run_row(row, drives, tmp_path, clean_cache)
    assert does and effect


def test_kill_during_writing(tmp_path):
    """A run killed while writing leaves the previous solution whole (the output directory's
    own test, `tests/io/test_output_dir.py`, run here as the table's row)."""
    from tests.io.test_output_dir import test_a_killed_write_leaves_the_previous_solution_and_the_next_run_cleans_up as t

    t(tmp_path)
