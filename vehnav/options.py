"""Estimator options as data: every choice and tunable of the estimators, with its default.

One frozen dataclass per concern; `Options` holds them all. They are read from the
``[estimator]`` table of drive.toml (and its sub-tables ``[estimator.gnss]``,
``[estimator.ambiguity]``, ``[estimator.alignment]``, ``[estimator.filter]``,
``[estimator.vehicle]``, ``[estimator.incremental]``, ``[estimator.batch]``), or from an
``--options FILE.toml`` with the same tables, which overrides the drive's key by key.
Every solution directory gets an ``options.toml`` with the exact options used
(`Options.to_toml`), and `vehnav evaluate` reads it back.

Each field's ``metadata["why"]`` is its one-line reason; ``docs/options.md`` has the
measurement behind each default. Units are in the names (``_s``, ``_mps``, ``_cyc``, ``_m``).
Nothing here reads files or imports an estimator: `vehnav.config` parses the TOML
with these classes, and the estimators take an `Options` argument.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


def _opt(default, why: str, choices: tuple | None = None, positive: bool = False, nonnegative: bool = False):
    return field(default=default, metadata={"why": why, "choices": choices, "positive": positive,
                                            "nonnegative": nonnegative})


class _Checked:
    """Checks each field's choices and sign at construction (a `ValueError` naming it)."""

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            choices = f.metadata.get("choices")
            if choices and v not in choices:
                raise ValueError(f"{type(self).__name__}.{f.name}: expected one of {choices}, got {v!r}")
            if f.metadata.get("positive") and not v > 0:
                raise ValueError(f"{type(self).__name__}.{f.name}: must be > 0, got {v!r}")
            if f.metadata.get("nonnegative") and not v >= 0:
                raise ValueError(f"{type(self).__name__}.{f.name}: must be >= 0, got {v!r}")


@dataclass(frozen=True)
class GnssOptions(_Checked):
    """The one GNSS front end (`vehnav.gnss.frontend`): RINEX -> slips -> SPP -> DD."""

    filter_averaging_window_s: float = _opt(
        3.0, "DD covariance averaging time of the filter and the incremental solver (past epochs only)", positive=True)
    smoother_averaging_window_s: float = _opt(
        10.0, "DD covariance averaging time of the batch smoother (epochs on both sides)", positive=True)
    slip_doppler_threshold_cyc: float = _opt(
        math.inf, "Doppler-predicted phase slip test; off (inf): at 1 Hz it raises ~200 false arcs per true slip",
        positive=True)
    # --- loose coupling: gnss_fix.csv (`vehnav.gnss.loose`) ---------------------------------
    coupling: str = _opt("auto", "tight: DD from RINEX; loose: gnss_fix.csv; auto: loose when the drive has "
                         "gnss_fix.csv and no RINEX", choices=("auto", "tight", "loose"))
    loose_sigma_floor_m: float = _opt(
        0.01, "least position sigma per axis: RTK-fixed formal sigmas (mm) leave out multipath", positive=True)
    loose_vel_sigma_floor_mps: float = _opt(0.01, "least velocity sigma per axis (receiver Doppler velocity)",
                                            positive=True)
    loose_use_velocity: bool = _opt(True, "use the fixes' velocity columns when the file has them")
    loose_velocity_time: str = _opt(
        "interval", "the fixes' velocity is the mean over the interval ending at the stamp (vehnav's sample "
        "convention; RTKLIB's: drive 0708's lags its positions by half an epoch) or at the stamp",
        choices=("interval", "stamp"))
    loose_scale_fixed: float = _opt(1.0, "sigma scale of Q=1 (RTK fixed): the receiver's sigma, floored",
                                    positive=True)
    loose_scale_float: float = _opt(
        3.0, "sigma scale of Q=2 (RTK float): formal sigmas ignore the float ambiguities' slow bias", positive=True)
    loose_scale_sbas: float = _opt(2.0, "sigma scale of Q=3 (SBAS): formal sigmas ignore multipath and residual "
                                   "atmosphere", positive=True)
    loose_scale_dgps: float = _opt(2.0, "sigma scale of Q=4 (DGPS): as SBAS", positive=True)
    loose_scale_single: float = _opt(2.0, "sigma scale of Q=5 (single point): as SBAS, errors correlated over "
                                     "minutes", positive=True)
    loose_scale_ppp: float = _opt(1.0, "sigma scale of Q=6 (PPP): converged PPP sigmas are realistic", positive=True)
    loose_smoother_window_s: float = _opt(
        20.0, "batch smoother: averaging time of the fixes' correlated error (10 s left NEES ~2.4 up, seeds 11-13)",
        positive=True)
    loose_gate_prob: float = _opt(
        0.9999, "chi-square probability of the fix innovation gate (filter: reject; graph: Huber beyond it)",
        positive=True)
    loose_gate_reset: int = _opt(1, "filter: after this many fixes rejected in a row a failing one inflates the "
                                 "covariance and is used (the prediction, not the fixes, has gone wrong)",
                                 positive=True)
    loose_tracking_gap_intervals: float = _opt(
        2.5, "filter: tracking (a failing fix is a blunder) while the last accepted fix is at most this many node "
        "intervals old; after a longer gap a failing fix inflates the covariance", positive=True)


