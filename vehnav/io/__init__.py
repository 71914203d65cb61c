"""Readers and writers, one per format: the drive directory (`drive_dir`), numeric CSV
tables (`csvtable`), solutions (`solution_csv`), GeoJSON tracks (`geojson`), RINEX
(`rinex`: observations and navigation, validated; plain RINEX 2 records parsed by
`rinex_obs2` / `rinex_nav2`, everything else through georinex)."""

from vehnav.io.csvtable import DriveFormatError

__all__ = ["DriveFormatError"]
