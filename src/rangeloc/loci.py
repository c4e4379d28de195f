"""Loci: the sets of poses that explain a query, as exact curves and points.

Every locus knows the query it answers, so it can produce a pose and its
*witness* (beam origins and hit points) at any parameter.  Angles in radians,
lengths in metres, world frame.  A pose is ``(x, y, theta)``: beam 1's origin
and the world direction of beam 1's ray.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .errors import InputError
from .rig import Rig

TWO_PI = 2.0 * math.pi


def rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Query:
    """A rig and its readings (metres), validated.

    Attributes
    ----------
    rig : Rig
    readings : tuple of float, one per beam, each finite and > 0.
    """

    rig: Rig
    readings: tuple[float, ...]

    def __post_init__(self) -> None:
        readings = tuple(float(r) for r in np.atleast_1d(np.asarray(self.readings, dtype=float)))
        object.__setattr__(self, "readings", readings)
        if len(readings) != len(self.rig):
            raise InputError(f"got {len(readings)} readings for a rig of {len(self.rig)} beams")
        for k, r in enumerate(readings):
            if not math.isfinite(r) or r <= 0:
                raise InputError(f"reading d{k + 1} must be a finite positive distance, got {r!r}")

    @property
    def hits_body(self) -> np.ndarray:
        """Hit points in the body frame, (K, 2): origin + reading * direction."""
        ang = self.rig.angles
        d = np.asarray(self.readings)
        return self.rig.origins + d[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])

    def witness(self, x: float, y: float, theta: float) -> "Witness":
        R = rotation(theta)
        p = np.array([x, y])
        origins = p + self.rig.origins @ R.T
        hits = p + self.hits_body @ R.T
        return Witness(float(theta), (float(x), float(y)), tuple(map(tuple, origins.tolist())), tuple(map(tuple, hits.tolist())))

    def to_json(self) -> dict:
        return {
            "beams": [
                {"origin": list(b.origin), "angle": float(a), "reading": r}
                for b, a, r in zip(self.rig.beams, self.rig.angles, self.readings)
            ]
        }


@dataclass(frozen=True)
class Witness:
    """A pose on a locus with the evidence for it.

    ``position`` is beam 1's origin; ``origins[k]`` and ``hits[k]`` are beam
    k's origin and hit point (world frame, metres).
    """

    theta: float
    position: tuple[float, float]
    origins: tuple[tuple[float, float], ...]
    hits: tuple[tuple[float, float], ...]

    def to_json(self) -> dict:
        out = {"theta": self.theta, "position": list(self.position), "hits": [list(h) for h in self.hits]}
        if any(o != self.position for o in self.origins):
            out["origins"] = [list(o) for o in self.origins]
        return out


class Locus:
    """Base of all locus kinds."""

    kind: str
    edges: tuple[int, ...]
    query: Query

    def witness(self, param: float | None = None) -> Witness:
        x, y, th = self.pose(param)
        return self.query.witness(x, y, th)

    def pose(self, param: float | None = None) -> tuple[float, float, float]:  # pragma: no cover
        raise NotImplementedError

    def sample(self, n: int = 64) -> np.ndarray:  # pragma: no cover
        """Poses along the locus, (n, 3): x, y, theta."""
        raise NotImplementedError


@dataclass(eq=False)
class EllipticArc(Locus):
    """Poses ``(center + cos t * basis[0] + sin t * basis[1], t)`` for t in [theta_lo, theta_hi].

    ``0 <= theta_lo < 2*pi`` and ``theta_lo < theta_hi <= theta_lo + 2*pi``.
    The ellipse may be flat (basis vectors parallel): a segment traced back and
    forth, still parametrised by the heading.
    """

    edges: tuple[int, ...]
    theta_lo: float
    theta_hi: float
    center: np.ndarray
    basis: np.ndarray  # (2, 2): rows u, v
    query: Query = field(repr=False)
    kind: str = "arc"

    def position(self, theta) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        return self.center + np.cos(theta)[..., None] * self.basis[0] + np.sin(theta)[..., None] * self.basis[1]

    def pose(self, param: float | None = None) -> tuple[float, float, float]:
        th = 0.5 * (self.theta_lo + self.theta_hi) if param is None else float(param)
        x, y = self.position(th)
        return float(x), float(y), float(math.fmod(th, TWO_PI))

    def sample(self, n: int = 64) -> np.ndarray:
        th = np.linspace(self.theta_lo, self.theta_hi, n)
        return np.column_stack([self.position(th), np.mod(th, TWO_PI)])

    def contains_theta(self, theta: float, slack: float = 0.0) -> bool:
        t = self.theta_lo + math.fmod(theta - self.theta_lo + 4 * TWO_PI, TWO_PI)
        return t <= self.theta_hi + slack or (theta - slack <= self.theta_lo <= theta + slack)

    @property
    def conic(self) -> np.ndarray:
        """Implicit conic [A, B, C, D, E, F] of the whole ellipse, A + C = 1.

        ``A x^2 + B x y + C y^2 + D x + E y + F = 0``.  For a flat ellipse this is
        the double line through it.
        """
        return conic_of(self.center, self.basis)

    @property
    def length(self) -> float:
        """Arc length of the position curve, metres.

        Gauss-Legendre quadrature on pieces split where the speed is smallest:
        for a flat ellipse the speed |p'(theta)| has kinks there (it touches 0).
        """
        u, v = self.basis
        # speed^2 = a + b cos 2t + c sin 2t; its minima sit at 2t = atan2(c, b) + pi.
        b = 0.5 * (float(v @ v) - float(u @ u))
        c = -float(u @ v)
        t_min = 0.5 * (math.atan2(c, b) + math.pi)
        cuts = {self.theta_lo, self.theta_hi}
        for k in range(-2, 6):
            t = t_min + k * math.pi
            if self.theta_lo < t < self.theta_hi:
                cuts.add(t)
        edges = sorted(cuts)
        x, w = np.polynomial.legendre.leggauss(24)
        total = 0.0
        for a0, a1 in zip(edges[:-1], edges[1:]):
            segs = max(1, int(math.ceil((a1 - a0) / (math.pi / 16))))
            for lo, hi in zip(np.linspace(a0, a1, segs + 1)[:-1], np.linspace(a0, a1, segs + 1)[1:]):
                t = 0.5 * (hi - lo) * x + 0.5 * (lo + hi)
                dx = -np.sin(t)[:, None] * u + np.cos(t)[:, None] * v
                total += 0.5 * (hi - lo) * float(np.sum(w * np.hypot(dx[:, 0], dx[:, 1])))
        return total

    def to_json(self) -> dict:
        return {
            "kind": "arc",
            "edges": [int(e) for e in self.edges],
            "theta": [self.theta_lo, self.theta_hi],
            "center": self.center.tolist(),
            "basis": self.basis.tolist(),
            "conic": self.conic.tolist(),
            "witness": self.witness().to_json(),
        }


@dataclass(eq=False)
class Segment(Locus):
    """Poses ``(start + s (end - start), theta)`` for s in [0, 1], at a fixed heading."""

    edges: tuple[int, ...]
    theta: float
    start: np.ndarray
    end: np.ndarray
    query: Query = field(repr=False)
    kind: str = "segment"

    def pose(self, param: float | None = None) -> tuple[float, float, float]:
        s = 0.5 if param is None else float(param)
        x, y = self.start + s * (self.end - self.start)
        return float(x), float(y), self.theta

    def sample(self, n: int = 16) -> np.ndarray:
        s = np.linspace(0.0, 1.0, n)[:, None]
        pts = self.start + s * (self.end - self.start)
        return np.column_stack([pts, np.full(n, self.theta)])

    @property
    def length(self) -> float:
        return float(np.hypot(*(self.end - self.start)))

    def to_json(self) -> dict:
        return {
            "kind": "segment",
            "edges": [int(e) for e in self.edges],
            "theta": self.theta,
            "start": self.start.tolist(),
            "end": self.end.tolist(),
            "witness": self.witness().to_json(),
        }


@dataclass(eq=False)
class IsolatedPose(Locus):
    """One pose that explains every reading (three or more readings)."""

    edges: tuple[int, ...]
    theta: float
    position: np.ndarray
    query: Query = field(repr=False)
    kind: str = "point"

    def pose(self, param: float | None = None) -> tuple[float, float, float]:
        return float(self.position[0]), float(self.position[1]), self.theta

    def sample(self, n: int = 1) -> np.ndarray:
        return np.array([[self.position[0], self.position[1], self.theta]])

    length = 0.0

    def to_json(self) -> dict:
        return {
            "kind": "point",
            "edges": [int(e) for e in self.edges],
            "theta": self.theta,
            "position": self.position.tolist(),
            "witness": self.witness().to_json(),
        }


def conic_of(center: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Implicit conic of ``center + cos t u + sin t v``, normalised to A + C = 1.

    With U = [u v], points satisfy |adj(U) (x - c)|^2 = det(U)^2, which stays
    meaningful (a double line) when U is singular.
    """
    U = np.column_stack([basis[0], basis[1]])
    adj = np.array([[U[1, 1], -U[0, 1]], [-U[1, 0], U[0, 0]]])
    Q = adj.T @ adj
    det = float(np.linalg.det(U))
    cx, cy = center
    A, B, C = Q[0, 0], 2 * Q[0, 1], Q[1, 1]
    D = -2 * (Q[0, 0] * cx + Q[0, 1] * cy)
    E = -2 * (Q[0, 1] * cx + Q[1, 1] * cy)
    F = Q[0, 0] * cx * cx + 2 * Q[0, 1] * cx * cy + Q[1, 1] * cy * cy - det * det
    out = np.array([A, B, C, D, E, F])
    s = A + C
    return out / s if s != 0 else out