@dataclass(frozen=True)
class AmbiguityOptions(_Checked):
    """Integer ambiguity resolution of the filter and the incremental solver (the batch
    smoother uses ``ratio_threshold``, ``min_fixed``, ``hold_sigma_cyc`` and ``pin_sigma_cyc``)."""

    ratio_threshold: float = _opt(3.0, "LAMBDA ratio test threshold (RTKLIB's default)", positive=True)
    min_fixed: int = _opt(4, "partial fixing keeps at least this many DD ambiguities", positive=True)
    fixed_sigma_cyc: float = _opt(0.02, "a DD ambiguity with a smaller sigma counts as fixed", positive=True)
    hold_sigma_cyc: float = _opt(1e-3, "sigma of a held integer combination", positive=True)
    pin_sigma_cyc: float = _opt(1e-2, "prior on the first SD ambiguity of a frequency (pins the SD common mode)",
                                positive=True)
    new_amb_sigma_cyc: float = _opt(100.0, "diffuse prior of a new ambiguity (code-minus-phase is metres off)",
                                    positive=True)
    stale_s: float = _opt(120.0, "an ambiguity not observed for this long is dropped", positive=True)


@dataclass(frozen=True)
class AlignmentOptions(_Checked):
    """Initialisation of the filter and the incremental solver (`vehnav.ekf.init`)."""

    min_static_s: float = _opt(10.0, "shortest static span for a static alignment (else in-motion)", positive=True)
    max_align_s: float = _opt(60.0, "the static alignment averages at most this long", positive=True)
    outage_margin_s: float = _opt(20.0, "the alignment ends at least this long before the first outage")
    min_speed_mps: float = _opt(3.0, "in-motion alignment: heading from the course over ground above this speed",
                                positive=True)
    pos_sigma_m: float = _opt(10.0, "initial position sigma (code positioning)", positive=True)
    heading: str = _opt("auto", "static start: heading by gyrocompassing, from the GNSS velocity once moving, or "
                        "auto (gyrocompass when its predicted sigma is below max_gyrocompass_sigma_deg)",
                        choices=("auto", "gyrocompass", "gnss"))
    imu_noise_from_rest: bool = _opt(
        True, "raise [imu] ARW/VRW to the noise measured at standstills when larger (engine vibration: drive 0708's "
        "is 10x its data sheet); `vehnav.ins.rest_noise`")
    rest_noise_factor: float = _opt(2.0, "imu_noise_from_rest: only when the measured noise exceeds the declared "
                                    "this many times", positive=True)
    imu_noise_from_innovations: bool = _opt(
        True, "loose GNSS: scale [imu] ARW/VRW until the filter's position NIS/dof is 1 when it exceeds "
        "innovation_nis_trigger (vibration while driving); `vehnav.ins.innovation_noise`")
    innovation_nis_trigger: float = _opt(1.25, "imu_noise_from_innovations: the mean NIS/dof that triggers it",
                                         positive=True)
    max_innovation_noise_scale: float = _opt(10.0, "imu_noise_from_innovations: the largest noise factor",
                                             positive=True)
    imu_bias_from_gaps: bool = _opt(
        True, "loose GNSS: shorten the [imu] bias time constants until the first fix after short test gaps has "
        "NIS/dof 1, when it exceeds gap_nis_trigger (MEMS bias instability); `vehnav.ins.gap_noise`")
    gap_test_s: float = _opt(5.0, "imu_bias_from_gaps: the length of each test gap [s]", positive=True)
    gap_lead_s: float = _opt(20.0, "imu_bias_from_gaps: fixes needed before each test gap [s]", positive=True)
    gap_min_count: int = _opt(8, "imu_bias_from_gaps: fewest test gaps that make a test", positive=True)
    gap_nis_trigger: float = _opt(2.5, "imu_bias_from_gaps: the median NIS ratio that triggers it (99.9th "
                                  "percentile over 8 consistent gaps: 2.6)", positive=True)
    gap_fit_statistic: str = _opt(
        "mean", "imu_bias_from_gaps: what the time constant brings to 1 -- the mean NIS/dof of the gaps' first "
        "fixes (the mean square the sigma is for) or their median ratio (a typical gap)", choices=("mean", "median"))
    min_bias_tau_s: float = _opt(10.0, "imu_bias_from_gaps: the shortest bias time constant it sets [s]",
                                 positive=True)
    max_gyrocompass_sigma_deg: float = _opt(
        30.0, "auto: a gyrocompass heading sigma above this (a MEMS gyro's bias >> Earth rate) -> GNSS heading "
        "(30: the clip the static alignment always had)", positive=True)


