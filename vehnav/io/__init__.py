"""Readers and writers, one per format: the drive directory (`drive_dir`), numeric CSV
tables (`csvtable`), solutions (`solution_csv`), GeoJSON tracks (`geojson`)."""

from vehnav.io.csvtable import DriveFormatError

__all__ = ["DriveFormatError"]
