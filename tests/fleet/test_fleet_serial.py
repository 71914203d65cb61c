"""The fleet's parts without a cluster: which drives (directories, globs, list files, and the
errors), the stamp that makes a rerun skip or re-run a drive, failures recorded while the
others go on, the progress line, and the error when Dask is missing."""

import csv
import json
import sys
from io import StringIO

import pytest

from vehnav import cli
from vehnav.fleet import EngineError, FleetInputError, FleetProgress, SerialEngine, find_drives, run_fleet
from vehnav.fleet.drives import DriveRef, is_complete, stamp
from tests.fleet.conftest import make_drive


def fake_drive(path):
    path.mkdir(parents=True)
    (path / "drive.toml").write_text("")
    return path


def test_drives_from_directories_globs_and_a_list_file(tmp_path):
    a, b, c = (fake_drive(tmp_path / "day1" / n) for n in ("a", "b", "c"))
    (tmp_path / "day1" / "notes").mkdir()                      # not a drive: left out of a glob
    lst = tmp_path / "lists" / "drives.txt"
    lst.parent.mkdir()
    lst.write_text("# today's drives\n../day1/c\n\n../day1/a   # again: once only\n")
    got = find_drives([str(b), str(tmp_path / "day1" / "*"), str(lst)])
    assert got == [DriveRef("b", b), DriveRef("a", a), DriveRef("c", c)]


@pytest.mark.parametrize("make, message", [
    (lambda t: [str(t / "nowhere")], "{t}/nowhere: {t}/nowhere: no such drive directory, list file or glob"),
    (lambda t: [str(t / "day1")], "{t}/day1: {t}/day1 is not a drive directory (no drive.toml); for the drives "
                                  "inside it give '{t}/day1/*'"),
    (lambda t: [str(t / "day1" / "x*")], "{t}/day1/x*: '{t}/day1/x*' matches no drive directory (a directory "
                                         "with drive.toml)"),
    (lambda t: [str(t / "list.txt")], "{t}/list.txt, line 2: {t}/day1/zz: no such drive directory or glob"),
    (lambda t: [str(t / "day1" / "a"), str(t / "day2" / "a")],
     "two drives named 'a': {t}/day1/a and {t}/day2/a (the outputs are OUT/<drive directory name>); rename one "
     "or run them in two fleets"),
])
def test_a_drives_argument_that_names_no_drive_is_one_clear_error(tmp_path, make, message):
    fake_drive(tmp_path / "day1" / "a")
    fake_drive(tmp_path / "day2" / "a")
    (tmp_path / "list.txt").write_text("day1/a\nday1/zz\n")
    with pytest.raises(FleetInputError) as e:
        find_drives(make(tmp_path))
    assert str(e.value) == message.format(t=tmp_path)


