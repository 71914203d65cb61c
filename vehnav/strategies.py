"""Integration strategies: the paper's four, and vehicle constraints from the sensors present.

The paper's (numbers): 1 GPS/INS; 2 + GL/YRS + WSS with two non-holonomic constraints
(case I); 3 + lateral velocity from GL/YRS (case II); 4 + WSS decomposed by the rear side
slip (case III). 2-4 need wheels.csv and glyrs.csv.

Constraint strategies (names say which sensors they need; `vehnav.models.constraints`):

=================  ===================  ===============================================
``"nhc"``          imu.csv              NHC (lateral and vertical velocity of the vehicle
                                        zero), ZUPT + ZARU at standstills detected from the
                                        IMU; the b -> v mounting estimated
``"nhc+wheels"``   imu.csv, wheels.csv  the same with the vehicle speed from the wheels
                                        (``[estimator.vehicle] constraint_wheels``: rear,
                                        front or all; no GL/YRS), the WSS scale estimated,
                                        standstills also from the wheels
``"nhc+speed"``    imu.csv, speed.csv   the same with one vehicle speed (CAN, odometer) in
                                        place of the wheels; its sigma, scale prior, lever
                                        arm (the point whose speed it is) and mounting
                                        prior are the ``[wheels]`` table's
=================  ===================  ===============================================

The b -> v mounting prior: ``[wheels] mount_deg / mount_sigma_deg`` when the drive has
wheels, else ``[vehicle] mount_deg / mount_sigma_deg``; the constraint point: ``[wheels]
rear_axle_lever_b_m``, else ``[vehicle] nhc_lever_b_m`` (default: the IMU itself).
"""

from __future__ import annotations

PAPER = (1, 2, 3, 4)
ADAPTIVE = 5                    # "adaptive": the paper's sensors, vehnav's strategy
NUMBERED = (*PAPER, ADAPTIVE)
CONSTRAINTS: dict[str, tuple[str, ...]] = {"nhc": (), "nhc+wheels": ("wheels",), "nhc+speed": ("speed",)}
NAMES = (*NUMBERED, *CONSTRAINTS)


def parse(value) -> int | str:
    """A strategy from a number (1-5, also as text), ``"adaptive"`` (5) or a constraint
    name; `ValueError` otherwise."""
    if isinstance(value, str):
        v = value.strip().lower()
        if v.isdigit():
            value = int(v)
        elif v == "adaptive":
            return ADAPTIVE
        elif v in CONSTRAINTS:
            return v
    if isinstance(value, (int,)) and not isinstance(value, bool) and value in NUMBERED:
        return int(value)
    raise ValueError(f"strategy must be one of 1, 2, 3, 4, 5, {', '.join(repr(n) for n in CONSTRAINTS)}, "
                     f"got {value!r}")


def is_constraint(strategy) -> bool:
    """True for a constraint strategy (a name), False for the paper's (a number)."""
    return isinstance(strategy, str)


def uses_wheels(strategy) -> bool:
    """True when a constraint strategy uses the wheel speeds (or one vehicle speed read as
    four equal wheels: `vehnav.api.solve` puts speed.csv in the wheels' place)."""
    return is_constraint(strategy) and bool({"wheels", "speed"} & set(CONSTRAINTS[strategy]))


def wheel_stream(drive, strategy):
    """The wheel speeds a strategy uses: speed.csv's (four equal wheels) for ``"nhc+speed"``,
    else wheels.csv's; None for a strategy without wheels."""
    if not uses_wheels(strategy):
        return None
    return drive.speed if "speed" in CONSTRAINTS[strategy] else drive.wheels


def speed_channels(strategy, wheels_option: str) -> int:
    """How many independent speed samples the forward-speed row averages: 1 for one vehicle
    speed, else 2 wheels (``[estimator.constraints] wheels`` rear or front) or 4 (all); its
    variance is the ``[wheels] sigma_mps`` squared over this."""
    if is_constraint(strategy) and "speed" in CONSTRAINTS[strategy]:
        return 1
    return 4 if wheels_option == "all" else 2


def label(strategy) -> str:
    """``s2`` for the paper's strategy 2, the name itself for a constraint strategy (file names)."""
    return strategy if is_constraint(strategy) else f"s{int(strategy)}"


def missing_streams(drive, strategy) -> list[str]:
    """The files (with their drive.toml table) a strategy needs and the drive lacks."""
    need = ("imu",) + (CONSTRAINTS[strategy] if is_constraint(strategy) else (() if strategy == 1 else
                                                                             ("wheels", "glyrs")))
    files = drive.config.files
    out = []
    for n in need:
        table = "wheels" if n == "speed" else n          # a vehicle speed's spec is the [wheels] table
        if getattr(drive, n) is None or getattr(drive.config, table) is None:
            out.append(f"{getattr(files, n)} with its [{table}] table")
    return out
