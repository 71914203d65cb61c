"""`vehnav fleet` on a Dask LocalCluster of 2 workers: 4 short simulated drives, one broken.
The solutions equal serial `vehnav.api.solve` byte for byte (the CSV writes shortest
round-trip floats: every digit), the broken drive is a failed row of fleet.csv, and a fleet
killed after its first finished drive is resumed by a rerun that skips what was finished."""

import csv
import os
import signal
import subprocess
import sys
import time
from io import StringIO

import pytest

pytest.importorskip("distributed")

from vehnav.fleet import ClusterSpec, DaskEngine, FleetProgress, find_drives, run_fleet  # noqa: E402
from tests.fleet.conftest import BROKEN_LINE  # noqa: E402

LOCAL2 = ClusterSpec(n_workers=2, dashboard_address=None)


def read_rows(path):
    with open(path, newline="") as f:
        return {r["drive"]: r for r in csv.DictReader(f)}


def serial_solve(roots, out):
    """``vehnav solve DRIVE --mode batch --out OUT/<name>`` one drive after the other, in one
    fresh process: the command's single-threaded BLAS, as on the workers (in a process with
    threaded OpenBLAS, the last digits of the batch solution's sigmas differ)."""
    code = ("import sys; from pathlib import Path; from vehnav.cli import main\n"
            "for d in sys.argv[2:]:\n"
            "    assert main(['solve', d, '--mode', 'batch', '--out', str(Path(sys.argv[1], Path(d).name)), '-q']) == 0")
    subprocess.run([sys.executable, "-c", code, str(out), *map(str, roots)], check=True, capture_output=True)


def test_local_cluster_equals_serial_solve_and_reports_the_broken_drive(fleet_drives, tmp_path):
    base, roots = fleet_drives
    drives = find_drives([str(base / "car*")])
    assert [d.name for d in drives] == ["car11", "car12", "car13", "car14"]
    out = tmp_path / "fleet"
    shown = StringIO()
    progress = FleetProgress(len(drives), stream=shown, live=False)
    with DaskEngine(LOCAL2) as engine:
        assert len(engine.client.scheduler_info()["workers"]) == 2
        import dask

        got = engine.client.run(lambda: dask.config.get("distributed.worker.profile.enabled"))
        assert list(got.values()) == [False, False]          # QUIET_WORKER_CONFIG reached the workers
        rows = run_fleet(drives, "batch", 1, out, engine, progress=progress)
    assert [r["status"] for r in rows] == ["ok", "ok", "ok", "failed"]
    assert progress.events > 0                               # the solves' progress reached this process
    assert "fleet: 4/4 drives done, 1 failed" in shown.getvalue()

    serial_solve(roots[:3], tmp_path / "serial")
    for root in roots[:3]:
        for name in ("solution.csv", "track.geojson", "options.toml"):
            assert (out / root.name / name).read_bytes() == (tmp_path / "serial" / root.name / name).read_bytes(), \
                f"{root.name}/{name}"

    table = read_rows(out / "fleet.csv")
    assert list(table) == ["car11", "car12", "car13", "car14"]
    for name in ("car11", "car12", "car13"):
        r = table[name]
        assert (r["status"], r["mode"], r["strategy"], r["message"]) == ("ok", "batch", "1", "")
        assert float(r["fix_rate"]) == 1.0 and int(r["n_epochs"]) == 119
        assert 0.0 < float(r["rms_h_with_gnss_m"]) < 0.02                 # cm-level with GNSS
        assert len(r["outage_end_errors_m"].split(";")) == 1              # the one 20-s outage
        assert float(r["outage_max_errors_m"]) >= float(r["outage_end_errors_m"]) > 0.0
        assert float(r["run_time_s"]) > 0 and float(r["realtime_factor"]) > 0 and float(r["cpu_time_s"]) > 0
    bad = table["car14"]
    assert bad["status"] == "failed" and bad["rms_h_with_gnss_m"] == ""
    assert bad["message"] == f"{roots[3] / 'imu.csv'}, line {BROKEN_LINE}: field 2 ('abc') is not a number"
    assert not (out / "car14").exists()


def _start_fleet(drives, out, log):
    cmd = [sys.executable, "-c", "import sys; from vehnav.cli import main; sys.exit(main())", "fleet",
           *map(str, drives), "--mode", "batch", "--out", str(out), "--workers", "1"]
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def test_a_rerun_after_a_kill_skips_the_finished_drives(fleet_drives, tmp_path):
    from vehnav import cli

    base, roots = fleet_drives
    out = tmp_path / "fleet"
    with open(tmp_path / "first.log", "w") as log:
        proc = _start_fleet(roots, out, log)
        try:
            t_end = time.monotonic() + 180.0
            finished = {}
            while time.monotonic() < t_end and proc.poll() is None:
                if (out / "fleet.csv").is_file():
                    finished = {n: r for n, r in read_rows(out / "fleet.csv").items() if r["status"] == "ok"}
                    if finished:
                        break
                time.sleep(0.1)
            assert proc.poll() is None, "the fleet ended before it could be killed"
            os.kill(proc.pid, signal.SIGKILL)                # the fleet's own process, mid-run
            proc.wait(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
            try:                                             # the worker processes it started, if any are left
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    print((tmp_path / "first.log").read_text())
    assert finished, "no drive finished before the time limit"
    assert len(finished) < 4
    kept = {n: (out / n / "solution.csv").stat() for n in finished}

    rc = cli.main(["fleet", *map(str, roots), "--mode", "batch", "--out", str(out), "--workers", "2", "-q"])
    assert rc == 1                                           # car14 is broken
    table = read_rows(out / "fleet.csv")
    assert list(table) == ["car11", "car12", "car13", "car14"]
    for name, r in table.items():
        expected = "skipped" if name in finished else "failed" if name == "car14" else "ok"
        assert r["status"] == expected, name
    for name, st in kept.items():                            # not rewritten, and the row carries its numbers
        now = (out / name / "solution.csv").stat()
        assert (now.st_ino, now.st_mtime_ns) == (st.st_ino, st.st_mtime_ns)
        assert table[name]["rms_h_with_gnss_m"] == finished[name]["rms_h_with_gnss_m"]
        assert table[name]["run_time_s"] == finished[name]["run_time_s"]
        assert table[name]["cpu_time_s"] == finished[name]["cpu_time_s"] != ""
    assert not list(out.glob(".car*.tmp-*")) and not list(out.glob(".car*.old-*"))
