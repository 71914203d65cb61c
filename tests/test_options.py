"""Estimator options as data: TOML in and out, file-line-key errors, the sidecar of a solve."""

import dataclasses
import math

import pytest

import vehnav
from vehnav.config import ConfigError, dump_config, example_toml, paper_config, parse_config
from vehnav.options import BatchOptions, Options, VehicleOptions


def test_defaults_round_trip_through_toml(tmp_path):
    opts = Options()
    p = opts.write(tmp_path / "options.toml")
    assert Options.from_toml(p) == opts
    assert "slip_doppler_threshold_cyc = inf" in p.read_text()          # TOML's inf
    assert Options.from_toml(p).gnss.slip_doppler_threshold_cyc == math.inf


def test_changed_values_round_trip_and_overlay_a_base(tmp_path):
    f = tmp_path / "o.toml"
    f.write_text("[estimator]\nnode_rate_hz = 2\n[estimator.vehicle]\nv0_mode = \"paper\"\n"
                 "[estimator.batch]\nuse_doppler = true\n")
    base = dataclasses.replace(Options(), filter=dataclasses.replace(Options().filter, samples_per_step=4))
    o = Options.from_toml(f, base=base)
    assert o.node_rate_hz == 2.0 and isinstance(o.node_rate_hz, float)
    assert o.vehicle.v0_mode == "paper" and o.batch.use_doppler is True
    assert o.filter.samples_per_step == 4                       # the base's, not in the file
    assert o.vehicle.nhc_sigma_mps == VehicleOptions().nhc_sigma_mps
    assert Options.from_toml(o.write(tmp_path / "back.toml")) == o
    assert o.to_dict(only_changed=True) == {"node_rate_hz": 2.0, "filter": {"samples_per_step": 4},
                                            "vehicle": {"v0_mode": "paper"}, "batch": {"use_doppler": True}}


def test_drive_toml_estimator_tables_parse_and_round_trip():
    text = example_toml() + "\n[estimator.incremental]\nlag_s = 10.0\n"
    cfg = parse_config(text)
    assert cfg.estimator.incremental.lag_s == 10.0
    back = parse_config(dump_config(cfg))
    assert back.estimator == cfg.estimator
    assert "[estimator.incremental]" in dump_config(cfg)
    assert "[estimator.batch]" not in dump_config(paper_config())     # only changed tables are written


@pytest.mark.parametrize("table, line, expect", [
    ("[estimator.vehicle]\nv0_mod = \"tied\"\n", 2, "[estimator.vehicle] unknown key 'v0_mod' (did you mean 'v0_mode'?)"),
    ("[estimator.vehicle]\nv0_mode = \"tie\"\n", 2, "key 'v0_mode' must be one of 'tied', 'paper'"),
    ("[estimator.filter]\nsamples_per_step = 2.5\n", 2, "key 'samples_per_step' must be an integer"),
    ("[estimator.incremental]\nlag_s = -1\n", 2, "key 'lag_s' must be > 0"),
    ("[estimator.batch]\nloose_time_offset_sigma_s = -0.1\n", 2, "key 'loose_time_offset_sigma_s' must be >= 0"),
    ("[estimator.batch]\nestimate_iono = 1\n", 2, "key 'estimate_iono' must be true or false"),
    ("[estimator.filtre]\nx = 1\n", 1, "[estimator] unknown key 'filtre' (did you mean 'filter'?)"),
])
def test_bad_estimator_key_is_a_file_line_key_error(tmp_path, table, line, expect):
    base = example_toml()
    n0 = base.count("\n")
    with pytest.raises(ConfigError) as ei:
        parse_config(base + table, "drive/drive.toml")
    msg = str(ei.value)
    assert msg.startswith(f"drive/drive.toml, line {n0 + line}: ") and expect in msg, msg
    f = tmp_path / "opts.toml"                                    # the same in an --options file
    f.write_text(table)
    with pytest.raises(ConfigError) as ei:
        Options.from_toml(f)
    assert str(ei.value).startswith(f"{f}, line {line}: ") and expect in str(ei.value), str(ei.value)


def test_options_file_holds_only_estimator_tables(tmp_path):
    f = tmp_path / "o.toml"
    f.write_text("[imu]\nrate_hz = 100\n")
    with pytest.raises(ConfigError, match=r"o.toml, line 1: \[imu\] unexpected table"):
        Options.from_toml(f)
    with pytest.raises(ConfigError, match="options file not found"):
        Options.from_toml(tmp_path / "none.toml")


def test_constructing_bad_options_in_python_fails():
    with pytest.raises(ValueError, match="VehicleOptions.glyrs_noise"):
        VehicleOptions(glyrs_noise="whit")
    with pytest.raises(ValueError, match="BatchOptions.max_iterations: must be > 0"):
        BatchOptions(max_iterations=0)
    assert Options().vehicle_for("batch").glyrs_noise == "white"
    assert Options().vehicle_for("ekf").glyrs_noise == "per_sample"


def test_package_front_door_exports():
    for name in ("read_drive", "Drive", "Solution", "simulate", "evaluate", "solve", "Result", "Options"):
        assert callable(getattr(vehnav, name)), name
    with pytest.raises(AttributeError):
        vehnav.no_such_thing
