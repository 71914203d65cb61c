"""The importers' one exception: a problem with the input or the import settings."""

from __future__ import annotations

from vehnav.io.csvtable import DriveFormatError


class ImportInputError(DriveFormatError):
    """An input file (or the settings) contradicts what the importer expects or assumes.

    The message is ``<file>, line N: problem`` (or ``<file>: problem`` when no single line
    is at fault), naming the check and what to change (`DriveFormatError`'s form).
    """
