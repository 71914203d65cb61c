"""Solution output that is safe: a directory replaced as a whole, checked, and locked.

* `replace_dir` writes every file of a solution into a temporary directory beside the
  target and swaps it into place only when all are complete: a run killed while writing
  leaves the previous solution as it was (never a mix of old and new files, never a cut
  file). The swap is two renames; a kill between them leaves the old solution at
  ``.NAME.old-PID`` and the new one at ``.NAME.tmp-PID`` (the next run cleans both up).
* `replace_file` / `write_text` do the same for one file (reports, plots, results).
* A non-empty directory without a solution's ``info.json`` is never replaced (its files
  are someone else's).
* `check_target` refuses a target that is a file (an input such as ``imu.csv``), a drive
  directory, or a directory holding another estimator's or strategy's solution, unless
  ``force``.
* `locked` holds an exclusive lock (``.NAME.lock`` beside the target) so that two runs do
  not write one directory at the same time; the second one is refused at once.

Errors are `OutputError` (a `ValueError`): the command line prints them as one line.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
from pathlib import Path
from typing import Callable, Iterator


class OutputError(ValueError):
    """An output target that would lose or mix data (message names the path)."""


def _side(target: Path, kind: str) -> Path:
    return target.parent / f".{target.name}.{kind}-{os.getpid()}"


def _leftovers(target: Path) -> list[Path]:
    return sorted(target.parent.glob(f".{target.name}.tmp-*")) + sorted(target.parent.glob(f".{target.name}.old-*"))


def check_target(target: str | Path, estimator: str, strategy: int, force: bool = False) -> Path:
    """``target`` as a solution directory of ``estimator``/``strategy``, or an `OutputError`:
    an existing file, a drive directory (it has a drive.toml), or a directory whose
    ``info.json`` names another estimator or strategy (unless ``force``)."""
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise OutputError(f"{target}: --out is an existing file (an input?); give a directory for the solution")
    if (target / "drive.toml").exists():
        raise OutputError(f"{target}: --out is a drive directory (it has a drive.toml); give a directory for the solution")
    info = target / "info.json"
    if info.is_file() and not force:
        try:
            old = json.loads(info.read_text())
        except (OSError, ValueError):
            old = {}
        from vehnav.strategies import parse

        if (old.get("estimator"), old.get("strategy")) != (estimator, parse(strategy)):
            raise OutputError(f"{target}: holds the solution of estimator {old.get('estimator')!r} strategy "
                              f"{old.get('strategy')!r}, not {estimator} {strategy}; use another --out, or --force "
                              "to replace it")
    return target


@contextlib.contextmanager
def locked(target: str | Path) -> Iterator[Path]:
    """Hold the exclusive lock of ``target`` (a lock file beside it) for the block; an
    `OutputError` at once if another run holds it."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    lock_path = target.parent / f".{target.name}.lock"
    fh = open(lock_path, "a+")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputError(f"{target}: another vehnav run is writing this directory (lock {lock_path})") from None
        yield target
    finally:
        fh.close()                                   # releases the lock


def replace_file(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp_path)`` and rename the complete file to ``path`` (a killed or
    failed write leaves the previous file as it was, and no temporary file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.tmp-{os.getpid()}{path.suffix}"
    try:
        write(tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)
    return path


def write_text(path: str | Path, text: str) -> Path:
    """`replace_file` for a text."""
    return replace_file(path, lambda p: p.write_text(text, encoding="utf-8"))


def replace_dir(target: str | Path, write: Callable[[Path], object], marker: str = "info.json",
                what: str = "a vehnav solution") -> Path:
    """Call ``write(tmp_dir)`` to write every file, then put ``tmp_dir`` in place of
    ``target`` (module docstring). On an exception the target is untouched and the
    temporary directory removed. The caller holds `locked` (stale leftovers of killed
    runs are removed here). A non-empty ``target`` is replaced only when it holds
    ``marker`` (a solution's ``info.json``; an imported drive's ``import.toml``), the file
    that shows it is ``what`` vehnav wrote."""
    target = Path(target)
    if target.is_dir() and any(target.iterdir()) and not (target / marker).is_file():
        raise OutputError(f"{target}: not empty and not {what} (no {marker}): it is not replaced; "
                          f"give a new directory or {what}")
    target.parent.mkdir(parents=True, exist_ok=True)
    for p in _leftovers(target):
        shutil.rmtree(p, ignore_errors=True)
    tmp = _side(target, "tmp")
    tmp.mkdir()
    try:
        write(tmp)
        for f in tmp.iterdir():                      # on disk before the swap
            with open(f, "rb") as fh:
                os.fsync(fh.fileno())
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if target.exists():
        old = _side(target, "old")
        os.rename(target, old)
        os.rename(tmp, target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, target)
    return target
