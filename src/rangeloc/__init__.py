"""rangeloc: where can a robot be, given a polygonal map and a few distance readings?

Public API (metres and radians everywhere)::

    from rangeloc import Workspace, Rig, locate, simulate
    ws = Workspace.load("map.geojson")
    rig = Rig.rotating(alpha)            # or Rig.two_sensor(alpha, (tx, ty))
    result = locate(ws, rig, [d1, d2])    # result.loci, result.to_json()
    readings = simulate(ws, rig, (x, y, theta))
    area = locate(ws, Rig.single(), [d1])  # one reading: regions (Area faces)
    headings(ws, (x, y), d1)              # the headings that read d1 at a position
"""

from .areas import Area, headings
from .errors import InputError, MapError
from .loci import EllipticArc, IsolatedPose, Locus, Query, Result, Segment, Witness
from .noise import Noise
from .rig import Beam, Rig
from .solver import locate, simulate
from .workspace import Workspace

__all__ = [
    "Area",
    "Beam",
    "EllipticArc",
    "InputError",
    "IsolatedPose",
    "Locus",
    "MapError",
    "Noise",
    "Query",
    "Result",
    "Rig",
    "Segment",
    "Witness",
    "Workspace",
    "headings",
    "locate",
    "simulate",
]

__version__ = "0.1.0"
