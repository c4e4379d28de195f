"""rangeloc: where can a robot be, given a polygonal map and a few distance readings?

Public API (metres and radians everywhere)::

    from rangeloc import Rig, load_workspace, locate, simulate
    ws = load_workspace("map.geojson")   # any supported map file (rangeloc.io)
    rig = Rig.rotating(alpha)            # or Rig.two_sensor(alpha, (tx, ty))
    result = locate(ws, rig, [d1, d2])    # result.loci, result.to_json()
    readings = simulate(ws, rig, (x, y, theta))
    rig = load_rig("rig.yaml")           # a rig file (rangeloc.io)

The loaders live in :mod:`rangeloc.io` (I/O depends on the model, never the
reverse) and are imported on first use, so that ``import rangeloc.workspace``
does not load the readers.
"""

from .errors import InputError, MapError
from .loci import EllipticArc, IsolatedPose, Locus, Query, Result, Segment, Witness
from .rig import Beam, Rig
from .solver import locate, simulate
from .workspace import Workspace

__all__ = [
    "Beam",
    "EllipticArc",
    "InputError",
    "IsolatedPose",
    "Locus",
    "MapError",
    "Query",
    "Result",
    "Rig",
    "Segment",
    "Witness",
    "Workspace",
    "load_rig",
    "load_workspace",
    "locate",
    "simulate",
]

#: Names served from :mod:`rangeloc.io`, imported on first access.
_IO_NAMES = ("load_workspace", "load_rig")


def __getattr__(name: str):
    if name in _IO_NAMES:
        from . import io

        return getattr(io, name)
    raise AttributeError(f"module 'rangeloc' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_IO_NAMES))


__version__ = "0.1.0"
