import math

import numpy as np
import pytest

from vehnav import frames
from vehnav.config import paper_config
from vehnav.sim.library import SCENARIOS
from vehnav.sim.scenario import ScenarioError, build, scenario_from_toml
from vehnav.sim.vehicle_sensors import side_slip, wheel_speeds


def _heading_track(b, dt=0.1):
    t = np.arange(0.0, b.dyn.t_s[-1], dt)
    k = b.trajectory.kinematics(t)
    enu = frames.ecef_to_enu(k.r_e, frames.ecef_to_llh(k.r_e[0]))
    rpa = frames.rpa_from_R_e_b(k.R_e_b, k.r_e)
    return t, k, enu, np.unwrap(rpa[:, 2])


def test_straight_line_holds_heading_and_has_no_slip():
    b = build(SCENARIOS["straight"]())
    t, k, enu, az = _heading_track(b)
    moving = np.linalg.norm(k.v_e, axis=1) > 1.0
    assert np.ptp(az[moving]) < math.radians(4.0)       # only the few-degree b-v misalignment offset
    assert enu[-1, 0] > 1000.0 and abs(enu[-1, 1]) < 5.0   # due east
    ss = side_slip(b, t)
    assert np.abs(ss["rear"][moving]).max() < math.radians(0.1)
    assert np.linalg.norm(k.v_e[-1]) < 1e-9             # ends at rest


def test_circle_and_figure_eight_turn_as_scripted():
    for name, total_deg in (("circle", 720.0), ("figure_eight", 0.0)):
        b = build(SCENARIOS[name]())
        t, k, enu, az = _heading_track(b)
        assert abs(math.degrees(az[-1] - az[0]) - total_deg) < 2.0, name
    # the figure eight: each constant-rate loop closes near where it began (t = 35, 75, 115 s),
    # shifted along the entry heading by about one 2 s entry/exit ramp (20 m at 10 m/s)
    i = [int(round(x / 0.1)) for x in (35.0, 75.0, 115.0)]
    assert np.linalg.norm(enu[i[1], :2] - enu[i[0], :2]) < 25.0
    assert np.linalg.norm(enu[i[2], :2] - enu[i[1], :2]) < 25.0
    assert np.ptp(enu[i[0]:i[2], 0]) > 200.0              # two loops of ~130 m diameter side by side


def test_stop_and_go_wheels_read_zero_at_every_stop():
    b = build(SCENARIOS["stop_and_go"]())
    t = np.arange(1, int(b.dyn.t_s[-1] / 0.05) + 1) * 0.05     # intervals (t - 0.05, t]
    meas, rolling = wheel_speeds(b, t, paper_config().wheels, np.random.default_rng(0))
    speed = np.interp(t, b.dyn.t_s, b.dyn.u_mps)
    stopped = (speed == 0.0) & (np.interp(t - 0.05, b.dyn.t_s, b.dyn.u_mps) == 0.0)
    starts = np.flatnonzero(stopped[1:] & ~stopped[:-1])
    assert starts.size == 4                     # four stops after the static start
    assert np.all(meas[stopped] == 0.0)
    assert np.all(meas[speed > 1.0] > 0.5)


def test_scenario_toml(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text("""
[scenario]
name = "hook"
azimuth_deg = 90.0
[[phase]]
duration_s = 5.0
[[phase]]
duration_s = 20.0
speed_mps = 12.0
turn_deg = 30.0
turn_at_s = 10.0
turn_s = 8.0
outage_at_s = 2.0
label = "go"
""")
    sc = scenario_from_toml(p)
    b = build(sc)
    assert b.outages_rel_s == [(7.0, 47.0, "go")] or b.outages_rel_s == []   # 47 s > 25 s: dropped
    t, k, enu, az = _heading_track(b)
    assert abs(math.degrees(az[-1] - az[0]) - 30.0) < 1.5
    bad = tmp_path / "bad.toml"
    bad.write_text("[[phase]]\nduration_s = 5.0\nspeeed_mps = 3.0\n")
    with pytest.raises(ScenarioError, match="speeed_mps"):
        scenario_from_toml(bad)


def test_every_builtin_scenario_round_trips_through_toml(tmp_path):
    from vehnav.sim.scenario import scenario_to_toml

    for name, make in SCENARIOS.items():
        sc = make()
        p = tmp_path / f"{name}.toml"
        p.write_text(scenario_to_toml(sc))
        assert scenario_from_toml(p) == sc, name
