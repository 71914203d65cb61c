"""Short simulated drives for the fleet tests: the ``straight`` scenario, 120 s, with one
20-s ``[[outage]]`` appended to drive.toml. (Shorter is not safe for the batch smoother:
the 40-s and 60-s drives of seed 11 failed with an indeterminate system in the ambiguity
marginals.)"""

import pytest

from vehnav.io.drive_dir import read_drive
from vehnav.sim.simulate import simulate

BROKEN_LINE = 501          # imu.csv line made unreadable in the broken drive


def make_drive(root, seed: int, duration_s: float = 120.0):
    root = simulate(root, "straight", seed=seed, duration_s=duration_s).out_dir
    t0 = float(read_drive(root, with_truth=False).imu.t_gps_s[0])
    with open(root / "drive.toml", "a", encoding="utf-8") as f:
        f.write(f'\n[[outage]]\nstart_gps_s = {t0 + 75.0}\nend_gps_s = {t0 + 95.0}\nlabel = "20 s"\n')
    return root


def break_imu(root) -> None:
    """Replace one imu.csv row by one with a field that is not a number."""
    path = root / "imu.csv"
    lines = path.read_text().splitlines()
    fields = lines[BROKEN_LINE - 1].split(",")
    fields[1] = "abc"
    lines[BROKEN_LINE - 1] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def fleet_drives(tmp_path_factory):
    """Four drives car11..car14 (seeds 11-14) under one directory; car14's imu.csv is broken."""
    base = tmp_path_factory.mktemp("drives")
    roots = [make_drive(base / f"car{seed}", seed) for seed in (11, 12, 13, 14)]
    break_imu(roots[-1])
    return base, roots
