"""Which drives a fleet runs, and whether a drive's output is already done.

* `find_drives`: the command line's DRIVES (drive directories, globs, or text files that
  list them) -> drive directories, each once, with distinct names (the output directory
  ``OUT/<name>`` is the drive directory's name).
* `stamp`: what a solution was made from: mode, strategy, the SHA-256 of the exact options
  (their values, `vehnav.options.Options.to_dict`) and of every input file the estimators
  read (``drive.toml`` and the streams its ``[sensors]`` declare; never the truth). The fleet
  stores it in the solution's ``info.json`` (key ``fleet_stamp``), written in the same
  atomic swap as the solution (`vehnav.api.Result.write`).
* `is_complete`: an output directory is *complete and matching* when its ``info.json``
  holds the same stamp and the same estimator and strategy, every file `Result.write`
  writes is there, and its ``options.toml`` reads back as the same options. A changed
  option, input file, mode or strategy re-runs the drive.
"""

from __future__ import annotations

import glob
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from vehnav.options import Options

DRIVE_TOML = "drive.toml"
STAMP_KEY = "fleet_stamp"
STAMP_VERSION = 1


class FleetInputError(ValueError):
    """A DRIVES argument or list-file line that names no drive (message: file, line, what)."""


@dataclass(frozen=True)
class DriveRef:
    """One drive of the fleet: its directory and its name (the output subdirectory)."""

    name: str
    path: Path


def _is_drive(p: Path) -> bool:
    return p.is_dir() and (p / DRIVE_TOML).is_file()


def _expand(spec: str, base: Path | None, where: str, allow_lists: bool) -> list[Path]:
    """One DRIVES item (``where``: how to name it in an error) -> drive directories."""
    p = Path(spec).expanduser()
    if base is not None and not p.is_absolute():
        p = base / p
    if p.is_dir():
        if not _is_drive(p):
            raise FleetInputError(f"{where}: {p} is not a drive directory (no {DRIVE_TOML}); for the drives "
                                  f"inside it give '{p / '*'}'")
        return [p]
    if p.is_file() and allow_lists:
        return _read_list(p)
    if glob.has_magic(str(p)):
        found = [Path(m) for m in sorted(glob.glob(str(p)))]
        drives = [m for m in found if _is_drive(m)]
        if not drives:
            raise FleetInputError(f"{where}: '{p}' matches no drive directory (a directory with {DRIVE_TOML})"
                                  + (f" among its {len(found)} matches" if found else ""))
        return drives
    what = "drive directory or glob" if not allow_lists else "drive directory, list file or glob"
    raise FleetInputError(f"{where}: {p}: no such {what}")


def _read_list(path: Path) -> list[Path]:
    """A list file: one drive directory (or glob) per line, relative to the file's directory;
    blank lines and ``#`` comments are skipped."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise FleetInputError(f"{path}: not a text list of drive directories (not UTF-8 text)") from None
    out: list[Path] = []
    for n, line in enumerate(text.splitlines(), start=1):
        item = line.split("#", 1)[0].strip()
        if item:
            out += _expand(item, path.parent, f"{path}, line {n}", allow_lists=False)
    if not out:
        raise FleetInputError(f"{path}: lists no drive directory")
    return out


def find_drives(specs: list[str]) -> list[DriveRef]:
    """The drives named by ``specs`` (directories, globs, list files), in the given order,
    each directory once. A `FleetInputError` for an item that names no drive, or for two
    different directories with the same name (their outputs would collide)."""
    if not specs:
        raise FleetInputError("no drives given")
    seen: dict[Path, DriveRef] = {}
    by_name: dict[str, Path] = {}
    for spec in specs:
        for p in _expand(spec, None, spec, allow_lists=True):
            key = p.resolve()
            if key in seen:
                continue
            name = key.name
            if name in by_name:
                raise FleetInputError(f"two drives named {name!r}: {by_name[name]} and {p} (the outputs are "
                                      "OUT/<drive directory name>); rename one or run them in two fleets")
            by_name[name] = p
            seen[key] = DriveRef(name, p)
    return list(seen.values())


def _sha256(path: Path) -> str | None:
    if not path.is_file():
        return None
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def input_files(root: Path, config) -> list[str]:
    """The files of drive ``root`` that the estimators read (``config``: its `DriveConfig`):
    drive.toml and the declared streams (`vehnav.io.drive_dir.read_drive`), no truth."""
    s, f = config.sensors, config.files
    names = [DRIVE_TOML]
    for flag, fname in ((s.imu, f.imu), (s.wheels, f.wheels), (s.glyrs, f.glyrs), (s.gnss_fix, f.gnss_fix)):
        if flag:
            names.append(fname)
    if s.gnss:
        names += [f.rover_obs, f.base_obs, f.nav]
    return names


def options_sha256(options: Options) -> str:
    """SHA-256 of the options' values (not of their comments)."""
    return hashlib.sha256(json.dumps(options.to_dict(), sort_keys=True).encode()).hexdigest()


def stamp(root: Path, config, mode: str, strategy: int, options: Options) -> dict:
    """The stamp of a solution of drive ``root`` (module docstring); a missing file's hash is None."""
    return {"version": STAMP_VERSION, "mode": mode, "strategy": int(strategy),
            "options_sha256": options_sha256(options),
            "inputs_sha256": {name: _sha256(root / name) for name in input_files(root, config)}}


def written_files(mode: str, options: Options) -> list[str]:
    """The files `vehnav.api.Result.write` writes for ``mode`` with ``options``."""
    names = ["solution.csv", "track.geojson", "info.json", "options.toml"]
    if mode == "incremental" and options.incremental.smoothed:
        names.append("solution-smoothed.csv")
    return names


def is_complete(out_dir: Path, expected: dict, options: Options) -> bool:
    """True when ``out_dir`` holds a complete solution made from ``expected`` (`stamp`) with
    ``options`` (module docstring)."""
    try:
        info = json.loads((out_dir / "info.json").read_text())
    except (OSError, ValueError):
        return False
    if not isinstance(info, dict) or info.get(STAMP_KEY) != expected:
        return False
    if (info.get("estimator"), info.get("strategy")) != (expected["mode"], expected["strategy"]):
        return False
    if not all((out_dir / name).is_file() for name in written_files(expected["mode"], options)):
        return False
    try:
        return Options.from_toml(out_dir / "options.toml") == options
    except ValueError:                       # a damaged options.toml (ConfigError): not complete
        return False
