"""The constraint-violation test of strategy 5 and its counts, shared by the filter, the
incremental solver and the batch smoother (`vehnav.ekf.adaptive`, `vehnav.graph.vehicle`).

A constraint row ``i`` with residual ``z_i`` about the estimator's prediction holds when
``z_i^2 <= g^2 (J C J^T + R)_ii``: within ``g`` (``VehicleOptions.gate_sigma``) standard
deviations of what the prediction's covariance ``C`` and the measurement noise ``R`` allow
(the filter's innovation covariance ``H P H^T + R``). A violated row -- a slide, wheel
spin or lock, a bump -- is left out of that epoch's update.

Both rear wheels at 0 is a standstill only when the prediction agrees (`standstill_holds`):
the zero-velocity rows pass the same test. A locked wheel on a moving car fails it; the
epoch is then the moving car's constraint update with the wheels' 0 on its forward row,
which the test rejects (a wheel lock), and the refusal is counted.
"""

from __future__ import annotations

import numpy as np

ROWS = ("lateral", "forward", "vertical")


def rows_that_hold(z, J, C, R_diag, gate_sigma: float) -> np.ndarray:
    """Boolean mask of the rows of ``z`` (m,) that pass the test (module docstring);
    ``J`` (m, n), ``C`` (n, n), ``R_diag`` (m,)."""
    z = np.asarray(z, float)
    var = np.einsum("ij,jk,ik->i", J, C, J) + np.asarray(R_diag, float)
    return z * z <= gate_sigma ** 2 * var


def standstill_holds(z, J, C, R_diag, gate_sigma: float) -> bool:
    """True when every row of the zero-velocity update ``z = 0 - pred`` (3,) holds against
    the prediction (`rows_that_hold`, the same threshold): the wheels' 0 is a standstill,
    not a lock (module docstring)."""
    return bool(rows_that_hold(z, J, C, R_diag, gate_sigma).all())


class Rejections:
    """Counts of rejected constraint rows, over the drive and per outage window."""

    def __init__(self, outages=()):
        self.windows = [(o.start_gps_s, o.end_gps_s) for o in outages]
        self.epochs = 0
        self.total = dict.fromkeys(ROWS, 0)
        self.per_outage = [dict.fromkeys(ROWS, 0) for _ in self.windows]
        self.epochs_per_outage = [0] * len(self.windows)
        self.standstill_refused = 0
        self.standstill_refused_per_outage = [0] * len(self.windows)

    def add(self, t_gps_s: float, rejected) -> None:
        """One vehicle epoch at ``t_gps_s`` with a boolean per row of `ROWS` (True: rejected)."""
        self.epochs += 1
        inside = [i for i, (a, b) in enumerate(self.windows) if a <= t_gps_s < b]
        for i in inside:
            self.epochs_per_outage[i] += 1
        for name, r in zip(ROWS, rejected):
            if r:
                self.total[name] += 1
                for i in inside:
                    self.per_outage[i][name] += 1

    def refuse_standstill(self, t_gps_s: float) -> None:
        """Both rear wheels read 0 at ``t_gps_s`` but the prediction moves (`standstill_holds`
        failed): no zero-velocity update. Counted apart; the epoch's rows are `add`-ed as usual."""
        self.standstill_refused += 1
        for i, (a, b) in enumerate(self.windows):
            if a <= t_gps_s < b:
                self.standstill_refused_per_outage[i] += 1

    def summary(self) -> dict:
        """``{"epochs", "rejected": {row: n}, "standstill_refused": n, "outages": [{"epochs",
        "rejected", "standstill_refused"}]}`` (info.json)."""
        return {"epochs": self.epochs, "rejected": dict(self.total), "standstill_refused": self.standstill_refused,
                "outages": [{"epochs": n, "rejected": d, "standstill_refused": m} for n, d, m in
                            zip(self.epochs_per_outage, self.per_outage, self.standstill_refused_per_outage)]}
