import subprocess
import sys

import numpy as np
import pytest

from vehnav import cli, frames


def test_help_lists_all_commands(capsys):
    with pytest.raises(SystemExit) as ei:
        cli.main(["--help"])
    assert ei.value.code == 0
    out = capsys.readouterr().out
    for name in ("demo", "simulate", "solve", "evaluate", "bench"):
        assert name in out


def test_help_imports_nothing_heavy():
    code = "import sys; from vehnav import cli\ntry:\n    cli.main(['--help'])\nexcept SystemExit: pass\n" \
           "print(sorted(m for m in ('gtsam','scipy','pandas','georinex','matplotlib','numpy') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"


def test_subcommand_help_exits_0(capsys):
    with pytest.raises(SystemExit) as ei:
        cli.main(["solve", "--help"])
    assert ei.value.code == 0
    out = capsys.readouterr().out
    assert "--strategy" in out and "--rover" in out and "--rtk-mode" in out  # rtk options wired in


def test_input_error_is_one_line_exit_2_and_debug_shows_the_traceback(tmp_path, capsys):
    from vehnav.config import ConfigError, example_toml

    d = tmp_path / "d"
    d.mkdir()
    (d / "drive.toml").write_text(example_toml() + "\n[estimator.vehicle]\nv0_mod = \"tied\"\n")
    assert cli.main(["solve", str(d), "--mode", "ekf"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"vehnav: {d / 'drive.toml'}, line ")
    assert "unknown key 'v0_mod' (did you mean 'v0_mode'?)" in err[0]
    with pytest.raises(ConfigError):
        cli.main(["--debug", "solve", str(d), "--mode", "ekf"])


def test_out_that_is_an_input_or_another_solution_is_refused(tmp_path, capsys):
    import json

    from vehnav.io.drive_dir import write_drive
    from vehnav.sim import car_drive as cd

    drive, _, _ = cd.make_drive(seed=3, duration_s=10.0, with_vehicle=True)
    root = write_drive(drive, tmp_path / "drive")
    for name in ("rover.obs", "base.obs", "nav.nav"):
        (root / name).write_text("")
    imu = (root / "imu.csv").read_bytes()
    assert cli.main(["solve", str(root), "--mode", "rtk", "--out", str(root / "imu.csv")]) != 0
    assert "not an RTK solution" in capsys.readouterr().err
    assert cli.main(["solve", str(root), "--mode", "ekf", "--out", str(root / "imu.csv")]) == 2
    assert "existing file" in capsys.readouterr().err
    assert cli.main(["solve", str(root), "--mode", "ekf", "--out", str(root)]) == 2
    assert "drive directory" in capsys.readouterr().err
    assert (root / "imu.csv").read_bytes() == imu                    # the input is untouched
    other = tmp_path / "sol"
    other.mkdir()
    (other / "info.json").write_text(json.dumps({"estimator": "batch", "strategy": 4}))
    assert cli.main(["solve", str(root), "--mode", "ekf", "--out", str(other)]) == 2
    assert "use another --out, or --force" in capsys.readouterr().err


def test_an_estimation_failure_is_exit_1_with_a_short_message(tmp_path, capsys, monkeypatch):
    from vehnav.ekf import run as ekf_run
    from vehnav.io.drive_dir import write_drive
    from vehnav.sim import car_drive as cd

    drive, gnss, _ = cd.make_drive(seed=3, duration_s=10.0, with_vehicle=True)
    root = write_drive(drive, tmp_path / "drive")
    for name in ("rover.obs", "base.obs", "nav.nav"):
        (root / name).write_text("")

    def failing(*a, **k):
        raise RuntimeError("Indeterminant linear system detected while working near variable 7")
    monkeypatch.setattr(ekf_run, "run_ekf", failing)
    # the RINEX files are empty placeholders: the GNSS checks (which read them) are not this test's subject
    assert cli.main(["solve", str(root), "--mode", "ekf", "-q", "--no-checks"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("vehnav solve: failed: RuntimeError: Indeterminant linear system")
    assert "--debug" in err[0]
    assert not (root / "solution-ekf-s1").exists()                  # nothing written
    with pytest.raises(RuntimeError):
        cli.main(["--debug", "solve", str(root), "--mode", "ekf", "-q", "--no-checks"])


def test_evaluate_a_solution_of_another_drive_is_a_clear_error(tmp_path, capsys):
    from vehnav.io.drive_dir import read_drive
    from vehnav.io.solution_csv import write_solution_csv
    from vehnav.sim.simulate import simulate
    from vehnav.solution import Solution

    root = tmp_path / "drive"
    simulate(root, "straight", seed=1, duration_s=20.0, gnss=False)
    tr = read_drive(root).truth
    sol = Solution(tr.t_gps_s[:5] + 1e5, tr.r_e[:5], tr.v_e[:5], tr.q_e_b[:5])      # another day's
    write_solution_csv(sol, tmp_path / "other.csv")
    assert cli.main(["evaluate", str(root), str(tmp_path / "other.csv")]) == 2
    err = capsys.readouterr().err
    assert "other.csv: no epoch inside the truth's span" in err and "is it this drive's solution?" in err


def test_a_strategy_whose_sensors_the_drive_lacks_is_an_input_error(tmp_path, capsys):
    from vehnav.io.drive_dir import write_drive
    from vehnav.sim import car_drive as cd

    import dataclasses

    drive, _, _ = cd.make_drive(seed=3, duration_s=10.0)            # IMU and GNSS only
    cfg = drive.config
    cfg = dataclasses.replace(cfg, wheels=None, glyrs=None,
                              sensors=dataclasses.replace(cfg.sensors, wheels=False, glyrs=False))
    root = write_drive(dataclasses.replace(drive, config=cfg), tmp_path / "drive")
    for name in ("rover.obs", "base.obs", "nav.nav"):
        (root / name).write_text("")
    assert cli.main(["solve", str(root), "--mode", "batch", "--strategy", "2", "-q"]) == 2
    err = capsys.readouterr().err
    assert "strategy 2 needs wheels.csv with its [wheels] table and glyrs.csv with its [glyrs] table" in err


def test_python_dash_m_vehnav_cli_is_the_command():
    """``python -m vehnav.cli`` (benchmarks/run_all.py's way) runs the same command."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "vehnav.cli", "bench", "--strategies", "7"],
                         capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip().startswith("vehnav: --strategies 7: strategies are 1, 2, 3, 4, 5")
