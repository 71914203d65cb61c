"""Simulated paper drives cut to what a car has: the RINEX files removed (gnss_fix.csv
only, loose GNSS) and optionally the vehicle sensors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from vehnav.config import load_config, save_config


def cut_drive(root: Path, remove: tuple[str, ...] = (), add: tuple[str, ...] = (), **config_changes) -> Path:
    """Switch off the RINEX streams and the named ones of ``remove`` ("wheels", "glyrs") in
    ``[sensors]``, delete their files, switch on those of ``add`` (their files written by the
    caller), apply ``config_changes`` to the drive.toml (`dataclasses.replace` of
    `vehnav.config.DriveConfig`, e.g. ``glyrs=None``); returns ``root``."""
    cfg = load_config(root / "drive.toml")
    switch = {"gnss": False, **{name: False for name in remove}, **{name: True for name in add}}
    cfg = dataclasses.replace(cfg, sensors=dataclasses.replace(cfg.sensors, **switch), **config_changes)
    save_config(cfg, root / "drive.toml")
    f = cfg.files
    for name in (f.rover_obs, f.base_obs, f.nav, *(getattr(f, n) for n in remove)):
        (root / name).unlink()
    return root


def simulate_loose(root: Path, seed: int, duration_s: float) -> Path:
    """`vehnav.sim.simulate.simulate_paper` into ``root``, its RINEX files removed (`cut_drive`)."""
    from vehnav.sim.simulate import simulate_paper

    simulate_paper(root, seed=seed, duration_s=duration_s)
    return cut_drive(root)
