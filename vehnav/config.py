"""Drive configuration: ``drive.toml`` loaded into frozen dataclasses (SI units inside).

The TOML uses the units of data sheets, written in the key name (``gyro_arw_deg_per_sqrt_h``,
``acc_bias_sigma_mg``, ``mount_deg``); the dataclasses hold SI values with SI names
(``gyro_arw_rad_per_sqrt_s``, ``acc_bias_sigma_mps2``, ``mount_rad``). Unknown keys, missing
required keys, values of the wrong type and values outside their bounds (`Key`: every
sigma, random walk, time constant and rate > 0 -- a zero would reach GTSAM as a singular
noise model --, implausibly small noise, lever arms over 10 m, mounting angles beyond 30 deg,
a base position off the Earth's surface) are a `ConfigError` naming the file, the line,
the table, the key, the number found and what was expected. `SCHEMA` is the single description of the format;
`example_toml` prints a complete, commented example.

Tables (all keys listed in `SCHEMA`)::

    [drive]     name, description
    [files]     imu, wheels, glyrs, rover_obs, base_obs, nav, gnss_fix, truth
    [sensors]   imu, wheels, glyrs, gnss, gnss_fix     (true/false: which streams exist)
    [imu]       rate, white noise (ARW, VRW), Gauss-Markov biases, optional scale factors
    [glyrs]     rate, Table 1 per-sample sigmas, Gauss-Markov biases, lever arm, mounting
    [wheels]    rate, Table 1 sigma, scale prior, rear-axle lever arm, mounting, time_offset_s
    [gnss]      antenna lever arm, base position, mask, observation sigmas, rates
    [vehicle]   b -> v mounting and constraint point (the constraint strategies without wheels)
    [truth]     time_offset_s (the reference's clock onto the fixes'; evaluation only)
    [[outage]]  start_gps_s, end_gps_s, label      (GNSS dropped by the estimators inside)
    [estimator] node rate, GL/YRS update interval, and the option sub-tables [estimator.*]
                (`vehnav.options`)
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import tomli_w

from vehnav import frames
from vehnav.options import Options, options_from_table
from vehnav.toml_errors import ConfigError, TomlContext  # noqa: F401  (re-exported)

_DEG = math.pi / 180.0
_MG = frames.G0_MPS2 * 1e-3


# --- dataclasses (SI) ------------------------------------------------------------------
@dataclass(frozen=True)
class DriveInfo:
    name: str = ""
    description: str = ""


@dataclass(frozen=True)
class Files:
    imu: str = "imu.csv"
    wheels: str = "wheels.csv"
    glyrs: str = "glyrs.csv"
    rover_obs: str = "rover.obs"
    base_obs: str = "base.obs"
    nav: str = "nav.nav"
    gnss_fix: str = "gnss_fix.csv"
    truth: str = "truth.csv"
    speed: str = "speed.csv"


@dataclass(frozen=True)
class Sensors:
    imu: bool = True
    wheels: bool = False
    glyrs: bool = False
    gnss: bool = False
    gnss_fix: bool = False
    speed: bool = False          # one vehicle speed (speed.csv; its spec is the [wheels] table)


@dataclass(frozen=True)
class ImuSpec:
    rate_hz: float
    gyro_arw_rad_per_sqrt_s: float          # white noise root PSD
    acc_vrw_mps_per_sqrt_s: float           # white noise root PSD
    gyro_bias_sigma_radps: float            # first-order Gauss-Markov steady-state sigma
    gyro_bias_tau_s: float
    acc_bias_sigma_mps2: float              # first-order Gauss-Markov steady-state sigma
    acc_bias_tau_s: float
    gyro_scale_sigma: float = 0.0           # random constant, dimensionless
    acc_scale_sigma: float = 0.0
    time_offset_s: float = 0.0              # added to every IMU stamp on reading (GPST = stamp + offset)


@dataclass(frozen=True)
class GlyrsSpec:
    rate_hz: float
    gl1_sigma_mps2: float                   # Table 1, per sample
    gl2_sigma_mps2: float                   # Table 1, per sample
    yrs_sigma_radps: float                  # Table 1, per sample
    gl_bias_sigma_mps2: float               # Gauss-Markov
    gl_bias_tau_s: float
    yrs_bias_sigma_radps: float             # Gauss-Markov
    yrs_bias_tau_s: float
    lever_b_m: tuple[float, float, float]   # IMU -> GL/YRS unit, in b
    mount_rad: tuple[float, float, float]   # a-priori b->GY misalignment (alpha, beta, gamma), eq (2)
    mount_sigma_rad: tuple[float, float, float]

    def gl_white_mps2_per_sqrt_hz(self) -> tuple[float, float]:
        """Root PSD of GL1/GL2 white noise from the per-sample sigma at ``rate_hz``."""
        return (self.gl1_sigma_mps2 / math.sqrt(self.rate_hz), self.gl2_sigma_mps2 / math.sqrt(self.rate_hz))


# slip compliance priors (strategy 5). A driven wheel's slip ratio per m/s^2 of traction is
# m / (C_kappa F_z): with a longitudinal stiffness C_kappa of 10-30 per unit load and half
# the weight on the axle, 0.007-0.02 per m/s^2; a rear slip angle per m/s^2 of lateral
# specific force is m l_f / (L C_alpha,r), 0.002-0.01 rad (0.1-0.6 deg) for cars.
SLIP_SIGMA_DRIVEN = 0.02            # 1/(m/s^2): covers the range above
SLIP_SIGMA_UNDRIVEN = 0.002         # 1/(m/s^2): an undriven axle's traction slip (rolling resistance only)
DEFAULT_LATERAL_COMPLIANCE_SIGMA = 0.01   # rad/(m/s^2)
DRIVE_AXLES = ("front", "rear", "all", "unknown")


@dataclass(frozen=True)
class WheelSpec:
    rate_hz: float
    sigma_mps: float                        # Table 1, per sample, each wheel
    rear_axle_lever_b_m: tuple[float, float, float]  # IMU -> rear-axle centre, in b
    mount_rad: tuple[float, float, float]   # a-priori b->v misalignment (alpha, beta, gamma), eq (1)
    mount_sigma_rad: tuple[float, float, float]
    scale_prior: float = 1.0                # WSS scale S, random constant
    scale_sigma: float = 0.02
    # strategy 5's slip compliances (`vehnav.models.slip_compliance`), random constants
    drive_axle: str = "unknown"             # "front", "rear", "all" or "unknown": sets the default below
    lateral_slip_compliance_rad_per_mps2: float = 0.0    # rear slip angle per m/s^2 of lateral force
    lateral_slip_compliance_sigma_rad_per_mps2: float = DEFAULT_LATERAL_COMPLIANCE_SIGMA
    drive_slip_compliance_per_mps2: float = 0.0          # rear-wheel slip ratio per m/s^2 of traction
    drive_slip_compliance_sigma_per_mps2: float | None = None   # None: by drive_axle (set at construction)
    brake_slip_compliance_per_mps2: float = 0.0          # the same per m/s^2 of braking
    brake_slip_compliance_sigma_per_mps2: float = SLIP_SIGMA_DRIVEN
    # the wheel speeds onto the GNSS fixes' clock: added to every wheels.csv (and speed.csv)
    # stamp on reading; a logger's own clock or a CAN latency (the comma2k19 importer
    # measures it against the fixes, `vehnav.io.importers.speed_lag`)
    time_offset_s: float = 0.0

    def __post_init__(self):
        # k_drive's prior sigma by the drive axle unless given: the rear wheels (eq (9)'s)
        # of a front-driven car do not slip in traction
        if self.drive_slip_compliance_sigma_per_mps2 is None:
            object.__setattr__(self, "drive_slip_compliance_sigma_per_mps2",
                               SLIP_SIGMA_UNDRIVEN if self.drive_axle == "front" else SLIP_SIGMA_DRIVEN)

    def slip_compliance_prior(self) -> tuple[float, float, float]:
        """``(k_lat, k_drive, k_brake)`` prior means."""
        return (self.lateral_slip_compliance_rad_per_mps2, self.drive_slip_compliance_per_mps2,
                self.brake_slip_compliance_per_mps2)

    def slip_compliance_sigma(self) -> tuple[float, float, float]:
        """Their prior sigmas."""
        return (self.lateral_slip_compliance_sigma_rad_per_mps2, self.drive_slip_compliance_sigma_per_mps2,
                self.brake_slip_compliance_sigma_per_mps2)


@dataclass(frozen=True)
class VehicleSpec:
    """The vehicle body for the constraint strategies on a drive without wheels
    (`vehnav.strategies`); with [wheels] its mounting and rear-axle lever arm are these."""

    mount_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)   # a-priori b->v misalignment, eq (1)
    mount_sigma_rad: tuple[float, float, float] = (3 * _DEG, 3 * _DEG, 3 * _DEG)
    nhc_lever_b_m: tuple[float, float, float] = (0.0, 0.0, 0.0)   # IMU -> rear-axle centre, in b


@dataclass(frozen=True)
class GnssSpec:
    antenna_lever_b_m: tuple[float, float, float]    # IMU -> antenna phase centre, in b
    base_ecef_m: tuple[float, float, float] | None = None  # None: from the base RINEX header
    elevation_mask_rad: float = 10.0 * _DEG
    code_sigma_m: float = 0.5               # undifferenced, zenith
    phase_sigma_m: float = 0.003            # undifferenced, zenith
    doppler_sigma_hz: float = 0.1           # undifferenced, zenith
    rover_rate_hz: float = 1.0
    base_rate_hz: float = 1.0
    # time-correlated part of the code/phase error budget (the data sheet of the receiver
    # and site; `vehnav.gnss.dd` turns it into the DD covariance). The sigmas above are the
    # total per observation; ``multipath_share`` of their variance is a first-order
    # Gauss-Markov process per satellite and receiver with the time constants below, the
    # rest white.
    multipath_share: float = 0.0            # dimensionless, 0..1
    multipath_tau_rover_s: float = 1.0
    multipath_tau_base_s: float = 1.0
    multipath_l1_l2_correlation: float = 0.0  # correlation of the multipath [m] between L1 and L2
    # residual differential ionosphere of a short baseline: zenith L1 delay difference per
    # baseline length (mm/km = ppm), mapped by the thin-shell obliquity; a slowly varying
    # error common to all satellites (a bias over an estimator's averaging time)
    iono_gradient_ppm: float = 0.0
    # zenith L1 ionospheric delay (not modelled by the estimators): over a baseline the two
    # receivers see a satellite at slightly different elevations, hence obliquities
    iono_zenith_l1_m: float = 0.0
    # loose fixes (gnss_fix.csv): the share of each fix's variance that is first-order
    # Gauss-Markov with time constant fix_tau_s (the rest white); `vehnav.gnss.loose`
    # inflates it over the estimator's averaging window as the DD path does
    fix_correlated_share: float = 0.0       # dimensionless, 0..1
    fix_tau_s: float = 10.0


@dataclass(frozen=True)
class TruthSpec:
    """The reference (truth.csv) of a real drive: ``time_offset_s`` is added to its stamps
    on reading (`vehnav.io.drive_dir.read_drive`), putting a reference that runs on its own
    clock onto the GNSS fixes' clock, the clock of every solution. Evaluation only: no
    estimator reads truth.csv. The comma2k19 importer measures it (`docs/importers.md`)."""

    time_offset_s: float = 0.0


@dataclass(frozen=True)
class Outage:
    start_gps_s: float
    end_gps_s: float
    label: str = ""


@dataclass(frozen=True)
class DriveConfig:
    drive: DriveInfo = DriveInfo()
    files: Files = Files()
    sensors: Sensors = Sensors()
    imu: ImuSpec | None = None
    glyrs: GlyrsSpec | None = None
    wheels: WheelSpec | None = None
    gnss: GnssSpec | None = None
    vehicle: VehicleSpec | None = None
    truth: TruthSpec | None = None
    outages: tuple[Outage, ...] = ()
    estimator: Options = Options()
    source: str = field(default="", compare=False)  # the file it was read from, for messages


# --- schema ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Key:
    """One TOML key: its SI field, expected kind, unit text, and the factor TOML -> SI.

    The bounds are checked at load, in the TOML's units (each component of a vec3):
    ``positive`` (> 0: a sigma, a time constant or a rate that is 0 would reach GTSAM as a
    singular noise model), ``lo``/``hi`` (a closed physical range), ``max_norm`` (the length
    of a vec3), ``tiny`` (a positive value below it is refused as implausibly small; the
    reason is ``why``) and ``check`` (a further test of the value: the problem, or None).
    """

    toml: str
    field: str
    kind: str            # "float", "str", "bool", "vec3", "int"
    unit: str
    required: bool = True
    factor: float = 1.0
    help: str = ""
    positive: bool = False
    lo: float | None = None
    hi: float | None = None
    max_norm: float | None = None
    tiny: float | None = None
    why: str = ""
    check: Callable[[Any], str | None] | None = None


# --- physical ranges of drive.toml values (TOML units), with their one-line reasons ----
MAX_LEVER_M = 10.0          # a lever arm on a road vehicle is shorter than the vehicle; more is a unit slip (mm, cm)
MAX_MOUNT_DEG = 30.0        # a sensor mounted more than 30 deg off its a-priori axes is a sign or unit slip (rad?)
MAX_MOUNT_SIGMA_DEG = 30.0  # the mounting models linearize small angles; a sigma above 30 deg means "unknown axes"
MIN_GYRO_ARW_DEG_PER_SQRT_H = 1e-5   # 10x below strategic-grade gyros (~1e-4 deg/sqrt(h))
MIN_ACC_VRW_MPS_PER_SQRT_H = 1e-5    # 60x below strategic-grade accelerometers (1 ug/sqrt(Hz) = 6e-4 m/s/sqrt(h))
MIN_GL_SIGMA_MPS2 = 1e-4    # per 20-Hz sample: 10x below a navigation-grade accelerometer's white noise
MIN_YRS_SIGMA_DEG_PER_S = 1e-5  # per 20-Hz sample: 10x below a navigation-grade gyro's white noise
MIN_WHEEL_SIGMA_MPS = 1e-4  # 100x below the speed quantum of wheel-speed sensors (about 1 cm/s)
MIN_CODE_SIGMA_M = 0.01     # below the code noise of any receiver (carrier-smoothed, geodetic: ~5 cm)
MIN_PHASE_SIGMA_M = 1e-4    # 0.1 mm: 1/2000 cycle, 10x below a geodetic receiver's phase noise (~1 mm)
MIN_DOPPLER_SIGMA_HZ = 1e-3  # 0.2 mm/s: below the Doppler noise of geodetic receivers (~0.01 Hz)
BASE_HEIGHT_BAND_M = 10_000.0  # a base station is within 10 km of the WGS84 ellipsoid (|h| <= 10 km)
MAX_WHEEL_OFFSET_S = 1.0    # [wheels] time_offset_s: CAN latencies are tens of ms
MAX_TRUTH_OFFSET_S = 10.0   # [truth] time_offset_s: within 10 s (leap seconds are 18 s)
WHEEL_SCALE_RANGE = (0.5, 1.5)  # a WSS scale that far from 1 is a unit slip (km/h for m/s is 3.6), not a tyre


def _base_on_earth(v) -> str | None:
    """The problem with ``base_ecef_m`` (metres, ECEF) unless it is within 10 km of the WGS84 surface."""
    import numpy as np

    from vehnav import frames

    r = math.sqrt(sum(float(x) ** 2 for x in v))
    if r < 1e6:   # far inside the Earth: the height formula is meaningless there
        return (f"is {r / 1000:.3f} km from the Earth's centre: expected an ECEF position in metres "
                f"on the Earth's surface (about 6357-6378 km)")
    h = float(frames.ecef_to_llh(np.asarray(v, dtype=float))[2])
    if abs(h) > BASE_HEIGHT_BAND_M:
        return (f"is {r / 1000:.3f} km from the Earth's centre, {h / 1000:.3f} km above the WGS84 ellipsoid: "
                f"expected a point within {BASE_HEIGHT_BAND_M / 1000:.0f} km of the surface (ECEF in metres?)")
    return None


def _lever_key(name: str) -> Key:
    """A lever arm in b [m] (TOML key and field ``name``), at most `MAX_LEVER_M` long."""
    return Key(name, name, "vec3", "m, [x, y, z] in b", max_norm=MAX_LEVER_M,
               why="a lever arm on a road vehicle is shorter (mm or cm instead of m?)")


def _mount_keys() -> list[Key]:
    """A sensor's mounting angles of eqs (1)/(2) [deg] and their sigmas."""
    return [Key("mount_deg", "mount_rad", "vec3", "deg, [alpha, beta, gamma]", factor=_DEG,
                lo=-MAX_MOUNT_DEG, hi=MAX_MOUNT_DEG, why="a mounting that far off is a sign or unit slip (rad?)"),
            Key("mount_sigma_deg", "mount_sigma_rad", "vec3", "deg", factor=_DEG, positive=True,
                hi=MAX_MOUNT_SIGMA_DEG, why="the mounting model is linearized about small angles")]


