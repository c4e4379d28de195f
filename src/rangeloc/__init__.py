"""rangeloc: where can a robot be, given a polygonal map and a few distance readings?

Public API (metres and radians everywhere)::

    from rangeloc import Rig, load_workspace, locate, simulate
    ws = load_workspace("map.geojson")   # any supported map file (rangeloc.io)
    rig = Rig.rotating(alpha)            # or Rig.two_sensor(alpha, (tx, ty))
    result = locate(ws, rig, [d1, d2])    # result.loci, result.to_json()
    readings = simulate(ws, rig, (x, y, theta))
    rig = load_rig("rig.yaml")           # a rig file (rangeloc.io)
    area = locate(ws, Rig.single(), [d1])  # one reading: regions (Area faces)
    headings(ws, (x, y), d1)              # the headings that read d1 at a position
    scan = load_scan("scan.yaml")        # a LaserScan (YAML, JSON; load_bag_scan for bags)
    result = localize_scan(ws, scan, noise=Noise(abs=0.03), outliers=0.1)

The loaders live in :mod:`rangeloc.io` (I/O depends on the model, never the
reverse) and are imported on first use, so that ``import rangeloc.workspace``
does not load the readers.
"""

from .areas import Area, headings
from .errors import InputError, MapError
from .loci import EllipticArc, IsolatedPose, Locus, Query, Result, Segment, Witness
from .noise import Noise
from .rig import Beam, Rig
from .scan import LaserScan, ScanHypothesis, ScanResult, localize_scan, simulate_scan
from .solver import locate, simulate
from .workspace import Workspace

__all__ = [
    "Area",
    "Beam",
    "EllipticArc",
    "InputError",
    "IsolatedPose",
    "LaserScan",
    "Locus",
    "MapError",
    "Noise",
    "Query",
    "Result",
    "Rig",
    "ScanHypothesis",
    "ScanResult",
    "Segment",
    "Witness",
    "Workspace",
    "headings",
    "load_bag_scan",
    "load_rig",
    "load_scan",
    "load_workspace",
    "localize_scan",
    "locate",
    "simulate",
    "simulate_scan",
]

#: Names served from :mod:`rangeloc.io`, imported on first access.
_IO_NAMES = ("load_workspace", "load_rig", "load_scan", "load_bag_scan")


def __getattr__(name: str):
    if name in _IO_NAMES:
        from . import io

        return getattr(io, name)
    raise AttributeError(f"module 'rangeloc' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_IO_NAMES))


__version__ = "0.1.0"
