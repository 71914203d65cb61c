"""The numpy RINEX 2 observation parser (`vehnav.io.rinex_obs2`) gives exactly what the
georinex path of `read_obs` gives, on every kind of RINEX 2 file the project has, and
hands anything unusual to georinex."""

import dataclasses

import numpy as np
import pytest

import vehnav.io.rinex as rinex
from vehnav.data import RINEX_DIR
from vehnav.io.rinex import read_obs


def _read_georinex(path, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(rinex, "read_obs2_grid", lambda *a, **k: None)
        return read_obs(path)


def _assert_same(a, b):
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "obs":
            assert list(x) == list(y)
            for q in x:
                np.testing.assert_array_equal(x[q], y[q], err_msg=q)      # NaN == NaN here
                assert x[q].dtype == y[q].dtype
        elif isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y, err_msg=f.name)
            assert x.dtype == y.dtype, f.name
        else:
            assert x == y, f.name


def _spy(monkeypatch):
    calls = []
    orig = rinex.read_obs2_grid

    def spy(*a, **k):
        out = orig(*a, **k)
        calls.append(out is not None)
        return out

    monkeypatch.setattr(rinex, "read_obs2_grid", spy)
    return calls


@pytest.mark.parametrize("name", ["07590920.05o", "30400920.05o"])
def test_station_files_equal_georinex(name, monkeypatch):
    calls = _spy(monkeypatch)
    fast = read_obs(RINEX_DIR / name)
    assert calls == [True]                          # the numpy parser read it
    _assert_same(fast, _read_georinex(RINEX_DIR / name, monkeypatch))


def test_simulated_drive_files_equal_georinex(tmp_path, monkeypatch):
    from vehnav.sim.simulate import simulate

    simulate(tmp_path, "paper", seed=2, duration_s=120.0)
    for name in ("rover.obs", "base.obs"):
        calls = _spy(monkeypatch)
        fast = read_obs(tmp_path / name)
        assert calls == [True]
        monkeypatch.undo()
        _assert_same(fast, _read_georinex(tmp_path / name, monkeypatch))


def _lines():
    return (RINEX_DIR / "07590920.05o").read_text().splitlines(keepends=True)


def _end(lines):
    return next(i for i, ln in enumerate(lines) if "END OF HEADER" in ln)


def test_edited_files_equal_georinex(tmp_path, monkeypatch):
    """Blank fields, a satellite blank everywhere, no INTERVAL header, short lines."""
    lines = _lines()
    end = _end(lines)
    lines = [ln for ln in lines[:end] if "INTERVAL" not in ln] + lines[end:]
    end = _end(lines)
    out = list(lines)
    k = end + 2                                    # first data line of the first epoch
    out[k] = out[k][:16] + " " * 14 + out[k][30:]  # one blank value, its LLI kept
    out[k + 1] = out[k + 1].rstrip() [:40] + "\n"  # a short line
    p = tmp_path / "edited.05o"
    p.write_text("".join(out))
    calls = _spy(monkeypatch)
    fast = read_obs(p)
    assert calls == [True]
    monkeypatch.undo()
    _assert_same(fast, _read_georinex(p, monkeypatch))
    assert fast.interval_s == pytest.approx(30.0, abs=0.01)   # from the epochs


def test_full_width_lines_keep_microseconds(tmp_path, monkeypatch):
    """Data lines padded to 80 columns switch georinex to its "fast" mode, which keeps the
    stamps' microseconds (30.0020000 s -> 1999 us); short lines give milliseconds."""
    lines = _lines()
    end = _end(lines)
    out = lines[:end + 1] + [ln if ln.startswith(" 05 ") else ln.rstrip("\n").ljust(80) + "\n"
                             for ln in lines[end + 1:]]
    p = tmp_path / "wide.05o"
    p.write_text("".join(out))
    calls = _spy(monkeypatch)
    wide = read_obs(p)
    assert calls == [True]
    monkeypatch.undo()
    _assert_same(wide, _read_georinex(p, monkeypatch))
    narrow = read_obs(RINEX_DIR / "07590920.05o")
    d = wide.t_gps_s - narrow.t_gps_s
    assert np.all((d >= 0) & (d < 1e-3)) and np.any(d > 0)


def test_event_records_and_unusual_files(tmp_path, monkeypatch):
    lines = _lines()
    end = _end(lines)
    # a dateless event record (flag 4, two comment lines) between epochs: parsed, the same
    k = next(i for i, ln in enumerate(lines) if ln.startswith(" 05  4  2  0 10  0.0"))
    event = [f"{'':28}4  2\n", f"{'a comment':60}COMMENT\n", f"{'another':60}COMMENT\n"]
    p = tmp_path / "event.05o"
    p.write_text("".join(lines[:k] + event + lines[k:]))
    calls = _spy(monkeypatch)
    d = read_obs(p)
    assert calls == [True] and d.n_epochs == 120
    monkeypatch.undo()
    _assert_same(d, _read_georinex(p, monkeypatch))
    # a satellite number georinex cannot place, a non-numeric value: georinex's errors,
    # translated by read_obs as before
    for name, i, edit in (("prn.05o", k, lambda ln: ln[:32] + "G37" + ln[35:]),
                          ("bad.05o", end + 2, lambda ln: ln[:5] + "1.2.3" + ln[10:])):
        bad = list(lines)
        bad[i] = edit(bad[i])
        p = tmp_path / name
        p.write_text("".join(bad))
        calls = _spy(monkeypatch)
        with pytest.raises(rinex.RinexError, match=rf"{name}:.* georinex could not read"):
            read_obs(p)
        assert calls == [False]
        monkeypatch.undo()
