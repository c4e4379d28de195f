"""Readers and writers: map files, rig files, occupancy grids, GeoJSON export.

I/O depends on the model (:mod:`rangeloc.workspace`, :mod:`rangeloc.rig`),
never the reverse: the model classes know nothing of files.

* :func:`load_workspace` -- any supported map file into a :class:`~rangeloc.workspace.Workspace`.
* :func:`load_rig` -- a rig file (JSON or YAML) into a :class:`~rangeloc.rig.Rig`.
* :func:`load_scan`, :func:`load_bag_scan` -- a laser scan (YAML, JSON; ROS 1/2 bags) into a
  :class:`~rangeloc.scan.LaserScan`.
"""

from .maps import load_workspace
from .rigs import load_rig
from .scans import load_bag_scan, load_scan

__all__ = ["load_bag_scan", "load_rig", "load_scan", "load_workspace"]
