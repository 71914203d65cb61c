"""``vehnav import``: the command line, its one-line errors (exit 2) and --print-settings."""

from __future__ import annotations

from tests.io.importers.conftest import DATA
from vehnav.cli import main

POS = DATA / "gnss-imu-cut" / "gnss_0001_sf.pos"


def test_import_rtklib_pos(tmp_path, capsys):
    assert main(["import", "rtklib-pos", str(POS), str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert f"{POS}: 40 fixes (40 fixed), llh-deg, time GPST, with velocity" in out
    assert out.splitlines()[-1].startswith(f"imported rtklib-pos {POS} in ")
    assert (tmp_path / "d" / "gnss_fix.csv").is_file() and (tmp_path / "d" / "import.toml").is_file()


def test_bad_line_is_one_line_and_exit_2(tmp_path, capsys):
    lines = POS.read_text().splitlines()
    lines[3] = lines[3].replace(" 1.0000000 ", " 9.0000000 ", 1)
    bad = tmp_path / "bad.pos"
    bad.write_text("\n".join(lines) + "\n")
    assert main(["import", "rtklib-pos", str(bad), str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert err == (f"vehnav: {bad}, line 4: Q = 9.0000000, expected an integer 1-6 (1 fixed, 2 float, 3 sbas, "
                   "4 dgps, 5 single, 6 ppp)\n")
    assert not (tmp_path / "d").exists()


def test_imu_csv_needs_settings_and_prints_a_template(tmp_path, capsys):
    assert main(["import", "imu-csv", str(DATA / "gnss-imu-cut" / "imu_0001.csv"), str(tmp_path / "d")]) == 2
    assert "imu-csv needs --settings FILE.toml" in capsys.readouterr().err
    assert main(["import", "imu-csv", "--print-settings"]) == 0
    text = capsys.readouterr().out
    assert "[columns]" in text and '# time = ...' in text and 'acc = "m/s^2"' in text