@dataclass(frozen=True)
class FilterOptions(_Checked):
    """The paper's error-state Kalman filter (`vehnav.ekf`)."""

    samples_per_step: int = _opt(5, "IMU samples per mechanization step (20 Hz at 100 Hz)", positive=True)
    cov_steps: int = _opt(4, "covariance propagated every this many steps (0.2 s) and before each update",
                          positive=True)
    gradient_reuse_m: float = _opt(100.0, "gravity gradient recomputed after this much travel", positive=True)
    use_doppler: bool = _opt(True, "DD Doppler update at each epoch (the paper's observables)")
    dd_gate_prob: float = _opt(1 - 1e-6, "chi-square gate probability of the DD innovation test", positive=True)


@dataclass(frozen=True)
class VehicleOptions(_Checked):
    """Vehicle-sensor models of strategies 2-4 (`vehnav.ekf.updates`, `vehnav.graph.vehicle`).

    The filter and the incremental solver use this table; the batch smoother uses it with
    the two changes of `BatchOptions` (``case2_hold_bv_heading``, ``glyrs_noise``).
    """

    nhc_sigma_mps: float = _opt(0.1, "non-holonomic constraint sigma (the paper gives none)", positive=True)
    vertical_sigma_mps: float = _opt(0.1, "graph: WSS vertical row in cases II/III and GL/YRS vertical hold",
                                     positive=True)
    min_speed_mps: float = _opt(0.5, "case III: below this GL/YRS forward speed beta_r = 0 with variance 1 rad^2",
                                positive=True)
    glyrs_noise: str = _opt("per_sample", "graph: GL/YRS interval variance, Table 1 per sample (the filter's) "
                            "or white (per sample / n)", choices=("per_sample", "white"))
    case2_hold_bv_heading: bool = _opt(True, "case II: b-v heading held at its prior (not observable)")
    case3_hold_bv_heading: bool = _opt(True, "case III: b-v heading held at its prior (seen only through errors)")
    wss_yaw_rate: str = _opt("node", "graph: yaw rate of eqs (11)/(13), at the node or the interval mean",
                             choices=("node", "interval"))
    glyrs_method: str = _opt("trapezoid", "filter: eq (16) integration over the samples, or one Euler step",
                             choices=("trapezoid", "paper"))
    glyrs_vertical: str = _opt("hold", "filter: eq (16)'s vertical row held (dV_z/dt = 0), or as printed",
                               choices=("hold", "paper"))
    glyrs_lever: bool = _opt(True, "filter: eqs (16)/(17) at the GL/YRS point (its lever arm)")
    case2_lateral: str = _opt("rear", "filter: case II lateral velocity at the rear axle, or eq (13) as printed",
                              choices=("rear", "paper"))
    v0_mode: str = _opt("tied", "filter: eq (16)'s V0 error is the state's own (tied) or independent (paper)",
                        choices=("tied", "paper"))
    wss_glyrs_bias_columns: bool = _opt(True, "filter: GL/YRS bias columns in eq (24) (cases II/III)")
    zupt_at_standstill: bool = _opt(True, "filter: both rear wheels at 0 -> zero-velocity update")
    gate_sigma: float = _opt(5.0, "strategy 5: a constraint row whose innovation exceeds this many predicted "
                             "sigmas is violated and left out (filter, incremental, batch alike)", positive=True)
    adaptive_nhc_sigma_mps: float = _opt(0.01, "strategy 5: sigma of its lateral row at the rear axle, the slip "
                                         "compliance's model error aside [m/s]", positive=True)
    adaptive_vertical_sigma_mps: float = _opt(0.1, "strategy 5: sigma of its vertical row at the rear axle "
                                              "(the body's motion on its suspension) [m/s]", positive=True)
    slip_model_lateral_sigma_rad_per_mps2: float = _opt(
        0.00075, "strategy 5: model error of the lateral compliance (its rear slip angle's sigma per m/s^2 of "
        "lateral specific force, ~15 % of a car's): adds (this |f_x| v)^2 to the lateral row's variance")
    slip_model_forward_sigma_per_mps2: float = _opt(
        0.0015, "strategy 5: model error of the longitudinal compliance (slip ratio sigma per m/s^2 of "
        "traction or braking, ~12 % of a driven wheel's): adds (this |f_y| v)^2 to the forward row's variance")
    slip_road_load_mps2: float = _opt(0.12, "strategy 5: rolling resistance as a specific force (c_rr g; cars "
                                      "0.08-0.15), carried by the driven wheels with the drag (slip_road_drag_per_m) "
                                      "and not seen by the IMU: the slip ratio's traction is f_y + this + the drag "
                                      "[m/s^2]", nonnegative=True)
    slip_road_drag_per_m: float = _opt(3e-4, "strategy 5: aerodynamic drag over mass, rho C_d A / (2 m), times the "
                                       "wheel speed squared: the road load's speed-dependent part (cars 2-4e-4; "
                                       "0 for a constant road load) [1/m]", nonnegative=True)