_SCHEMA_LIST: list[tuple[str, type, list[Key]]] = [
    ("drive", DriveInfo, [
        Key("name", "name", "str", "text", False),
        Key("description", "description", "str", "text", False),
    ]),
    ("files", Files, [Key(k, k, "str", "file name in the drive directory", False)
                      for k in ("imu", "wheels", "glyrs", "rover_obs", "base_obs", "nav", "gnss_fix", "truth", "speed")]),
    ("sensors", Sensors, [Key(k, k, "bool", "true/false", False)
                          for k in ("imu", "wheels", "glyrs", "gnss", "gnss_fix", "speed")]),
    ("imu", ImuSpec, [
        Key("rate_hz", "rate_hz", "float", "Hz", positive=True),
        Key("gyro_arw_deg_per_sqrt_h", "gyro_arw_rad_per_sqrt_s", "float", "deg/sqrt(h)", factor=_DEG / 60.0,
            positive=True, tiny=MIN_GYRO_ARW_DEG_PER_SQRT_H, why="10x below strategic-grade gyros"),
        Key("acc_vrw_mps_per_sqrt_h", "acc_vrw_mps_per_sqrt_s", "float", "m/s/sqrt(h)", factor=1.0 / 60.0,
            positive=True, tiny=MIN_ACC_VRW_MPS_PER_SQRT_H, why="60x below strategic-grade accelerometers"),
        Key("gyro_bias_sigma_deg_per_h", "gyro_bias_sigma_radps", "float", "deg/h", factor=_DEG / 3600.0, positive=True),
        Key("gyro_bias_tau_s", "gyro_bias_tau_s", "float", "s", positive=True),
        Key("acc_bias_sigma_mg", "acc_bias_sigma_mps2", "float", "mg", factor=_MG, positive=True),
        Key("acc_bias_tau_s", "acc_bias_tau_s", "float", "s", positive=True),
        # used by the simulator only (the estimators do not estimate IMU scale factors): 0 allowed
        Key("gyro_scale_sigma_ppm", "gyro_scale_sigma", "float", "ppm", False, 1e-6, lo=0.0),
        Key("acc_scale_sigma_ppm", "acc_scale_sigma", "float", "ppm", False, 1e-6, lo=0.0),
        # a logging delay of the IMU against GNSS time (GPST of a sample = its stamp + this)
        Key("time_offset_s", "time_offset_s", "float", "s", False, lo=-1.0, hi=1.0),
    ]),
    ("glyrs", GlyrsSpec, [
        Key("rate_hz", "rate_hz", "float", "Hz", positive=True),
        Key("gl1_sigma_mps2", "gl1_sigma_mps2", "float", "m/s^2", positive=True, tiny=MIN_GL_SIGMA_MPS2,
            why="10x below a navigation-grade accelerometer per 20-Hz sample"),
        Key("gl2_sigma_mps2", "gl2_sigma_mps2", "float", "m/s^2", positive=True, tiny=MIN_GL_SIGMA_MPS2,
            why="10x below a navigation-grade accelerometer per 20-Hz sample"),
        Key("yrs_sigma_deg_per_s", "yrs_sigma_radps", "float", "deg/s", factor=_DEG, positive=True,
            tiny=MIN_YRS_SIGMA_DEG_PER_S, why="10x below a navigation-grade gyro per 20-Hz sample"),
        Key("gl_bias_sigma_mps2", "gl_bias_sigma_mps2", "float", "m/s^2", positive=True),
        Key("gl_bias_tau_s", "gl_bias_tau_s", "float", "s", positive=True),
        Key("yrs_bias_sigma_deg_per_s", "yrs_bias_sigma_radps", "float", "deg/s", factor=_DEG, positive=True),
        Key("yrs_bias_tau_s", "yrs_bias_tau_s", "float", "s", positive=True),
        _lever_key("lever_b_m"),
        *_mount_keys(),
    ]),
    ("wheels", WheelSpec, [
        Key("rate_hz", "rate_hz", "float", "Hz", positive=True),
        Key("sigma_mps", "sigma_mps", "float", "m/s", positive=True, tiny=MIN_WHEEL_SIGMA_MPS,
            why="100x below the speed quantum of wheel-speed sensors"),
        _lever_key("rear_axle_lever_b_m"),
        *_mount_keys(),
        Key("scale_prior", "scale_prior", "float", "dimensionless", False,
            lo=WHEEL_SCALE_RANGE[0], hi=WHEEL_SCALE_RANGE[1], why="a unit slip (km/h for m/s is 3.6), not a tyre"),
        Key("scale_sigma", "scale_sigma", "float", "dimensionless", False, positive=True),
        Key("drive_axle", "drive_axle", "str", "front, rear, all or unknown", False,
            check=lambda v: None if v in DRIVE_AXLES else f"is {v!r}: expected one of {', '.join(DRIVE_AXLES)}"),
        Key("lateral_slip_compliance_deg_per_mps2", "lateral_slip_compliance_rad_per_mps2", "float",
            "deg per m/s^2", False, _DEG, lo=-5.0, hi=5.0, why="cars: 0.1-0.6 deg per m/s^2"),
        Key("lateral_slip_compliance_sigma_deg_per_mps2", "lateral_slip_compliance_sigma_rad_per_mps2", "float",
            "deg per m/s^2", False, _DEG, positive=True, hi=5.0, why="cars: 0.1-0.6 deg per m/s^2"),
        *[Key(f"{w}_slip_compliance{sfx}_per_mps2", f"{w}_slip_compliance{sfx}_per_mps2", "float", "1 per m/s^2",
              False, positive=bool(sfx), lo=None if sfx else -0.2, hi=0.2, why="cars: 0.007-0.02 per m/s^2")
          for w in ("drive", "brake") for sfx in ("", "_sigma")],
        Key("time_offset_s", "time_offset_s", "float", "s, added to wheels.csv's (and speed.csv's) stamps", False,
            lo=-MAX_WHEEL_OFFSET_S, hi=MAX_WHEEL_OFFSET_S, why="a wheel-speed delay that long is a time-base slip "
            "(boot time, UTC?), not a CAN latency"),
    ]),
    ("gnss", GnssSpec, [
        _lever_key("antenna_lever_b_m"),
        Key("base_ecef_m", "base_ecef_m", "vec3", "m, ECEF [x, y, z]", False, check=_base_on_earth),
        Key("elevation_mask_deg", "elevation_mask_rad", "float", "deg", False, _DEG, lo=0.0, hi=90.0),
        Key("code_sigma_m", "code_sigma_m", "float", "m", False, positive=True, tiny=MIN_CODE_SIGMA_M,
            why="below the code noise of any receiver"),
        Key("phase_sigma_m", "phase_sigma_m", "float", "m", False, positive=True, tiny=MIN_PHASE_SIGMA_M,
            why="1/2000 cycle, 10x below a geodetic receiver's phase noise"),
        Key("doppler_sigma_hz", "doppler_sigma_hz", "float", "Hz", False, positive=True, tiny=MIN_DOPPLER_SIGMA_HZ,
            why="below the Doppler noise of geodetic receivers"),
        Key("rover_rate_hz", "rover_rate_hz", "float", "Hz", False, positive=True),
        Key("base_rate_hz", "base_rate_hz", "float", "Hz", False, positive=True),
        Key("multipath_share", "multipath_share", "float", "dimensionless, 0..1", False, lo=0.0, hi=1.0,
            help="share of the code/phase variance that is first-order Gauss-Markov multipath"),
        Key("multipath_tau_rover_s", "multipath_tau_rover_s", "float", "s", False, positive=True),
        Key("multipath_tau_base_s", "multipath_tau_base_s", "float", "s", False, positive=True),
        Key("multipath_l1_l2_correlation", "multipath_l1_l2_correlation", "float", "dimensionless, -1..1", False,
            lo=-1.0, hi=1.0),
        # 0: no residual ionosphere (the DD covariance and the estimators then leave it out)
        Key("iono_gradient_ppm", "iono_gradient_ppm", "float", "ppm (mm of zenith L1 delay per km)", False, lo=0.0),
        Key("iono_zenith_l1_m", "iono_zenith_l1_m", "float", "m (zenith L1 delay)", False, lo=0.0),
        Key("fix_correlated_share", "fix_correlated_share", "float", "dimensionless, 0..1", False, lo=0.0, hi=1.0,
            help="share of a loose fix's variance that is first-order Gauss-Markov (gnss_fix.csv)"),
        Key("fix_tau_s", "fix_tau_s", "float", "s", False, positive=True),
    ]),
    ("vehicle", VehicleSpec, [
        Key("mount_deg", "mount_rad", "vec3", "deg, [alpha, beta, gamma]", False, _DEG,
            lo=-MAX_MOUNT_DEG, hi=MAX_MOUNT_DEG, why="a mounting that far off is a sign or unit slip (rad?)"),
        Key("mount_sigma_deg", "mount_sigma_rad", "vec3", "deg", False, _DEG, positive=True,
            hi=MAX_MOUNT_SIGMA_DEG, why="the mounting model is linearized about small angles"),
        Key("nhc_lever_b_m", "nhc_lever_b_m", "vec3", "m, [x, y, z] in b", False, max_norm=MAX_LEVER_M,
            why="a lever arm on a road vehicle is shorter (mm or cm instead of m?)"),
    ]),
    ("truth", TruthSpec, [
        Key("time_offset_s", "time_offset_s", "float", "s, added to truth.csv's stamps", False, lo=-MAX_TRUTH_OFFSET_S,
            hi=MAX_TRUTH_OFFSET_S, why="a reference clock that far off is a time-system slip (leap seconds, UTC?)"),
    ]),
    ("outage", Outage, [
        Key("start_gps_s", "start_gps_s", "float", "s of GPS time"),
        Key("end_gps_s", "end_gps_s", "float", "s of GPS time"),
        Key("label", "label", "str", "text", False),
    ]),
]
SCHEMA: dict[str, tuple[type, list[Key]]] = {name: (cls, keys) for name, cls, keys in _SCHEMA_LIST}
_SENSOR_TABLES = {"imu": "imu", "glyrs": "glyrs", "wheels": "wheels", "gnss": "gnss"}




