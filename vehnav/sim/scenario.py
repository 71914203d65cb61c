"""Scenarios: a drive scripted as phases (speed, heading, surface, road), run through the
vehicle dynamics into the smooth IMU truth.

A scenario TOML (``vehnav simulate OUT --scenario my.toml``)::

    [scenario]
    name = "circle"
    start_gps_time = "2010-07-01T16:00:00" # calendar date in the GPS time scale, inside the nav file's day
    lat_deg = 51.08
    lon_deg = -114.13
    h_m = 1100.0
    azimuth_deg = 0.0                     # initial heading, clockwise from north
    mu = 0.9                              # initial surface friction
    grade_pct = 0.0                       # initial road grade and bank (parking spot)
    bank_deg = 0.0

    [[phase]]
    duration_s = 30.0
    speed_mps = 10.0           # speed reached by the smooth ramp (default: unchanged)
    ramp_at_s = 0.0            # ramp start within the phase, and its length (default: rest of phase)
    ramp_s = 10.0
    turn_deg = 90.0            # heading change (clockwise positive), smooth
    turn_at_s = 0.0
    turn_s = 30.0
    turn_constant_rate = false # true: constant rate with 2 s smooth entry/exit (closed loops)
    weave_deg = 4.0            # smooth heading swings (lane keeping), peak to peak, and their period
    weave_period_s = 8.0
    pulses = [[5.0, 1.0, 8.0]] # open-loop steering pulses [start_s, half_length_s, deg (left +)]
    mu = 0.3                   # surface friction from the start of this phase on
    grade_pct = 2.0            # road grade reached over this phase
    bank_deg = 1.0
    bumps = 3                  # Gaussian bumps (height) spread over the phase
    bump_height_m = 0.03
    bump_width_m = 1.5
    roll_bumps_deg = 0.0       # one-sided bumps: roll amplitude
    outage_at_s = 2.0          # a GNSS outage of outage_s (40 s) starts here
    label = "launch"
"""

from __future__ import annotations

import datetime as _dt
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from vehnav import frames, gpstime
from vehnav.sim.dynamics import DriverInputs, DynamicsResult, VehicleParams, integrate
from vehnav.sim.profiles import Bumps, Schedule
from vehnav.sim.trajectory import Trajectory

_DEG = math.pi / 180.0


class ScenarioError(ValueError):
    """A scenario description problem (file and key in the message)."""


@dataclass
class Phase:
    duration_s: float
    speed_mps: float | None = None
    ramp_at_s: float = 0.0
    ramp_s: float | None = None
    turn_deg: float = 0.0
    turn_at_s: float = 0.0
    turn_s: float | None = None
    turn_constant_rate: bool = False   # constant turn rate with 2 s smooth entry/exit (closed loops)
    pulses: list = field(default_factory=list)
    mu: float | None = None
    grade_pct: float | None = None
    bank_deg: float | None = None
    bumps: int = 0
    bump_height_m: float = 0.03
    bump_width_m: float = 1.5
    roll_bumps_deg: float = 0.0
    weave_deg: float = 0.0         # lane-keeping / lane-change heading swings (peak to peak)
    weave_period_s: float = 8.0
    outage_at_s: float | None = None
    outage_s: float = 40.0
    outage_label: str = ""
    label: str = ""


@dataclass
class Scenario:
    name: str
    phases: list[Phase]
    start_gps_time: str = "2010-07-01T16:00:00"
    lat_deg: float = 51.08
    lon_deg: float = -114.13
    h_m: float = 1100.0
    azimuth_deg: float = 0.0
    mu: float = 0.9
    grade_pct: float = 0.0
    bank_deg: float = 0.0

    @property
    def t0_gps_s(self) -> float:
        return gpstime.t_gps_s_from_datetime(_dt.datetime.fromisoformat(self.start_gps_time))

    @property
    def duration_s(self) -> float:
        return float(sum(p.duration_s for p in self.phases))


