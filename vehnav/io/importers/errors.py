"""The importers' one exception: a problem with the input or the import settings."""

from __future__ import annotations

from pathlib import Path


class ImportInputError(ValueError):
    """An input file (or the settings) contradicts what the importer expects or assumes.

    The message is ``<file>, line N: problem`` (or ``<file>: problem`` when no single line
    is at fault), naming the check and what to change.
    """

    def __init__(self, path: str | Path, line: int | None, problem: str):
        self.path, self.line, self.problem = str(path), line, problem
        where = f"{path}, line {line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {problem}")