def _convert(ctx: TomlContext, table: str, k: Key, value: Any, index: int) -> Any:
    def bad(expected: str):
        return ctx.fail(table, k.toml, f"key '{k.toml}' must be {expected} ({k.unit}), got {type(value).__name__} {value!r}", index)

    if k.kind == "str":
        if not isinstance(value, str):
            raise bad("a string")
        return value
    if k.kind == "bool":
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if k.kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad("a number")
        if not math.isfinite(value):
            raise bad("a finite number")
        return float(value) * k.factor
    if k.kind == "vec3":
        if (not isinstance(value, list) or len(value) != 3
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in value)):
            raise bad("a list of 3 finite numbers")
        return tuple(float(x) * k.factor for x in value)
    raise AssertionError(k.kind)


def _fmt(x: float) -> str:
    return f"{x:g}"


def _bounds_problem(k: Key, value: Any) -> str | None:
    """What is wrong with a number (or vec3) of the right type against ``k``'s bounds, in TOML units."""
    if k.kind not in ("float", "vec3"):
        return None
    vec = k.kind == "vec3"
    xs = [float(x) for x in value] if vec else [float(value)]
    got = f"[{', '.join(_fmt(x) for x in xs)}]" if vec else _fmt(xs[0])
    each = " in every component" if vec else ""
    why = f": {k.why}" if k.why else ""
    if k.positive and not all(x > 0 for x in xs):
        zero = " (a zero sigma, time constant or rate cannot be used by the estimators)" if 0.0 in xs else ""
        return f"key '{k.toml}' must be > 0{each} ({k.unit}), got {got}{zero}"
    if (k.lo is not None and any(x < k.lo for x in xs)) or (k.hi is not None and any(x > k.hi for x in xs)):
        lo = "-inf" if k.lo is None else _fmt(k.lo)
        hi = "inf" if k.hi is None else _fmt(k.hi)
        return f"key '{k.toml}' must be within [{lo}, {hi}]{each} ({k.unit}), got {got}{why}"
    if k.max_norm is not None:
        n = math.sqrt(sum(x * x for x in xs))
        if n > k.max_norm:
            return f"key '{k.toml}' = {got} is {_fmt(n)} m long, more than {_fmt(k.max_norm)} m{why}"
    if k.tiny is not None and any(0 < x < k.tiny for x in xs):
        return (f"key '{k.toml}' = {got} ({k.unit}) is implausibly small (the least accepted is {_fmt(k.tiny)}"
                + (f": {k.why})" if k.why else ")"))
    if k.check is not None:
        problem = k.check(value)
        if problem:
            return f"key '{k.toml}' = {got} {problem}"
    return None


