"""Readers and writers: map files, rig files, occupancy grids, GeoJSON export.

I/O depends on the model (:mod:`rangeloc.workspace`, :mod:`rangeloc.rig`),
never the reverse: the model classes know nothing of files.

* :func:`load_workspace` -- any supported map file into a :class:`~rangeloc.workspace.Workspace`.
* :func:`load_rig` -- a rig file (JSON or YAML) into a :class:`~rangeloc.rig.Rig`.
"""

from .maps import load_workspace
from .rigs import load_rig

__all__ = ["load_rig", "load_workspace"]
