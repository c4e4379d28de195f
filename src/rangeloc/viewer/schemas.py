"""Request bodies of the viewer's JSON API, validated with pydantic.

The fields are the command line's: readings ``d1``, ``d2`` (``d3``) in
metres, turn angles ``alpha`` (``alpha2``) in degrees, the second sensor's
body-frame offset ``t`` in metres -- or a general rig as ``beams`` with one
``readings`` entry per beam.

Validation is strict on purpose: a string ``"1"`` or ``true`` where a number
belongs is an error, not silently coerced, and unknown fields are rejected so
that a typo (``alpa``) does not quietly fall back to a default.  Checks that
depend on the map (readings no longer than a multiple of its size) or on the
server's limits (number of beams) are made by :func:`rig_and_readings`, which
raises :class:`rangeloc.errors.InputError`.
"""

from __future__ import annotations

import math
from typing import Annotated, Optional

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..errors import InputError
from ..rig import Beam, Rig

#: Angles beyond this many degrees are certainly a mistake (and lose precision).
MAX_ANGLE_DEG = 1.0e4

Finite = Annotated[float, Field(allow_inf_nan=False)]
Degrees = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_ANGLE_DEG, le=MAX_ANGLE_DEG)]
Reading = Annotated[float, Field(allow_inf_nan=False, gt=0)]
# JSON has no tuples: a pair is a list of exactly two finite numbers.
Vec2 = Annotated[list[Finite], Field(min_length=2, max_length=2)]
# A hard cap independent of the server's configurable limit, so that the
# validator itself never walks a huge list.
_HARD_MAX_BEAMS = 256


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class BeamIn(_Strict):
    """One beam of a general rig: body-frame origin (m) and direction (degrees, or ``angle`` in radians)."""

    origin: Vec2 = Field(default_factory=lambda: [0.0, 0.0])
    angle_deg: Optional[Degrees] = None
    angle: Optional[Finite] = None

    @model_validator(mode="after")
    def _one_angle(self) -> "BeamIn":
        if (self.angle_deg is None) == (self.angle is None):
            raise ValueError("give a beam exactly one of angle_deg (degrees) or angle (radians)")
        if self.angle is not None and abs(self.angle) > math.radians(MAX_ANGLE_DEG):
            raise ValueError(f"beam angle must be at most {math.radians(MAX_ANGLE_DEG):.6g} rad in magnitude")
        return self

    def to_beam(self) -> Beam:
        rad = math.radians(self.angle_deg) if self.angle_deg is not None else float(self.angle)
        return Beam((float(self.origin[0]), float(self.origin[1])), rad)


class RigIn(_Strict):
    """A rig, either as the command line's ``alpha`` (+ ``t``, ``alpha2``) or as ``beams``."""

    alpha: Optional[Degrees] = None
    t: Optional[Vec2] = None
    alpha2: Optional[Degrees] = None
    beams: Optional[Annotated[list[BeamIn], Field(max_length=_HARD_MAX_BEAMS)]] = None

    def _check_rig_fields(self) -> None:
        if self.beams is not None:
            extra = [f for f in ("alpha", "t", "alpha2") if getattr(self, f) is not None]
            if extra:
                raise ValueError(f"give either beams or {', '.join(extra)}, not both")
        elif self.alpha is None:
            raise ValueError("give alpha (degrees) or beams")

    def rig(self) -> Rig:
        """The :class:`~rangeloc.rig.Rig` these fields describe (degrees become radians)."""
        if self.beams is not None:
            return Rig.from_beams([b.to_beam() for b in self.beams])
        alpha = math.radians(self.alpha)
        t = (0.0, 0.0) if self.t is None else (float(self.t[0]), float(self.t[1]))
        if self.alpha2 is None:
            return Rig.two_sensor(alpha, t) if self.t is not None else Rig.rotating(alpha)
        # A third reading: the second sensor turns a further alpha2 and reads again.
        return Rig.from_beams([((0.0, 0.0), 0.0), (t, alpha), (t, alpha + math.radians(self.alpha2))])