def _build(ctx: TomlContext, table: str, raw: Any, index: int = 0):
    cls, keys = SCHEMA[table]
    if not isinstance(raw, dict):
        raise ctx.fail(table, None, f"must be a table, got {type(raw).__name__}", index)
    by_toml = {k.toml: k for k in keys}
    for name in raw:
        if name not in by_toml:
            close = difflib.get_close_matches(name, list(by_toml), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else f" (expected one of: {', '.join(by_toml)})"
            raise ctx.fail(table, name, f"unknown key '{name}'{hint}", index)
    kwargs = {}
    for k in keys:
        if k.toml in raw:
            kwargs[k.field] = _convert(ctx, table, k, raw[k.toml], index)
            problem = _bounds_problem(k, raw[k.toml])
            if problem:
                raise ctx.fail(table, k.toml, problem, index)
        elif k.required:
            raise ctx.fail(table, None, f"missing key '{k.toml}' (expected {k.kind}, {k.unit})", index)
    return cls(**kwargs)


def parse_config(text: str, path: str = "<drive.toml>") -> DriveConfig:
    """Parse and validate the text of a drive.toml."""
    ctx = TomlContext(path, text)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    for name in raw:
        if name not in SCHEMA and name != "estimator":
            tables = [*SCHEMA, "estimator"]
            close = difflib.get_close_matches(name, tables, n=1)
            hint = f" (did you mean [{close[0]}]?)" if close else f" (expected one of: {', '.join(tables)})"
            raise ConfigError(f"{path}: unknown table [{name}]{hint}")
    parts: dict[str, Any] = {}
    for name in ("drive", "files", "sensors"):
        if name in raw:
            parts[name] = _build(ctx, name, raw[name])
    if "estimator" in raw:
        parts["estimator"] = options_from_table(ctx, raw["estimator"])
    sensors: Sensors = parts.get("sensors", Sensors())
    for name in _SENSOR_TABLES:
        present = getattr(sensors, name)
        if name in raw:
            parts[name] = _build(ctx, name, raw[name])
        elif present:
            raise ConfigError(f"{path}: [sensors] {name} = true but the table [{name}] is missing")
    if "vehicle" in raw:
        if "wheels" in raw:
            raise ctx.fail("vehicle", None, "[vehicle] is for drives without wheels: with [wheels] the b-v mounting "
                           "and the rear-axle lever arm are [wheels] mount_deg and rear_axle_lever_b_m")
        parts["vehicle"] = _build(ctx, "vehicle", raw["vehicle"])
    if "truth" in raw:
        parts["truth"] = _build(ctx, "truth", raw["truth"])
    if "outage" in raw:
        if not isinstance(raw["outage"], list):
            raise ctx.fail("outage", None, "must be an array of tables, written [[outage]]")
        outs = tuple(_build(ctx, "outage", o, i) for i, o in enumerate(raw["outage"]))
        for i, o in enumerate(outs):
            if not o.end_gps_s > o.start_gps_s:
                raise ctx.fail("outage", "end_gps_s", f"end_gps_s ({o.end_gps_s}) must be after start_gps_s ({o.start_gps_s})", i)
        parts["outages"] = outs
    return DriveConfig(source=path, **parts)


def load_config(path: str | Path) -> DriveConfig:
    """Load and validate ``drive.toml``; raises `ConfigError` naming file, line and key."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found (a drive directory needs a drive.toml)") from None
    return parse_config(text, str(path))


def config_to_dict(cfg: DriveConfig) -> dict[str, Any]:
    """The TOML tables of a `DriveConfig` (data-sheet units), the inverse of `parse_config`."""
    out: dict[str, Any] = {}

    def table(name: str, obj) -> dict[str, Any]:
        _, keys = SCHEMA[name]
        d = {}
        for k in keys:
            v = getattr(obj, k.field)
            if v is None:
                continue
            if k.kind == "float":
                v = v / k.factor if k.factor != 1.0 else v
            elif k.kind == "vec3":
                v = [x / k.factor if k.factor != 1.0 else x for x in v]
            d[k.toml] = v
        return d

    for name in ("drive", "files", "sensors", "imu", "glyrs", "wheels", "gnss", "vehicle", "truth"):
        obj = getattr(cfg, name)
        if obj is not None:
            out[name] = table(name, obj)
    # the two scalars always (data-sheet-like), the option tables only where changed
    est = cfg.estimator.to_dict(only_changed=True)
    out["estimator"] = {"node_rate_hz": cfg.estimator.node_rate_hz,
                        "glyrs_interval_s": cfg.estimator.glyrs_interval_s, **est}
    if cfg.outages:
        out["outage"] = [table("outage", o) for o in cfg.outages]
    return out


def dump_config(cfg: DriveConfig) -> str:
    """TOML text of a configuration (round-trips through `parse_config`)."""
    return tomli_w.dumps(config_to_dict(cfg))


def save_config(cfg: DriveConfig, path: str | Path) -> None:
    Path(path).write_text(dump_config(cfg), encoding="utf-8")


def vehicle_body(cfg: DriveConfig) -> tuple[tuple, tuple, tuple]:
    """``(mount_rad, mount_sigma_rad, lever_b_m)`` of the vehicle body the constraint
    strategies use: [wheels] (mounting, rear axle) when present, else [vehicle], else its defaults."""
    if cfg.wheels is not None:
        return cfg.wheels.mount_rad, cfg.wheels.mount_sigma_rad, cfg.wheels.rear_axle_lever_b_m
    v = cfg.vehicle or VehicleSpec()
    return v.mount_rad, v.mount_sigma_rad, v.nhc_lever_b_m


def replace(obj, **changes):
    """`dataclasses.replace`, re-exported for convenience."""
    return dataclasses.replace(obj, **changes)


def paper_config(**overrides: Any) -> DriveConfig:
    """The paper's sensor set: HG1700 IMU at 100 Hz, GL/YRS and rear WSS at 20 Hz with the
    Table 1 accuracies, 1 Hz rover GNSS; lever arms and mounting typical of a roof IMU."""
    cfg = DriveConfig(
        drive=DriveInfo(name="paper"),
        sensors=Sensors(imu=True, wheels=True, glyrs=True, gnss=True, gnss_fix=False),
        imu=ImuSpec(rate_hz=100.0, gyro_arw_rad_per_sqrt_s=0.125 * _DEG / 60.0,
                    acc_vrw_mps_per_sqrt_s=0.02 / 60.0, gyro_bias_sigma_radps=1.0 * _DEG / 3600.0,
                    gyro_bias_tau_s=3600.0, acc_bias_sigma_mps2=1.0 * _MG, acc_bias_tau_s=3600.0),
        glyrs=GlyrsSpec(rate_hz=20.0, gl1_sigma_mps2=0.065, gl2_sigma_mps2=0.071, yrs_sigma_radps=0.408 * _DEG,
                        gl_bias_sigma_mps2=0.05, gl_bias_tau_s=600.0, yrs_bias_sigma_radps=0.2 * _DEG,
                        yrs_bias_tau_s=600.0, lever_b_m=(0.0, 0.3, -1.2), mount_rad=(0.0, 0.0, 0.0),
                        mount_sigma_rad=(3 * _DEG, 3 * _DEG, 3 * _DEG)),
        wheels=WheelSpec(rate_hz=20.0, sigma_mps=0.05, rear_axle_lever_b_m=(0.0, -1.3, -1.5),
                         mount_rad=(0.0, 0.0, 0.0), mount_sigma_rad=(3 * _DEG, 3 * _DEG, 3 * _DEG)),
        gnss=GnssSpec(antenna_lever_b_m=(0.0, 0.2, 0.25)),
    )
    return dataclasses.replace(cfg, **overrides) if overrides else cfg


def example_toml() -> str:
    """A complete example drive.toml (the paper's sensor set)."""
    return dump_config(paper_config())