@dataclass(frozen=True)
class ConstraintOptions(_Checked):
    """The constraint strategies ``"nhc"``, ``"nhc+wheels"``, ``"nhc+speed"`` (`vehnav.strategies`): all three
    estimators, once per ``[estimator] glyrs_interval_s`` (filter) or node (graph)."""

    nhc_sigma_mps: float = _opt(0.1, "lateral and vertical velocity sigma at the constraint point (the paper's "
                                "NHC value)", positive=True)
    wheels: str = _opt("rear", "nhc+wheels: the vehicle speed from the rear wheels (exact at the rear axle), the "
                       "front or all (read high in turns)", choices=("rear", "front", "all"))
    zupt_window_s: float = _opt(1.0, "standstill test window (IMU scatter, wheels) ending at the update", positive=True)
    zupt_gyro_std_radps: float = _opt(
        0.003, "standstill: scatter of the window's quarter means per gyro axis below this (real drives: at rest "
        "median 0.0014, moving at least 0.0024)", positive=True)
    zupt_acc_std_mps2: float = _opt(
        0.03, "standstill: the same per accelerometer axis (at rest median 0.01, moving at least 0.041)",
        positive=True)
    zupt_sigma_mps: float = _opt(0.01, "zero-velocity update sigma per axis", positive=True)
    zupt_confirm_mps: float = _opt(0.2, "graph: a standstill needs the node's predicted (initial) speed below this "
                                   "(a smooth launch looks still to the IMU; the filter gates against its prediction)",
                                   positive=True)
    zaru_sigma_floor_radps: float = _opt(1e-4, "zero-angular-rate update sigma: at least this (engine vibration), "
                                         "else ARW / sqrt(window)", positive=True)
    gate_prob: float = _opt(0.9999, "chi-square gate of each constraint update (filter; graph: Huber beyond it)",
                            positive=True)


