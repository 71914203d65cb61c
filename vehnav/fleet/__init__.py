"""Many drives: `run_fleet` solves a fleet of drive directories with one mode and strategy on
an engine (a Dask cluster, `vehnav.fleet.engine.DaskEngine`, or this process), resumable,
with one summary ``fleet.csv``; ``vehnav bench`` runs its seeds on the same engine.

* `vehnav.fleet.drives`: which drives (directories, globs, list files) and whether a drive's
  output is complete and matches (the stamp in its ``info.json``);
* `vehnav.fleet.task`: one drive on a worker, through `vehnav.api.solve`;
* `vehnav.fleet.run`: the fleet, ``fleet.csv`` and the progress over drives;
* `vehnav.fleet.engine`: the engines (Dask is imported only when a `DaskEngine` starts).

Design notes: docs/design.md, "Many drives".
"""

from vehnav.fleet.drives import DriveRef, FleetInputError, find_drives
from vehnav.fleet.engine import ClusterSpec, DaskEngine, EngineError, SerialEngine, open_engine
from vehnav.fleet.run import FleetProgress, run_fleet, summary

__all__ = ["ClusterSpec", "DaskEngine", "DriveRef", "EngineError", "FleetInputError", "FleetProgress",
           "SerialEngine", "find_drives", "open_engine", "run_fleet", "summary"]
