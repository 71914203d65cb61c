"""Importers: other formats -> a normal drive directory (``vehnav import FORMAT SRC OUT``).

One module per format, each with ``run(src, settings) -> ImportedDrive``:

==============  ==========================================================================
``rtklib-pos``  an RTKLIB ``.pos`` solution file -> gnss_fix.csv (`rtklib_pos`)
``imu-csv``     a generic IMU CSV described by a small TOML -> imu.csv (`imu_csv`)
``comma2k19``   a comma2k19 segment (IMU, CAN wheel speeds, u-blox fixes, global_pose)
``gnss-imu``    the GNSS_IMU layout of rtklibexplorer (IMU CSV + TIMETAG, RTKLIB .pos)
==============  ==========================================================================

`vehnav.io.importers.write.write_imported` writes the result atomically, with a drive.toml
in which every assumption is a commented key, and an ``import.toml`` holding the settings
used (edit it and re-run with ``--settings`` to correct an assumption). Problems with the
input are `ImportInputError` (a `ValueError`): one line naming the file, the line or the
check and what to change.
"""

from __future__ import annotations

FORMATS: dict[str, str] = {
    "rtklib-pos": "vehnav.io.importers.rtklib_pos",
    "imu-csv": "vehnav.io.importers.imu_csv",
    "comma2k19": "vehnav.io.importers.comma2k19",
    "gnss-imu": "vehnav.io.importers.gnss_imu",
}
