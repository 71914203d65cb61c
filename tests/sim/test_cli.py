import pytest

from vehnav.cli import main


def test_vehnav_simulate_cli_writes_a_drive_and_a_plot(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "d"
    assert main(["simulate", str(out), "--scenario", "paper", "--seed", "2", "--duration-s", "140", "--plot"]) == 0
    text = capsys.readouterr().out
    assert "peak rear side slip in 'outage 1" in text
    png = out / "simulation.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000
    assert (out / "drive.toml").is_file() and (out / "truth.toml").is_file()


def test_vehnav_simulate_cli_rejects_unknown_scenario(tmp_path):
    with pytest.raises(ValueError, match="unknown scenario"):
        main(["simulate", str(tmp_path / "x"), "--scenario", "no_such_scenario", "--no-gnss"])