@dataclass(frozen=True)
class IncrementalOptions(_Checked):
    """The fixed-lag iSAM2 solver (`vehnav.graph.online`)."""

    lag_s: float = _opt(5.0, "fixed-lag window (the real-time target in S4)", positive=True)
    relinearize_threshold: float = _opt(0.003, "tangent delta that relinearizes a variable (0.1 was too coarse)",
                                        positive=True)
    relinearize_skip: int = _opt(1, "relinearization check every this many updates", positive=True)
    use_doppler: bool = _opt(True, "DD Doppler factor at each epoch (the filter's Doppler update)")
    smoothed: bool = _opt(False, "also output each node as it leaves the window")
    compensate_imu: bool = _opt(True, "exact strapdown compensation of each IMU interval")
    cache_linearization: bool = _opt(True, "cache the Python factors' linearization")
    anchor_wide_keys: bool = _opt(True, "linearize each new factor at the drive-wide keys' current estimates "
                                  "(iSAM2's marginalization fixes their own linearization point for good)")
    iterate_above_m: float = _opt(0.5, "extra iSAM2 iterations when an epoch moves the newest position more")
    max_extra_iterations: int = _opt(4, "at most this many extra iterations")
    iteration_tol_m: float = _opt(1e-3, "extra iterations stop below this position change", positive=True)


@dataclass(frozen=True)
class BatchOptions(_Checked):
    """The batch smoother (`vehnav.graph.smoother`)."""

    use_doppler: bool = _opt(False, "DD Doppler factors: nothing measurable with fixed phase, 1.7-2.1x LM time")
    estimate_iono: bool = _opt(True, "residual ionosphere as three drive-wide parameters (not the paper's)")
    vectorized: bool = _opt(True, "vehicle and DD factors linearized in vectorized blocks (the same optimum)")
    max_iterations: int = _opt(1000, "Levenberg-Marquardt iterations at most (a warning when reached; the RAV4 "
                               "segment's S1 takes hundreds, the simulated and 0708 drives < 15)", positive=True)
    relative_error_tol: float = _opt(1e-6, "Levenberg-Marquardt relative error decrease to stop", positive=True)
    case2_hold_bv_heading: bool = _opt(False, "case II b-v heading estimated over the drive (held cost accuracy)")
    glyrs_noise: str = _opt("white", "GL/YRS interval variance of white samples (per sample / n)",
                            choices=("per_sample", "white"))
    loose_time_offset_sigma_s: float = _opt(
        0.1, "loose GNSS: the IMU-GNSS time offset TAU estimated (beyond [imu] time_offset_s), its prior sigma [s]; "
        "0: not estimated (`vehnav.factors.time_offset`)", nonnegative=True)
    loose_time_offset_determined: float = _opt(
        0.3, "the estimated time offset is applied when its sigma is below this share of the prior's", positive=True)

    def vehicle(self, base: VehicleOptions) -> VehicleOptions:
        """The batch smoother's vehicle options: ``base`` with this table's two changes."""
        return dataclasses.replace(base, case2_hold_bv_heading=self.case2_hold_bv_heading,
                                   glyrs_noise=self.glyrs_noise)


@dataclass(frozen=True)
class Options(_Checked):
    """Every estimator option: drive.toml's ``[estimator]`` table and its sub-tables."""

    node_rate_hz: float = _opt(1.0, "graph node rate (nodes on the GNSS epochs)", positive=True)
    glyrs_interval_s: float = _opt(1.0, "the paper's Delta t of eq (16): GL/YRS and WSS update interval",
                                   positive=True)
    gnss: GnssOptions = field(default_factory=GnssOptions)
    ambiguity: AmbiguityOptions = field(default_factory=AmbiguityOptions)
    alignment: AlignmentOptions = field(default_factory=AlignmentOptions)
    filter: FilterOptions = field(default_factory=FilterOptions)
    vehicle: VehicleOptions = field(default_factory=VehicleOptions)
    constraints: ConstraintOptions = field(default_factory=ConstraintOptions)
    incremental: IncrementalOptions = field(default_factory=IncrementalOptions)
    batch: BatchOptions = field(default_factory=BatchOptions)

    def vehicle_for(self, mode: str) -> VehicleOptions:
        """The vehicle options ``mode`` ("ekf", "incremental", "batch") runs with."""
        if mode == "batch":
            return self.batch.vehicle(self.vehicle)
        if mode in ("ekf", "incremental"):
            return self.vehicle
        raise ValueError(f"unknown mode {mode!r} (ekf, incremental, batch)")

    # --- TOML ---------------------------------------------------------------------------
    @classmethod
    def from_toml(cls, path: str | Path, base: "Options | None" = None) -> "Options":
        """Options from a TOML file's ``[estimator]`` tables, over ``base`` (default: the
        defaults) key by key. Errors name the file, line and key (`vehnav.toml_errors.ConfigError`)."""
        from vehnav.toml_errors import ConfigError, TomlContext

        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (FileNotFoundError, IsADirectoryError):
            raise ConfigError(f"{path}: options file not found") from None
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML: {exc}") from None
        ctx = TomlContext(str(path), text)
        for name in raw:
            if name != "estimator":
                raise ctx.fail(name, None, "unexpected table: an options file holds [estimator] and its sub-tables")
        return options_from_table(ctx, raw.get("estimator", {}), base)

    def to_dict(self, only_changed: bool = False) -> dict[str, Any]:
        """The ``[estimator]`` table as a dict (TOML-ready); ``only_changed``: only the keys
        that differ from the defaults (tables with none left out)."""
        return _to_dict(self, Options() if only_changed else None)

    def to_toml(self) -> str:
        """TOML text of every option, with each one's reason as a comment."""
        return _to_toml(self)

    def write(self, path: str | Path) -> Path:
        """Write `to_toml` to ``path`` (the sidecar ``options.toml``)."""
        path = Path(path)
        path.write_text(self.to_toml(), encoding="utf-8")
        return path