class LocateRequest(RigIn):
    """Body of ``POST /api/locate``."""

    model_config = ConfigDict(json_schema_extra={"examples": [
        {"d1": 1.0, "alpha": 45.0, "d2": 1.2},
        {"d1": 1.0, "alpha": -30.0, "d2": 0.8, "t": [0.1, -0.05]},
        {"d1": 1.0, "alpha": 90.0, "d2": 1.0, "alpha2": 90.0, "d3": 1.5},
        {"beams": [{"origin": [0.0, 0.0], "angle_deg": 0.0}, {"origin": [0.0, 0.0], "angle_deg": 120.0}],
         "readings": [0.9, 1.1]},
    ]})

    d1: Optional[Reading] = None
    d2: Optional[Reading] = None
    d3: Optional[Reading] = None
    readings: Optional[Annotated[list[Reading], Field(max_length=_HARD_MAX_BEAMS)]] = None

    @model_validator(mode="after")
    def _consistent(self) -> "LocateRequest":
        self._check_rig_fields()
        if self.beams is not None:
            flat = [f for f in ("d1", "d2", "d3") if getattr(self, f) is not None]
            if flat:
                raise ValueError(f"with beams give readings, not {', '.join(flat)}")
            if self.readings is None:
                raise ValueError("with beams give readings (one per beam)")
            if len(self.readings) != len(self.beams):
                raise ValueError(f"got {len(self.readings)} readings for {len(self.beams)} beams")
            return self
        if self.readings is not None:
            raise ValueError("readings go with beams; with alpha give d1 and d2 (and d3 with alpha2)")
        missing = [f for f in ("d1", "d2") if getattr(self, f) is None]
        if missing:
            raise ValueError(f"missing {' and '.join(missing)}")
        if (self.alpha2 is None) != (self.d3 is None):
            raise ValueError("a third reading needs both alpha2 and d3")
        return self

    def values(self) -> list[float]:
        """The readings in beam order, metres."""
        if self.readings is not None:
            return [float(r) for r in self.readings]
        out = [float(self.d1), float(self.d2)]
        if self.d3 is not None:
            out.append(float(self.d3))
        return out


class SimulateRequest(RigIn):
    """Body of ``POST /api/simulate``: a rig and a pose ``[x, y, theta_deg]``."""

    model_config = ConfigDict(json_schema_extra={"examples": [{"alpha": 90.0, "pose": [0.4, -1.35, 30.0]}]})

    pose: Annotated[list[Finite], Field(min_length=3, max_length=3)]

    @model_validator(mode="after")
    def _consistent(self) -> "SimulateRequest":
        self._check_rig_fields()
        if abs(self.pose[2]) > MAX_ANGLE_DEG:
            raise ValueError(f"pose heading must be at most {MAX_ANGLE_DEG:g} degrees in magnitude")
        return self


class LocalRequest(_Strict):
    """Body of ``POST /api/local``: the paper's two-wall view.

    L1 is the x axis, L2 passes through the origin with slope ``m2`` (or at
    ``wall_angle_deg`` from L1, which also allows a vertical L2).
    """

    model_config = ConfigDict(json_schema_extra={"examples": [{"d1": 1.0, "alpha": 60.0, "d2": 1.5, "m2": 2.0}]})

    d1: Reading
    alpha: Degrees
    d2: Reading
    t: Optional[Vec2] = None
    m2: Optional[Finite] = None
    wall_angle_deg: Optional[Degrees] = None

    @model_validator(mode="after")
    def _one_wall(self) -> "LocalRequest":
        if (self.m2 is None) == (self.wall_angle_deg is None):
            raise ValueError("give exactly one of m2 (slope of L2) or wall_angle_deg")
        return self

    def wall_angle(self) -> float:
        """Direction of L2 from L1, radians."""
        return math.atan(self.m2) if self.m2 is not None else math.radians(self.wall_angle_deg)


def check_sizes(rig: Rig, readings: list[float] | None, scale: float, reading_factor: float, max_beams: int) -> None:
    """Map- and server-dependent limits.

    Raises
    ------
    InputError
        More than ``max_beams`` beams, or a reading or beam offset longer than
        ``reading_factor`` times the map's size (its bounding-box diagonal).
    """
    if len(rig) > max_beams:
        raise InputError(f"at most {max_beams} beams, got {len(rig)}")
    limit = reading_factor * max(scale, 1e-9)
    for k, r in enumerate(readings or []):
        if r > limit:
            raise InputError(
                f"reading d{k + 1} = {r:.6g} m is longer than {reading_factor:g} x the map's size ({limit:.6g} m)"
            )
    for k, b in enumerate(rig.beams):
        if math.hypot(*b.origin) > limit:
            raise InputError(f"beam {k + 1}'s origin is farther than {limit:.6g} m from beam 1's")
