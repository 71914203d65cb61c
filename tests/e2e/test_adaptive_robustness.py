"""Strategy 5 ("adaptive") against wheel-speed faults inside a GNSS outage (issue 17's
robustness item), in the filter, the incremental solver and the batch smoother.

The drive is the fault table's (`tests.faults.harness`: 120 s, seed 11, a 20-s GNSS outage
while cruising straight at 12 m/s). Two copies are corrupted 6 s into the outage for 3 s:

* **lock**: all four wheels read 0 while the car moves on at 12 m/s;
* **spin**: all four wheels read 30 % fast.

Neither is caught at load: the wheel screen (`vehnav.io.wheel_screen`) sees no spike (a
3-s step is not a one-sample outlier) and no rear wheel disagreeing with its front wheel
(all four agree), and the GNSS checks judge whole-drive medians. It is the estimators'
violation test that must catch them: the forward (wheel-speed) row fails its gate, and at
the lock the wheels' 0 is not taken for a standstill, because the zero-velocity rows fail
the same test against the prediction (`vehnav.models.violation.standstill_holds`).

What must hold: S5's horizontal error over the fault's window and at the end of the outage
stays within 2x GPS/INS alone (S1), in all three modes; the rejections are counted, the
same in all three; on the clean drive (20 s at rest at its start, 10 s at its end) no
standstill is refused. The paper's case I without detection (S2) is computed beside it:
the lock makes it apply zero-velocity updates at 12 m/s (tens of metres in the filter),
the spin a 30 % fast wheel speed; it is asserted clearly worse than S5 (the detection is
what matters). Print the table with ``pytest -s``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.faults.harness import SEED, clean_drive, edit_csv
from vehnav.api import solve
from vehnav.eval.metrics import outage_results, position_errors
from vehnav.io.drive_dir import read_drive, read_truth

FAULT_AT_S = 6.0        # into the outage
FAULT_S = 3.0
FAULTS = {"lock": 0.0, "spin": 1.3}         # factor on every wheel speed inside the window
MODES = ("ekf", "incremental", "batch")
WHEELS = ("fl_mps", "fr_mps", "rl_mps", "rr_mps")


def inject_wheel_fault(clean: Path, out: Path, t0_gps_s: float, t1_gps_s: float, factor: float) -> Path:
    """A copy of the drive ``clean`` (without solutions or truth) whose four wheel speeds
    are multiplied by ``factor`` for the samples stamped in ``(t0_gps_s, t1_gps_s]``."""
    shutil.copytree(clean, out, ignore=shutil.ignore_patterns("solution*", "truth*"))

    def f(tab):
        s = (tab["t_gps_s"] > t0_gps_s) & (tab["t_gps_s"] <= t1_gps_s)
        for c in WHEELS:
            tab[c] = np.where(s, factor * tab[c], tab[c])
    edit_csv(out / "wheels.csv", f)
    return out


def make_drives(base: Path, seed: int = SEED):
    """``({"clean": dir, "lock": dir, "spin": dir}, outage, fault window)`` under ``base``."""
    clean = clean_drive(base / "clean", seed=seed)
    outage = read_drive(clean, with_truth=False).config.outages[0]
    t0 = outage.start_gps_s + FAULT_AT_S
    window = (t0, t0 + FAULT_S)
    out = {"clean": clean}
    for name, factor in FAULTS.items():
        out[name] = inject_wheel_fault(clean, base / name, *window, factor)
    return out, outage, window


@pytest.fixture(scope="module")
def drives(tmp_path_factory):
    return make_drives(tmp_path_factory.mktemp("robust"))


class Runs:
    """``solve`` once per (mode, drive, strategy) for the module."""

    def __init__(self, drives):
        self.paths = drives[0]
        self.done = {}

    def __call__(self, mode: str, drive: str, strategy: int):
        key = (mode, drive, strategy)
        if key not in self.done:
            self.done[key] = solve(self.paths[drive], mode, strategy)
        return self.done[key]


@pytest.fixture(scope="module")
def run(drives):
    return Runs(drives)


def errors(res, drives) -> dict:
    """Horizontal error [m]: the maximum over the fault window, the maximum from the fault
    to the outage's end, and at the outage's end (`outage_results`)."""
    paths, outage, (a, b) = drives
    err = position_errors(res.solution, read_truth(paths["clean"] / "truth.csv"))
    t, h = err.t_gps_s, err.horizontal_m
    return {"window": float(h[(t >= a) & (t <= b)].max()),
            "after": float(h[(t >= a) & (t < outage.end_gps_s - 1e-6)].max()),
            "end": outage_results(err, [outage])[0].end_error_m}


def table(mode, fault, e1, e2, e5, rej) -> str:
    """The errors of S1, S2, S5 and S5's rejections in the outage, as printed."""
    return (f"{mode:11s} {fault}: horizontal error [m]    window  fault..end  outage end\n"
            + "\n".join(f"    S{s}  {e['window']:17.3f} {e['after']:11.3f} {e['end']:11.3f}"
                        for s, e in ((1, e1), (2, e2), (5, e5)))
            + f"\n    S5 rejections in the outage: {rej}")


