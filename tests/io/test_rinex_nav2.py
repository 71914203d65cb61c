"""The plain-Python RINEX 2 nav reader (`vehnav.io.rinex_nav2`) gives the ephemerides the
georinex path gives, on every nav file the project has, and hands anything unusual to
georinex (same translated errors)."""

import numpy as np
import pytest

import vehnav.io.rinex as rinex
from vehnav.data import RINEX_DIR
from vehnav.gnss.ephemeris import load_nav


def _georinex_nav(path, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(rinex, "read_nav2_grid", lambda *a, **k: None)
        return load_nav(path)


def _spy(monkeypatch):
    calls = []
    orig = rinex.read_nav2_grid

    def spy(*a, **k):
        out = orig(*a, **k)
        calls.append(out is not None)
        return out

    monkeypatch.setattr(rinex, "read_nav2_grid", spy)
    return calls


@pytest.mark.parametrize("name", ["brdc1820.10n", "07590920.05n", "30400920.05n"])
def test_nav_files_equal_georinex(name, monkeypatch):
    calls = _spy(monkeypatch)
    fast = load_nav(RINEX_DIR / name)
    assert calls == [True]
    monkeypatch.undo()
    ref = _georinex_nav(RINEX_DIR / name, monkeypatch)
    assert fast.path == ref.path
    np.testing.assert_array_equal(fast.sat, ref.sat)
    assert list(fast.data) == list(ref.data)
    for k in ref.data:
        np.testing.assert_array_equal(fast.data[k], ref.data[k], err_msg=k)
        assert fast.data[k].dtype == ref.data[k].dtype


def test_duplicate_record_and_bad_field(tmp_path, monkeypatch):
    lines = (RINEX_DIR / "07590920.05n").read_text().splitlines(keepends=True)
    end = next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln)
    # the first record twice: georinex leaves that satellite out (logged); so does the reader
    dup = lines[:end + 1] + lines[end + 1:end + 9] + lines[end + 1:]
    p = tmp_path / "dup.05n"
    p.write_text("".join(dup))
    calls = _spy(monkeypatch)
    fast = load_nav(p)
    assert calls == [True]
    monkeypatch.undo()
    ref = _georinex_nav(p, monkeypatch)
    np.testing.assert_array_equal(fast.sat, ref.sat)
    for k in ref.data:
        np.testing.assert_array_equal(fast.data[k], ref.data[k], err_msg=k)
    assert lines[end + 1][:2].strip().zfill(2) not in {s[1:] for s in fast.sat}
    # a field that is not a number: georinex's error, translated with the line, as before
    bad = list(lines)
    bad[end + 3] = bad[end + 3][:5] + "x.xxxxxxxxxxxxD+00" + bad[end + 3][23:]
    p = tmp_path / "bad.05n"
    p.write_text("".join(bad))
    calls = _spy(monkeypatch)
    with pytest.raises(rinex.RinexError, match="bad.05n"):
        load_nav(p)
    assert calls == [False]