SUBTABLES: dict[str, type] = {f.name: f.default_factory for f in dataclasses.fields(Options)
                              if f.default_factory is not dataclasses.MISSING}


def _kind(value) -> str:
    return "bool" if isinstance(value, bool) else "int" if isinstance(value, int) else \
        "float" if isinstance(value, float) else "str"


def _convert(ctx, table: str, f: dataclasses.Field, default, value):
    kind = _kind(default)

    def bad(expected: str):
        return ctx.fail(table, f.name, f"key '{f.name}' must be {expected}, got {type(value).__name__} {value!r}")

    if kind == "bool":
        if not isinstance(value, bool):
            raise bad("true or false")
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
    elif kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            raise bad("a number")
        value = float(value)
    elif not isinstance(value, str):
        raise bad("a string")
    choices = f.metadata.get("choices")
    if choices and value not in choices:
        raise bad("one of " + ", ".join(repr(c) for c in choices))
    if f.metadata.get("positive") and not value > 0:
        raise bad("> 0")
    if f.metadata.get("nonnegative") and not value >= 0:
        raise bad(">= 0")
    return value


def _build(ctx, table: str, cls, raw: dict, base):
    if not isinstance(raw, dict):
        raise ctx.fail(table, None, f"must be a table, got {type(raw).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    changes: dict[str, Any] = {}
    for name, value in raw.items():
        f = fields.get(name)
        if f is None:
            close = difflib.get_close_matches(name, list(fields), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else f" (expected one of: {', '.join(fields)})"
            raise ctx.fail(table, name, f"unknown key '{name}'{hint}")
        if name in SUBTABLES and cls is Options:
            changes[name] = _build(ctx, f"{table}.{name}", SUBTABLES[name], value, getattr(base, name))
        elif isinstance(value, dict):
            raise ctx.fail(table, name, f"key '{name}' is a value, not a table")
        else:
            changes[name] = _convert(ctx, table, f, getattr(base, name), value)
    return dataclasses.replace(base, **changes)


def options_from_table(ctx, raw: dict, base: Options | None = None) -> Options:
    """`Options` from a parsed ``[estimator]`` table over ``base``; ``ctx.fail(table, key,
    message)`` makes the file-line-key error (`vehnav.toml_errors.TomlContext`)."""
    return _build(ctx, "estimator", Options, raw, base or Options())


def _to_dict(obj, ref) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        r = None if ref is None else getattr(ref, f.name)
        if dataclasses.is_dataclass(v):
            sub = _to_dict(v, r)
            if sub or ref is None:
                out[f.name] = sub
        elif ref is None or v != r:
            out[f.name] = v
    return out


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "inf" if v == math.inf else repr(v)
    if isinstance(v, int):
        return str(v)
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


def _to_toml(opts: Options) -> str:
    lines = ["# vehnav estimator options (the exact options of a run; reasons: docs/options.md)"]

    def table(name: str, obj) -> None:
        lines.append("")
        lines.append(f"[{name}]")
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if not dataclasses.is_dataclass(v):
                lines.append(f"{f.name} = {_toml_value(v)}  # {f.metadata.get('why', '')}")

    table("estimator", opts)
    for name in SUBTABLES:
        table(f"estimator.{name}", getattr(opts, name))
    return "\n".join(lines) + "\n"