# --- vehicle geometry (v frame, relative to the CG) and mounting ----------------------
@dataclass(frozen=True)
class Geometry:
    """Sensor positions in the v frame relative to the CG, and the true mounting angles."""

    imu_v_m: tuple = (0.0, -0.30, 1.25)          # roof
    glyrs_v_m: tuple = (0.10, 0.00, -0.10)       # chassis, near the CG
    antenna_v_m: tuple = (0.0, -0.10, 1.50)      # roof, above the IMU
    b_to_v_deg: tuple = (0.8, -1.2, 2.5)         # eq (1): alpha, beta, gamma
    b_to_gy_deg: tuple = (-1.5, 1.0, -3.0)       # eq (2)

    def R_v_b(self) -> np.ndarray:
        return frames.misalignment_dcm(*(np.radians(self.b_to_v_deg)))

    def R_gy_b(self) -> np.ndarray:
        return frames.misalignment_dcm(*(np.radians(self.b_to_gy_deg)))

    def lever_b(self, point_v_m, p: VehicleParams | None = None) -> np.ndarray:
        """Lever arm IMU -> point, in b, of a point given in v relative to the CG."""
        d_v = np.asarray(point_v_m, float) - np.asarray(self.imu_v_m, float)
        return self.R_v_b().T @ d_v

    def wheel_centres_v(self, p: VehicleParams) -> np.ndarray:
        """FL, FR, RL, RR wheel centres in v relative to the CG, (4, 3)."""
        z = p.wheel_radius_m - p.cg_height_m
        ht = 0.5 * p.track_m
        return np.array([[-ht, p.cg_to_front_m, z], [ht, p.cg_to_front_m, z],
                         [-ht, -p.cg_to_rear_m, z], [ht, -p.cg_to_rear_m, z]])

    def rear_axle_v(self, p: VehicleParams) -> np.ndarray:
        return np.array([0.0, -p.cg_to_rear_m, p.wheel_radius_m - p.cg_height_m])


@dataclass
class Road:
    """Road and surface along the distance travelled s [m]."""

    grade: Schedule
    bank: Schedule
    mu: Schedule
    bumps_h: Bumps
    bumps_roll: Bumps

    def height(self, s):
        return self.grade.integral(s) + self.bumps_h.value(s)

    def slope(self, s):
        return self.grade.value(s) + self.bumps_h.derivative(s)

    def roll(self, s):
        return self.bank.value(s) + self.bumps_roll.value(s)


@dataclass
class BuiltScenario:
    scenario: Scenario
    params: VehicleParams
    geometry: Geometry
    road: Road
    dyn: DynamicsResult
    s_m: np.ndarray                 # distance travelled at the knots
    trajectory: Trajectory
    outages_rel_s: list             # (start, end, label) relative to the drive start
    t0_gps_s: float


