"""A simulated paper drive with its RINEX files removed: gnss_fix.csv only (loose GNSS)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from vehnav.config import load_config, save_config


def simulate_loose(root: Path, seed: int, duration_s: float) -> Path:
    """`vehnav.sim.simulate.simulate_paper` into ``root``, then ``[sensors] gnss = false`` and
    the RINEX files deleted; returns ``root``."""
    from vehnav.sim.simulate import simulate_paper

    simulate_paper(root, seed=seed, duration_s=duration_s)
    cfg = load_config(root / "drive.toml")
    save_config(dataclasses.replace(cfg, sensors=dataclasses.replace(cfg.sensors, gnss=False)), root / "drive.toml")
    for name in (cfg.files.rover_obs, cfg.files.base_obs, cfg.files.nav):
        (root / name).unlink()
    return root
