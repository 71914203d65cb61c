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


def test_unbuilt_command_exits_2_with_message(capsys, monkeypatch):
    monkeypatch.setitem(cli.COMMANDS, "bench", ("vehnav.no_such_module", "x", 99))
    assert cli.main(["bench"]) == 2
    assert "not implemented yet (issue 99)" in capsys.readouterr().err


def test_subcommand_help_exits_0(capsys):
    with pytest.raises(SystemExit) as ei:
        cli.main(["solve", "--help"])
    assert ei.value.code == 0
    out = capsys.readouterr().out
    assert "--strategy" in out and "--rover" in out and "--rtk-mode" in out  # rtk options wired in


def test_import_error_inside_a_module_is_not_hidden(tmp_path, monkeypatch):
    (tmp_path / "broken_mod.py").write_text("import does_not_exist_xyz\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError):
        cli.import_optional("broken_mod")
    assert cli.import_optional("vehnav.nothing_here") is None


def test_demo_writes_and_rereads_a_drive(tmp_path, capsys):
    assert cli.main(["demo", "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "imu           1000 samples" in out
    from vehnav.io.drive_dir import read_drive
    d = read_drive(tmp_path / "d")
    f = np.linalg.norm(d.imu.acc_mps2[0])
    assert f == pytest.approx(np.linalg.norm(frames.normal_gravity_e(d.truth.r_e[0])), abs=1e-12)
    assert np.linalg.norm(d.imu.gyro_radps[0]) == pytest.approx(frames.OMEGA_IE_RADPS, abs=1e-18)