class LociList(Sequence):
    """A read-only sequence of loci, built on first access from arrays.

    Large answers (tens of thousands of loci on big maps) stay as arrays until
    someone looks at a locus; ``len()`` costs nothing.
    """

    def __init__(self, blocks: Sequence[tuple[int, "Callable[[int], Locus]"]] = ()):
        self._blocks = [(int(n), make) for n, make in blocks if n]
        self._starts = np.cumsum([0] + [n for n, _ in self._blocks])
        self._cache: dict[int, Locus] = {}

    @classmethod
    def of(cls, loci: Sequence[Locus]) -> "LociList":
        items = list(loci)
        return cls([(len(items), items.__getitem__)])

    def __len__(self) -> int:
        return int(self._starts[-1])

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        n = len(self)
        if index < 0:
            index += n
        if not 0 <= index < n:
            raise IndexError("locus index out of range")
        hit = self._cache.get(index)
        if hit is None:
            b = int(np.searchsorted(self._starts, index, side="right")) - 1
            hit = self._cache[index] = self._blocks[b][1](index - int(self._starts[b]))
        return hit

    def __repr__(self) -> str:
        return f"LociList({len(self)} loci)"


@dataclass
class Result:
    """The answer to a query: every locus, the query and timing statistics."""

    query: Query
    loci: Sequence[Locus]
    stats: dict

    FORMAT = "rangeloc-loci/1"

    def to_json(self) -> dict:
        return {
            "format": self.FORMAT,
            "query": self.query.to_json(),
            "loci": [l.to_json() for l in self.loci],
            "stats": dict(self.stats),
        }

    def __len__(self) -> int:
        return len(self.loci)

    def __iter__(self):
        return iter(self.loci)