def test_the_command_reports_a_bad_drives_argument_as_one_line_exit_2(tmp_path, capsys):
    assert cli.main(["fleet", str(tmp_path / "nowhere"), "--mode", "batch", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"vehnav: {tmp_path}/nowhere: {tmp_path}/nowhere: no such drive directory, list file or glob"]
    assert not (tmp_path / "o").exists()


def test_without_dask_the_error_names_the_extra(monkeypatch, tmp_path, capsys):
    from vehnav.fleet.engine import DaskEngine

    monkeypatch.setitem(sys.modules, "distributed", None)     # import distributed -> ImportError
    with pytest.raises(EngineError, match=r"needs dask.distributed: pip install 'vehnav\[fleet\]'"):
        DaskEngine().__enter__()
    d = fake_drive(tmp_path / "a")
    assert cli.main(["fleet", str(d), "--mode", "batch", "--out", str(tmp_path / "o")]) == 2
    assert "pip install 'vehnav[fleet]'" in capsys.readouterr().err


def rows_of(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    return make_drive(tmp_path_factory.mktemp("d") / "car21", seed=21)


def test_rerun_skips_a_matching_solution_and_reruns_when_an_option_or_an_input_changes(drive, tmp_path):
    out = tmp_path / "out"
    drives = find_drives([str(drive)])

    def fleet(**kw):
        with SerialEngine() as engine:
            (row,) = run_fleet(drives, "batch", 1, out, engine, **kw)
        assert rows_of(out / "fleet.csv")[0]["status"] == row["status"]
        return row

    first = fleet()
    assert first["status"] == "ok" and first["fix_rate"] == 1.0
    csv_stat = (out / "car21" / "solution.csv").stat()
    again = fleet()
    assert again["status"] == "skipped"
    assert {k: again[k] for k in ("run_time_s", "rms_h_with_gnss_m", "outage_end_errors_m")} == \
           {k: first[k] for k in ("run_time_s", "rms_h_with_gnss_m", "outage_end_errors_m")}
    assert (out / "car21" / "solution.csv").stat().st_mtime_ns == csv_stat.st_mtime_ns
    opts = tmp_path / "opts.toml"
    opts.write_text("[estimator.batch]\nmax_iterations = 40\n")
    assert fleet(options_file=opts)["status"] == "ok"             # a changed option re-runs
    assert "max_iterations = 40" in (out / "car21" / "options.toml").read_text()
    assert fleet(options_file=opts)["status"] == "skipped"
    assert fleet(options_file=opts, force=True)["status"] == "ok"
    with open(drive / "drive.toml", "a") as f:                  # a changed input file re-runs
        f.write("# edited\n")
    assert fleet(options_file=opts)["status"] == "ok"
    with SerialEngine() as engine:                                # another strategy into the same OUT
        (row,) = run_fleet(drives, "batch", 2, out, engine)
    assert row["status"] == "failed" and "use another --out, or --force" in row["message"]


def test_complete_means_every_file_the_same_stamp_and_the_same_options(drive, tmp_path):
    from vehnav.config import load_config

    out = tmp_path / "out"
    with SerialEngine() as engine:
        run_fleet(find_drives([str(drive)]), "batch", 1, out, engine)
    d = out / drive.name
    cfg = load_config(drive / "drive.toml")
    expected = stamp(drive, cfg, "batch", 1, cfg.estimator)
    assert json.loads((d / "info.json").read_text())["fleet_stamp"] == expected
    assert is_complete(d, expected, cfg.estimator)
    assert not is_complete(d, stamp(drive, cfg, "batch", 2, cfg.estimator), cfg.estimator)
    assert not is_complete(d, stamp(drive, cfg, "ekf", 1, cfg.estimator), cfg.estimator)
    text = (d / "options.toml").read_text()
    (d / "options.toml").write_text(text.replace("max_iterations = 1000", "max_iterations = 7"))
    assert not is_complete(d, expected, cfg.estimator)             # the written options differ
    (d / "options.toml").write_text(text)
    (d / "track.geojson").unlink()
    assert not is_complete(d, expected, cfg.estimator)             # a file is missing


def test_an_estimation_failure_is_recorded_and_the_fleet_goes_on(drive, tmp_path, monkeypatch):
    import vehnav.api

    calls = []

    def failing(*a, **k):
        calls.append(a[0])
        raise RuntimeError("Indeterminant linear system detected\nwhile working near variable 7")
    monkeypatch.setattr(vehnav.api, "solve", failing)
    other = tmp_path / "copy" / "car22"
    import shutil

    shutil.copytree(drive, other)
    with SerialEngine() as engine:
        rows = run_fleet(find_drives([str(drive), str(other)]), "ekf", 1, tmp_path / "out", engine)
    assert len(calls) == 2                                         # the second drive ran after the first failed
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert rows[0]["message"].startswith("RuntimeError: Indeterminant linear system detected while working near "
                                         "variable 7 (test_fleet_serial.py:")
    assert [r["drive"] for r in rows_of(tmp_path / "out" / "fleet.csv")] == ["car21", "car22"]
    assert not (tmp_path / "out" / "car21").exists()


def test_the_live_progress_line_shows_the_counts_and_the_running_drives():
    s = StringIO()
    p = FleetProgress(3, stream=s, live=True)
    p.drive_progress("car1", 0.4, "batch S1")
    p.drive_progress("car2", 0.1, "batch S1")
    assert "fleet: 0/3 drives done, ETA -" in s.getvalue() and "car1 40 %  car2 10 %" in s.getvalue()
    p.drive_done({"drive": "car1", "status": "failed", "message": "x"})
    p.drive_progress("car1", 0.9, "late")                          # after its end: ignored
    last = s.getvalue().split("\r")[-1]
    assert last.startswith("fleet: 1/3 drives done, 1 failed") and "car1" not in last and "car2 10 %" in last
    p.drive_done({"drive": "car2", "status": "skipped"})
    p.drive_done({"drive": "car3", "status": "ok"})
    assert s.getvalue().endswith("\n") and "3/3 drives done, 1 failed, 1 skipped (" in s.getvalue()


def test_a_bad_options_file_or_worker_count_is_refused_before_any_work(tmp_path, capsys):
    d = fake_drive(tmp_path / "a")
    opts = tmp_path / "opts.toml"
    opts.write_text("[estimator.batch]\nmax_iteration = 40\n")
    out = tmp_path / "o"
    assert cli.main(["fleet", str(d), "--mode", "batch", "--out", str(out), "--options", str(opts)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"vehnav: {opts}, line 2: ") and "max_iteration" in err[0]
    assert not out.exists()
    assert cli.main(["fleet", str(d), "--mode", "batch", "--out", str(out), "--workers", "0"]) == 2
    assert "--workers 0: expected a whole number of worker processes >= 1" in capsys.readouterr().err
    assert cli.main(["fleet", str(d), "--mode", "batch", "--out", str(d)]) == 2
    assert "is a drive directory" in capsys.readouterr().err