@pytest.mark.parametrize("fault", list(FAULTS))
@pytest.mark.parametrize("mode", MODES)
def test_s5_survives_the_wheel_fault_within_twice_gps_ins(drives, run, mode, fault):
    e1 = errors(run(mode, "clean", 1), drives)      # S1 reads no wheel speed: the same on every copy
    r5 = run(mode, fault, 5)
    e2, e5 = errors(run(mode, fault, 2), drives), errors(r5, drives)
    rej = r5.info["vehicle_rejections"]["outages"][0]
    print("\n" + table(mode, fault, e1, e2, e5, rej))
    assert e5["window"] <= 2.0 * e1["window"]
    assert e5["end"] <= 2.0 * e1["end"]
    # the forward row out for the whole fault (3 s at 1 Hz, +1 where a node's interpolated
    # wheel speed straddles an edge), nothing else rejected
    assert FAULT_S <= rej["rejected"]["forward"] <= FAULT_S + 2
    assert rej["rejected"]["lateral"] == 0 and rej["rejected"]["vertical"] == 0
    # without detection (S2) the fault costs decimetres to tens of metres
    assert e2["after"] > 3.0 * e5["after"]


def test_a_lock_is_refused_as_standstill_alike_in_the_three_modes(run):
    """Every epoch whose wheels read exactly 0 inside the lock is refused as a standstill
    (the IMU's prediction moves at 12 m/s), the same count in the filter, the incremental
    solver and the batch smoother; a spin never looks like a standstill."""
    n = {m: run(m, "lock", 5).info["vehicle_rejections"]["outages"][0]["standstill_refused"] for m in MODES}
    assert min(n.values()) >= FAULT_S - 1 and len(set(n.values())) == 1, n
    for m in MODES:
        assert run(m, "spin", 5).info["vehicle_rejections"]["standstill_refused"] == 0


@pytest.mark.parametrize("mode", MODES)
def test_no_standstill_refused_on_the_clean_drive(run, mode):
    """The clean drive's standstills (20 s at its start, 10 s at its end) keep their
    zero-velocity updates: the test does not fire where it must not."""
    rej = run(mode, "clean", 5).info["vehicle_rejections"]
    assert rej["standstill_refused"] == 0
    assert sum(rej["rejected"].values()) <= 2


def test_the_load_time_wheel_screen_passes_both_faults_on(drives):
    """The faults are the estimators' to catch: `screen_wheels` returns the drive unchanged."""
    from vehnav.io.wheel_screen import screen_wheels

    for fault in FAULTS:
        d = read_drive(drives[0][fault], with_truth=False)
        assert screen_wheels(d) is d


def main(argv=None) -> int:
    """``python -m tests.e2e.test_adaptive_robustness --seeds 12,13``: the test's table on
    other seeds of the same drive (no assertion)."""
    import argparse
    import tempfile

    ap = argparse.ArgumentParser(description=main.__doc__.splitlines()[0])
    ap.add_argument("--seeds", default=str(SEED), help="comma-separated simulator seeds")
    args = ap.parse_args(argv)
    for seed in (int(x) for x in args.seeds.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            d = make_drives(Path(tmp), seed)
            run = Runs(d)
            print(f"seed {seed}")
            for mode in MODES:
                e1 = errors(run(mode, "clean", 1), d)
                for fault in FAULTS:
                    r5 = run(mode, fault, 5)
                    print(table(mode, fault, e1, errors(run(mode, fault, 2), d), errors(r5, d),
                                r5.info["vehicle_rejections"]["outages"][0]), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
