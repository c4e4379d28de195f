"""Sensor rigs: the beams a robot measures with, in its own frame.

Frames
------
The *body frame* is the frame of beam 1: its origin is beam 1's origin, its
x axis points along beam 1's ray, its y axis to the left.  A pose is
``(x, y, theta)``: beam 1's origin in world coordinates (metres) and the world
direction of beam 1's ray (radians, counter-clockwise from the world x axis).
Beam k has origin ``origin`` (metres, body frame) and direction ``angle``
(radians, counter-clockwise from beam 1's ray); in the world its origin is
``p + R(theta) origin`` and its direction ``theta + angle``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from .errors import InputError

TWO_PI = 2.0 * math.pi


def _finite(value: float, what: str) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{what} must be a finite number, got {value!r}")
    return value


@dataclass(frozen=True)
class Beam:
    """One range-measuring ray of a rig, in the body frame.

    Parameters
    ----------
    origin : tuple of float
        Ray origin in the body frame, metres.
    angle : float
        Ray direction relative to beam 1's ray, radians, counter-clockwise.
    """

    origin: tuple[float, float] = (0.0, 0.0)
    angle: float = 0.0

    def __post_init__(self) -> None:
        ox, oy = self.origin
        object.__setattr__(self, "origin", (_finite(ox, "beam origin x"), _finite(oy, "beam origin y")))
        object.__setattr__(self, "angle", _finite(self.angle, "beam angle"))

    @property
    def direction(self) -> np.ndarray:
        """Unit direction of the ray in the body frame."""
        return np.array([math.cos(self.angle), math.sin(self.angle)])


@dataclass(frozen=True)
class Rig:
    """A set of beams rigidly attached to the robot.

    Beam 1 defines the body frame, so it has origin (0, 0) and angle 0.  Use
    :meth:`rotating` for a single sensor that turns in place, :meth:`two_sensor`
    for two sensors read at once, or :meth:`from_beams` for any rig
    (:func:`rangeloc.load_rig` reads one from a file).
    """

    beams: tuple[Beam, ...]

    def __post_init__(self) -> None:
        beams = tuple(self.beams)
        object.__setattr__(self, "beams", beams)
        if len(beams) < 2:
            raise InputError(f"a rig needs at least 2 beams, got {len(beams)}")
        first = beams[0]
        if first.origin != (0.0, 0.0) or _wrap(first.angle) != 0.0:
            raise InputError("beam 1 defines the body frame: its origin must be (0, 0) and its angle 0")
        for k in range(len(beams)):
            for m in range(k):
                if _same_ray(beams[k], beams[m]):
                    raise InputError(
                        f"beams {m + 1} and {k + 1} are the same ray (same origin and direction); "
                        "a rig needs distinct beams"
                    )

    # -- constructors -------------------------------------------------
    @classmethod
    def rotating(cls, alpha: float) -> "Rig":
        """A sensor that reads, turns in place by ``alpha`` radians (CCW), reads again."""
        alpha = _finite(alpha, "alpha")
        return cls((Beam(), Beam((0.0, 0.0), _wrap(alpha))))

    @classmethod
    def two_sensor(cls, alpha: float, t: Sequence[float]) -> "Rig":
        """Two sensors: the second at offset ``t`` (metres, body frame), turned by ``alpha`` radians."""
        alpha = _finite(alpha, "alpha")
        tx, ty = (float(v) for v in t)
        return cls((Beam(), Beam((tx, ty), _wrap(alpha))))

    @classmethod
    def from_beams(cls, beams: Iterable[Beam | tuple]) -> "Rig":
        """A rig from :class:`Beam` objects or ``((x, y), angle)`` pairs."""
        out = []
        for b in beams:
            out.append(b if isinstance(b, Beam) else Beam(tuple(b[0]), float(b[1])))
        return cls(tuple(out))

    # -- views ----------------------------------------------------------
    def __len__(self) -> int:
        return len(self.beams)

    @property
    def origins(self) -> np.ndarray:
        """Beam origins in the body frame, shape (K, 2), metres."""
        return np.array([b.origin for b in self.beams], dtype=float)

    @property
    def angles(self) -> np.ndarray:
        """Beam directions relative to beam 1, shape (K,), radians in [0, 2*pi)."""
        return np.array([_wrap(b.angle) for b in self.beams], dtype=float)

    def to_json(self) -> dict:
        return {"beams": [{"origin": list(b.origin), "angle": b.angle} for b in self.beams]}


def _wrap(angle: float) -> float:
    a = math.fmod(angle, TWO_PI)
    if a < 0:
        a += TWO_PI
    if a >= TWO_PI:
        a = 0.0
    # Angles within rounding of a full turn are the same ray as angle 0.
    if min(a, TWO_PI - a) < 1e-14:
        a = 0.0
    return a


def _same_ray(a: Beam, b: Beam) -> bool:
    d = abs(_wrap(a.angle) - _wrap(b.angle))
    return (
        math.hypot(a.origin[0] - b.origin[0], a.origin[1] - b.origin[1]) < 1e-12
        and min(d, TWO_PI - d) < 1e-12
    )
