"""Symbol conventions of the vehnav factor graph (shared by batch and incremental modes).

Per node ``k`` (nodes at the estimator's node rate, aligned to GNSS epochs):

=========  =========================  ==========================================
``X(k)``   ``gtsam.Pose3``            ``T_e_b``: IMU pose in ECEF
``V(k)``   3-vector [m/s]             ``v_e``: IMU velocity in ECEF
``B(k)``   ``imuBias.ConstantBias``   accelerometer [m/s^2] and gyro [rad/s] biases
``G(k)``   3-vector                   ``b_GL1`` [m/s^2], ``b_GL2`` [m/s^2], ``d_Yaw`` [rad/s]
=========  =========================  ==========================================

Drive-wide random constants (the paper's):

=========  =========================  ==========================================
``S``      1-vector                   WSS scale factor (dimensionless)
``M_BV``   3-vector [rad]             b -> v misalignment (alpha, beta, gamma), eq (1)
``M_BGY``  3-vector [rad]             b -> GY misalignment (alpha, beta, gamma), eq (2)
``IONO``   3-vector [m, ppm, ppm]     residual ionosphere (not the paper's; batch
                                      smoother only), `vehnav.models.ionosphere`
``SLIP``   3-vector                   slip compliances k_lat [rad/(m/s^2)], k_drive,
                                      k_brake [1/(m/s^2)] (strategy 5, not the paper's),
                                      `vehnav.models.slip_compliance`
``TAU``    1-vector [s]               IMU - GNSS time offset, added to the IMU stamps
                                      (loose batch smoother; not the paper's),
                                      `vehnav.factors.time_offset`
=========  =========================  ==========================================

Ambiguities: one single-difference (rover - base) carrier-phase ambiguity in cycles per
satellite *arc* and frequency (a new arc starts after a cycle slip or loss of lock), a
``double`` as in GTSAM's DD factors, ``N(arc, "L1")`` / ``N(arc, "L2")``; arcs are
numbered by the caller (`AmbiguityArcs`, or `vehnav.gnss.dd`'s ``DDEpoch.arc``).
Keys are `gtsam.Symbol` integers; node indices and arc numbers are non-negative and
below 2**56.
"""

from __future__ import annotations

import gtsam

_NODE_CHARS = {"X": "x", "V": "v", "B": "b", "G": "g"}
_CONST_CHAR = "c"
_AMB_CHARS = {"L1": "n", "L2": "o", "L5": "p"}


def X(k: int) -> int:
    """Pose ``T_e_b`` of node k."""
    return gtsam.symbol("x", k)


def V(k: int) -> int:
    """Velocity ``v_e`` of node k."""
    return gtsam.symbol("v", k)


def B(k: int) -> int:
    """IMU biases (``imuBias.ConstantBias``) of node k."""
    return gtsam.symbol("b", k)


def G(k: int) -> int:
    """GL/YRS biases ``(b_GL1, b_GL2, d_Yaw)`` of node k."""
    return gtsam.symbol("g", k)


S = gtsam.symbol(_CONST_CHAR, 0)       # WSS scale
M_BV = gtsam.symbol(_CONST_CHAR, 1)    # b -> v misalignment, eq (1)
M_BGY = gtsam.symbol(_CONST_CHAR, 2)   # b -> GY misalignment, eq (2)
IONO = gtsam.symbol(_CONST_CHAR, 3)    # zenith L1 delay [m], east/north gradient [ppm]
SLIP = gtsam.symbol(_CONST_CHAR, 4)    # slip compliances (k_lat, k_drive, k_brake)
TAU = gtsam.symbol(_CONST_CHAR, 5)     # IMU - GNSS time offset [s] (loose batch)


def N(arc: int, freq: str = "L1") -> int:
    """Single-difference ambiguity [cycles] of satellite arc ``arc`` on ``freq``."""
    return gtsam.symbol(_AMB_CHARS[freq], int(arc))


def describe(key: int) -> str:
    """Readable name of a key: ``X(12)``, ``S``, ``N(3)``."""
    s = gtsam.Symbol(key)
    c, i = chr(s.chr()), s.index()
    for name, ch in _NODE_CHARS.items():
        if c == ch:
            return f"{name}({i})"
    if c == _CONST_CHAR:
        return {0: "S", 1: "M_BV", 2: "M_BGY", 3: "IONO", 4: "SLIP", 5: "TAU"}.get(i, f"C({i})")
    for freq, ch in _AMB_CHARS.items():
        if c == ch:
            return f"N({i}, {freq})"
    return str(s)


def node_index(key: int) -> int:
    """The node (or arc) number of a per-node or ambiguity key."""
    return gtsam.Symbol(key).index()


class AmbiguityArcs:
    """Numbers satellite arcs: an arc is (satellite, continuous-lock segment).

    ``arc(sat, epoch_slip)`` returns the arc number for satellite ``sat`` at the current
    epoch; pass ``slip=True`` when the GNSS front end flags a cycle slip or a loss of
    lock, which opens a new arc (a new ambiguity key).
    """

    def __init__(self) -> None:
        self._current: dict[str, int] = {}
        self.sat_of_arc: list[str] = []

    def arc(self, sat: str, slip: bool = False) -> int:
        if slip or sat not in self._current:
            self._current[sat] = len(self.sat_of_arc)
            self.sat_of_arc.append(sat)
        return self._current[sat]

    def end(self, sat: str) -> None:
        """The satellite was lost: its next observation opens a new arc."""
        self._current.pop(sat, None)

    def __len__(self) -> int:
        return len(self.sat_of_arc)