def _driver(sc: Scenario):
    speed, heading, pulse = Schedule(0.0), Schedule(sc.azimuth_deg * _DEG), Schedule(0.0)
    rate = Schedule(0.0)          # constant-rate turns: heading += integral of this
    u_now, t0 = 0.0, 0.0
    starts = []
    outages = []
    for p in sc.phases:
        starts.append(t0)
        if p.speed_mps is not None:
            ramp = p.ramp_s if p.ramp_s is not None else p.duration_s - p.ramp_at_s
            speed.add(t0 + p.ramp_at_s, ramp, p.speed_mps - u_now)
            u_now = p.speed_mps
        if p.turn_deg:
            ts = p.turn_s if p.turn_s is not None else p.duration_s - p.turn_at_s
            if p.turn_constant_rate:
                ramp = min(2.0, 0.25 * ts)
                w = p.turn_deg * _DEG / (ts - ramp)
                rate.add(t0 + p.turn_at_s, ramp, w)
                rate.add(t0 + p.turn_at_s + ts - ramp, ramp, -w)
            else:
                heading.add(t0 + p.turn_at_s, ts, p.turn_deg * _DEG)
        if p.weave_deg:
            n_half = max(int(p.duration_s // (0.5 * p.weave_period_s)) - 1, 2)
            half = 0.5 * p.weave_period_s
            amp = p.weave_deg * _DEG
            for j in range(n_half):
                d = 0.5 * amp if j == 0 else (-amp if j % 2 else amp)
                heading.add(t0 + 0.25 * half + j * half, half, d)
            heading.add(t0 + 0.25 * half + n_half * half, half, 0.5 * amp if n_half % 2 else -0.5 * amp)
        for at, half, deg in p.pulses:
            pulse.add(t0 + at, half, deg * _DEG)
            pulse.add(t0 + at + half, half, -deg * _DEG)
        if p.outage_at_s is not None:
            outages.append((t0 + p.outage_at_s, t0 + p.outage_at_s + p.outage_s, p.outage_label or p.label))
        t0 += p.duration_s
    return speed, heading, rate, pulse, starts, outages


def _road(sc: Scenario, speed: Schedule, starts: list[float]) -> Road:
    s_at = [float(speed.integral(t)) for t in starts] + [float(speed.integral(sc.duration_s))]
    grade, bank, mu = Schedule(sc.grade_pct / 100.0), Schedule(sc.bank_deg * _DEG), Schedule(sc.mu)
    g_now, b_now, m_now = sc.grade_pct / 100.0, sc.bank_deg * _DEG, sc.mu
    bc, ba, bw, rc, ra, rw = [], [], [], [], [], []
    for i, p in enumerate(sc.phases):
        s0, s1 = s_at[i], s_at[i + 1]
        length = max(min(0.8 * (s1 - s0), 80.0), 5.0)
        if p.grade_pct is not None:
            grade.add(s0, length, p.grade_pct / 100.0 - g_now)
            g_now = p.grade_pct / 100.0
        if p.bank_deg is not None:
            bank.add(s0, length, p.bank_deg * _DEG - b_now)
            b_now = p.bank_deg * _DEG
        if p.mu is not None:
            mu.add(s0, 3.0, p.mu - m_now)
            m_now = p.mu
        signs = (1.0, -0.6, 0.8, -0.4, 1.0, -0.8)
        for j in range(p.bumps):
            bc.append(s0 + (j + 0.5) / p.bumps * (s1 - s0))
            ba.append(p.bump_height_m * signs[j % len(signs)])
            bw.append(p.bump_width_m)
            if p.roll_bumps_deg:
                rc.append(s0 + (j + 0.8) / p.bumps * (s1 - s0))
                ra.append(p.roll_bumps_deg * _DEG * signs[(j + 1) % len(signs)])
                rw.append(2.0 * p.bump_width_m)
    arr = np.asarray
    return Road(grade, bank, mu, Bumps(arr(bc, float), arr(ba, float), arr(bw, float)),
                Bumps(arr(rc, float), arr(ra, float), arr(rw, float)))


def build(sc: Scenario, rate_hz: float = 100.0, params: VehicleParams | None = None,
          geometry: Geometry | None = None, duration_s: float | None = None) -> BuiltScenario:
    """Run the scenario through the dynamics and build the IMU truth (knots at ``rate_hz``).

    ``duration_s`` cuts the drive short: the schedules and the road are those of the whole
    scenario, so a cut drive is the same drive up to the cut; outages past it are dropped.
    """
    p = params or VehicleParams()
    geo = geometry or Geometry()
    dt = 1.0 / rate_hz
    dur = sc.duration_s if duration_s is None else min(float(duration_s), sc.duration_s)
    n = int(round(dur * rate_hz)) + 1
    t_half = np.arange(2 * n - 1) * (0.5 * dt)
    speed, heading, rate, pulse, starts, outages = _driver(sc)
    road = _road(sc, speed, starts)
    s_half = speed.integral(t_half)
    u = speed.value(t_half)
    if np.any(u < -1e-12):
        raise ScenarioError(f"scenario {sc.name!r}: the speed schedule goes negative")
    inputs = DriverInputs(t_s=t_half, u_mps=np.maximum(u, 0.0), du_mps2=speed.derivative(t_half),
                          az_ref_rad=heading.value(t_half) + rate.integral(t_half),
                          yaw_rate_ref_radps=-(heading.derivative(t_half) + rate.value(t_half)),
                          steer_pulse_rad=pulse.value(t_half), mu=road.mu.value(s_half),
                          grade=road.slope(s_half), bank=road.roll(s_half))
    lat0, lon0 = sc.lat_deg * _DEG, sc.lon_deg * _DEG
    dyn = integrate(p, inputs, lat0, lon0, sc.azimuth_deg * _DEG, sc.h_m)
    s_k = s_half[::2] - dyn.lag_distance_m      # distance actually travelled
    # CG: height follows the road; v-frame attitude = road (grade, bank, bumps) + suspension
    h_cg = sc.h_m + road.height(s_k) + p.cg_height_m
    roll_v = road.roll(s_k) + dyn.roll_susp_rad
    pitch_v = np.arctan(road.slope(s_k)) + dyn.pitch_susp_rad
    R_e_v = frames.R_e_b_from_rpa(dyn.lat_rad, dyn.lon_rad, roll_v, pitch_v, dyn.az_rad)
    r_cg_e = frames.llh_to_ecef(np.stack([dyn.lat_rad, dyn.lon_rad, h_cg], axis=-1))
    r_imu_e = r_cg_e + R_e_v @ np.asarray(geo.imu_v_m, float)
    R_e_b = R_e_v @ geo.R_v_b()
    rpa_b = frames.rpa_from_R_e_b(R_e_b, r_imu_e)
    traj = Trajectory(dyn.t_s, r_imu_e, rpa_b)
    outages = [o for o in outages if o[1] <= dyn.t_s[-1] + 1e-9]
    return BuiltScenario(scenario=sc, params=p, geometry=geo, road=road, dyn=dyn, s_m=s_k, trajectory=traj,
                         outages_rel_s=outages, t0_gps_s=sc.t0_gps_s)


# --- TOML ------------------------------------------------------------------------------
def _from_dict(cls, d: dict, where: str):
    names = {f.name for f in fields(cls)}
    for k in d:
        if k not in names:
            raise ScenarioError(f"{where}: unknown key {k!r} (expected one of {sorted(names)})")
    try:
        return cls(**d)
    except TypeError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def scenario_to_toml(sc: Scenario) -> str:
    """TOML text of a scenario (the inverse of `scenario_from_toml`; defaults left out)."""
    import tomli_w

    head = {f.name: getattr(sc, f.name) for f in fields(Scenario) if f.name != "phases"}
    default = Phase(duration_s=0.0)
    phases = []
    for p in sc.phases:
        d = {}
        for f in fields(Phase):
            v = getattr(p, f.name)
            if f.name == "duration_s" or v != getattr(default, f.name):
                d[f.name] = [list(x) for x in v] if f.name == "pulses" else v
        phases.append(d)
    return tomli_w.dumps({"scenario": head, "phase": phases})


def scenario_from_toml(path: str | Path) -> Scenario:
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    head = dict(raw.get("scenario", {}))
    phases = [_from_dict(Phase, ph, f"{path} [[phase]] #{i + 1}") for i, ph in enumerate(raw.get("phase", []))]
    for i, ph in enumerate(phases):
        if not (isinstance(ph.duration_s, (int, float)) and ph.duration_s > 0):
            raise ScenarioError(f"{path} [[phase]] #{i + 1}: duration_s must be a positive number of seconds")
    if not phases:
        raise ScenarioError(f"{path}: no [[phase]] tables")
    head.setdefault("name", path.stem)
    return _from_dict(Scenario, {**head, "phases": phases}, f"{path} [scenario]")


def simulate_paper(out_dir, seed: int = 0, duration_s: float | None = None):
    """`vehnav.sim.simulate.simulate_paper`, also reachable here (the bench's entry point)."""
    from vehnav.sim.simulate import simulate_paper as _sim

    return _sim(out_dir, seed, duration_s)
