"""Loci: the sets of poses that explain a query, as exact curves and points.

Every locus knows the query it answers, so it can produce a pose and its
*witness* (beam origins and hit points) at any parameter.  Angles in radians,
lengths in metres, world frame.  A pose is ``(x, y, theta)``: beam 1's origin
and the world direction of beam 1's ray.

Answers stay columnar until someone asks for objects: the solver hands over
*blocks* (:class:`LocusBlock`), each many loci of one kind as one numpy array
per field.  :meth:`Result.arrays` returns those arrays; iterating
:attr:`Result.loci` makes the locus objects a block at a time in compiled
code (their array fields stay rows of the block's arrays until read);
:meth:`Result.to_json` builds the JSON dicts in bulk from columns (vectorised
conics, poses and witnesses) and :meth:`Result.dumps` writes the same
document's JSON text straight from those columns, with no Python object per
locus, so that looking at an answer costs little next to computing it.
"""

from __future__ import annotations

import gc
import math
from abc import ABC, abstractmethod
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np

from .errors import InputError
from . import hazmat
from .hazmat import _core
from .noise import Noise, as_noise
from .rig import Rig

TWO_PI = 2.0 * math.pi


def rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Query:
    """A rig, its readings (metres) and their noise bounds, validated.

    Attributes
    ----------
    rig : Rig
    readings : tuple of float, one per beam, each finite and > 0.
    noise : Noise or None
        Error bounds of the readings; ``None`` (or all bounds zero): exact.
    """

    rig: Rig
    readings: tuple[float, ...]
    noise: Noise | None = None

    def __post_init__(self) -> None:
        readings = tuple(float(r) for r in np.atleast_1d(np.asarray(self.readings, dtype=float)))
        object.__setattr__(self, "readings", readings)
        object.__setattr__(self, "noise", as_noise(self.noise))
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

    def witness_points(self, poses: np.ndarray, hits_body: np.ndarray | None = None,
                       origins: bool = True) -> tuple[np.ndarray | None, np.ndarray]:
        """World beam origins and hit points at many poses (n, 3): two (n, K, 2) arrays.

        ``hits_body`` (K, 2) replaces the body-frame hit points (default: the
        readings'); ``origins=False`` skips the origins (None in their place).
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        p = poses[:, None, :2]

        def world(w: np.ndarray) -> np.ndarray:
            return p + np.stack([c * w[:, 0] - s * w[:, 1], s * w[:, 0] + c * w[:, 1]], axis=-1)

        return world(self.rig.origins) if origins else None, world(self.hits_body if hits_body is None else hits_body)

    def to_json(self) -> dict:
        out = {
            "beams": [
                {"origin": list(b.origin), "angle": float(a), "reading": r}
                for b, a, r in zip(self.rig.beams, self.rig.angles, self.readings)
            ]
        }
        if self.noise is not None:
            out["noise"] = self.noise.to_json()
        return out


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

    __slots__ = ()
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


class _BlockRowLocus(Locus):
    """A locus whose array fields may still be rows of its block's arrays.

    Made by a block (:meth:`LocusBlock.loci`), the array fields hold the
    block's whole arrays and ``_row`` the locus's row; the first read of any
    of them takes the rows (views, as iterating the arrays gives).  Iterating
    thousands of loci then makes no array object until one is looked at.
    Subclasses list their fields (``_FIELDS``, the constructor's order) and
    their array fields (``_ARRAYS``: each stored in the slot ``_<name>``).
    """

    __slots__ = ("_row",)
    _FIELDS: tuple[str, ...] = ()
    _ARRAYS: tuple[str, ...] = ()

    def _take_rows(self) -> None:
        row = self._row
        self._row = -1
        for name in self._ARRAYS:
            slot = "_" + name
            setattr(self, slot, getattr(self, slot)[row])

    @classmethod
    def _of_block(cls, n: int, query: Query, **columns) -> list:
        """The n loci of a block (:func:`rangeloc.hazmat._core.instances`): a column per field, one row
        per locus (an array field's column: the block's whole array, taken row by row when first read)."""
        per_locus = {k: np.ascontiguousarray(v) for k, v in columns.items() if k not in cls._ARRAYS}
        per_locus["_row"] = np.arange(n, dtype=np.int64)
        shared = {"_" + k: columns[k] for k in cls._ARRAYS}
        shared["query"] = query
        with _no_gc():
            return _core.instances(cls, n, per_locus, shared)

    def __reduce__(self):
        return type(self), tuple(getattr(self, f) for f in self._FIELDS)

    def __repr__(self) -> str:
        shown = ", ".join(f"{f}={getattr(self, f)!r}" for f in self._FIELDS if f != "query")
        return f"{type(self).__name__}({shown}, kind={self.kind!r})"


def _array_field(name: str, doc: str) -> property:
    """The property of array field ``name`` of a :class:`_BlockRowLocus` (stored in slot ``_name``)."""
    slot = "_" + name

    def get(self):
        if self._row >= 0:
            self._take_rows()
        return getattr(self, slot)

    def set(self, value):
        if self._row >= 0:
            self._take_rows()
        setattr(self, slot, value)

    return property(get, set, doc=doc)


class EllipticArc(_BlockRowLocus):
    """Poses ``(center + cos t * basis[0] + sin t * basis[1], t)`` for t in [theta_lo, theta_hi].

    ``0 <= theta_lo < 2*pi`` and ``theta_lo < theta_hi <= theta_lo + 2*pi``.
    The ellipse may be flat (basis vectors parallel): a segment traced back and
    forth, still parametrised by the heading.
    """

    __slots__ = ("edges", "theta_lo", "theta_hi", "_center", "_basis", "query")
    _FIELDS = ("edges", "theta_lo", "theta_hi", "center", "basis", "query")
    _ARRAYS = ("center", "basis")
    kind = "arc"
    center = _array_field("center", "(2,) metres")
    basis = _array_field("basis", "(2, 2): rows u, v (metres)")

    def __init__(self, edges: tuple[int, ...], theta_lo: float, theta_hi: float, center: np.ndarray, basis: np.ndarray,
                 query: Query):
        self.edges, self.theta_lo, self.theta_hi, self.query = edges, theta_lo, theta_hi, query
        self._center, self._basis, self._row = center, basis, -1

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
        """Arc length of the position curve, metres (see :func:`arc_lengths`)."""
        return float(arc_lengths(self.basis[None], np.array([self.theta_lo]), np.array([self.theta_hi]))[0])

    def to_json(self) -> dict:
        return ArcBlock.of([self]).to_json()[0]


class Segment(_BlockRowLocus):
    """Poses ``(start + s (end - start), theta)`` for s in [0, 1], at a fixed heading."""

    __slots__ = ("edges", "theta", "_start", "_end", "query")
    _FIELDS = ("edges", "theta", "start", "end", "query")
    _ARRAYS = ("start", "end")
    kind = "segment"
    start = _array_field("start", "(2,) metres")
    end = _array_field("end", "(2,) metres")

    def __init__(self, edges: tuple[int, ...], theta: float, start: np.ndarray, end: np.ndarray, query: Query):
        self.edges, self.theta, self.query = edges, theta, query
        self._start, self._end, self._row = start, end, -1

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
        return SegmentBlock.of([self]).to_json()[0]


class IsolatedPose(_BlockRowLocus):
    """One pose that explains every reading (three or more readings)."""

    __slots__ = ("edges", "theta", "_position", "query")
    _FIELDS = ("edges", "theta", "position", "query")
    _ARRAYS = ("position",)
    kind = "point"
    position = _array_field("position", "(2,) metres")

    def __init__(self, edges: tuple[int, ...], theta: float, position: np.ndarray, query: Query):
        self.edges, self.theta, self.query = edges, theta, query
        self._position, self._row = position, -1

    def pose(self, param: float | None = None) -> tuple[float, float, float]:
        return float(self.position[0]), float(self.position[1]), self.theta

    def sample(self, n: int = 1) -> np.ndarray:
        return np.array([[self.position[0], self.position[1], self.theta]])

    @property
    def length(self) -> float:
        return 0.0

    def to_json(self) -> dict:
        return PointBlock.of([self]).to_json()[0]


# ----------------------------------------------------------------------
# geometry of many loci at once
def conics(center: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Implicit conics (n, 6) of ellipses ``center + cos t u + sin t v``, normalised to A + C = 1.

    ``center`` (n, 2), ``basis`` (n, 2, 2) with rows u, v.  With U = [u v],
    points satisfy |adj(U) (x - c)|^2 = det(U)^2, which stays meaningful (a
    double line) when U is singular.
    """
    center = np.asarray(center, dtype=float).reshape(-1, 2)
    basis = np.asarray(basis, dtype=float).reshape(-1, 2, 2)
    ux, uy, vx, vy = basis[:, 0, 0], basis[:, 0, 1], basis[:, 1, 0], basis[:, 1, 1]
    # U = [[ux, vx], [uy, vy]]; adj(U) = [[vy, -vx], [-uy, ux]]; Q = adj^T adj.
    q00 = vy * vy + uy * uy
    q01 = -vy * vx - uy * ux
    q11 = vx * vx + ux * ux
    det = ux * vy - vx * uy
    cx, cy = center[:, 0], center[:, 1]
    out = np.column_stack(
        [
            q00,
            2 * q01,
            q11,
            -2 * (q00 * cx + q01 * cy),
            -2 * (q01 * cx + q11 * cy),
            q00 * cx * cx + 2 * q01 * cx * cy + q11 * cy * cy - det * det,
        ]
    )
    s = out[:, 0] + out[:, 2]
    return np.where((s != 0)[:, None], out / np.where(s != 0, s, 1.0)[:, None], out)


def conic_of(center: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Implicit conic [A, B, C, D, E, F] of one ellipse (see :func:`conics`)."""
    return conics(np.asarray(center)[None], np.asarray(basis)[None])[0]


def arc_lengths(basis: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Arc lengths (metres) of the position curves ``c + cos t u + sin t v`` over [lo, hi], in closed form.

    The speed is
    ``|p'(t)|^2 = a + R cos 2(t - phi) = (a + R) (1 - m sin^2(t - phi))`` with
    ``a = (|u|^2 + |v|^2) / 2``, ``R = hypot((|v|^2 - |u|^2) / 2, u . v)``,
    ``m = 2R / (a + R)`` in [0, 1], so the length is
    ``sqrt(a + R) (E(hi - phi | m) - E(lo - phi | m))``, E the incomplete
    elliptic integral of the second kind (:func:`scipy.special.ellipeinc`;
    ``m = 1`` for flat ellipses, whose speed touches 0).  Arguments are
    reduced to [-pi/2, pi/2] first (``E(x + k pi) = E(x) + 2 k E(m)``), so
    the error is a few ulps of ``sqrt(a + R)`` (the ellipse's size) whatever
    the range or the flatness: relative 1e-13 against adaptive quadrature, also
    for nearly flat ellipses, where quadrature of the speed's narrow valley
    erred by 1e-7.

    Parameters
    ----------
    basis : (n, 2, 2)
        Rows u, v of each ellipse, metres.
    lo, hi : (n,)
        Parameter ranges, radians, lo <= hi.
    """
    # (scipy.special costs ~0.1 s to import: only once a length is asked for.)
    from scipy.special import ellipe, ellipeinc

    basis = np.asarray(basis, dtype=float).reshape(-1, 2, 2)
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    if len(lo) == 0:
        return np.zeros(0)
    u, v = basis[:, 0], basis[:, 1]
    uu, vv, uv = np.einsum("ij,ij->i", u, u), np.einsum("ij,ij->i", v, v), np.einsum("ij,ij->i", u, v)
    a = 0.5 * (uu + vv)
    r = np.hypot(0.5 * (vv - uu), -uv)
    phi = 0.5 * np.arctan2(-uv, 0.5 * (vv - uu))
    top = a + r
    m = np.minimum(np.divide(2.0 * r, top, out=np.zeros_like(top), where=top > 0), 1.0)
    k_lo, k_hi = np.round((lo - phi) / math.pi), np.round((hi - phi) / math.pi)
    x_lo, x_hi = (lo - phi) - k_lo * math.pi, (hi - phi) - k_hi * math.pi
    turns = (k_hi - k_lo) * 2.0 * ellipe(m)
    return np.sqrt(top) * (ellipeinc(x_hi, m) - ellipeinc(x_lo, m) + turns)


@contextmanager
def _no_gc() -> Iterator[None]:
    """Building tens of thousands of small objects: the cyclic garbage collector
    would run dozens of times over them for nothing (they hold no cycles)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def describe(n: int, **columns) -> "_core.Records":
    """n records with the given keys, described by columns, not built (:class:`rangeloc.hazmat._core.Records`).

    A numeric array column (first axis: the records) gives nested lists of
    numbers, a list or tuple one object per record, a described column
    (:func:`describe`) one nested record per record, anything else the same
    object in every record.  ``.build()`` makes the dicts; :func:`dumps`
    writes the records' JSON text straight from the columns.
    """
    return _core.Records(int(n), {k: np.ascontiguousarray(c) if isinstance(c, np.ndarray) else c for k, c in columns.items()})


def build(described: "_core.Records") -> list[dict]:
    """The dicts of described records, built in bulk (the collector kept off)."""
    with _no_gc():
        return described.build()


def records(n: int, **columns) -> list[dict]:
    """n dicts with the given keys, built in bulk from columns (see :func:`describe`)."""
    return build(describe(n, **columns))


def dumps(obj, indent: int | None = None) -> bytes:
    """JSON bytes of ``obj``, described records (:func:`describe`) included, as ``json.dumps`` writes them.

    ``indent=None``: compact (separators ``","`` and ``":"``); an integer:
    ``json.dumps(obj, indent=indent)`` byte for byte.  Floats are written as
    Python's ``repr`` (shortest round trip), strings ASCII-only.  Thousands
    of described records of numbers are written on the kernel threads
    (:data:`rangeloc.hazmat.THREADS`), without the GIL.
    """
    return _core.dumps(obj, -1 if indent is None else int(indent), hazmat.THREADS)


def _witness_json(query: Query, poses: np.ndarray, hits_body: np.ndarray | None = None) -> "_core.Records":
    """The ``witness`` objects of many poses (n, 3), described in bulk."""
    # (Origins only where a beam is offset: elsewhere they are the position, and not written.)
    offset = bool(np.any(query.rig.origins != 0.0))
    origins, hits = query.witness_points(poses, hits_body, origins=offset)
    cols = {"theta": poses[:, 2], "position": poses[:, :2], "hits": hits}
    if offset:
        cols["origins"] = origins
    return describe(len(poses), **cols)


# ----------------------------------------------------------------------
# blocks: many loci of one kind, columnar
def csr_rows(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The rows ``starts[i] .. starts[i] + counts[i] - 1`` of every range i, concatenated in order.

    Blocks keep variable-length parts (a face's rings, a ring's points, a cell's
    vertices) as one array with start offsets; these rows gather some of them,
    in a chosen order, without a Python loop.
    """
    starts = np.asarray(starts, dtype=np.int64)
    counts = np.asarray(counts, dtype=np.int64)
    placed = np.cumsum(counts) - counts  # where each range starts in the output
    return np.arange(int(counts.sum()), dtype=np.int64) + np.repeat(starts - placed, counts)


class LocusBlock(ABC):
    """Many loci of one kind, one numpy array per field.

    Subclasses define the fields; every block answers its count, its arrays,
    its locus objects (built in bulk) and its JSON (built in bulk).
    """

    kind: str
    query: Query

    @abstractmethod
    def __len__(self) -> int: ...

    @abstractmethod
    def arrays(self) -> dict[str, np.ndarray]:
        """The block's fields, one array per field, one row per locus."""

    @abstractmethod
    def loci(self) -> list[Locus]:
        """All loci of the block as objects."""

    @abstractmethod
    def to_json(self) -> list[dict]:
        """All loci of the block as ``rangeloc-loci/1`` JSON objects."""

    def json_records(self) -> "_core.Records | list[dict]":
        """The JSON objects of :meth:`to_json`, described by columns where the block can
        (:func:`describe`: :func:`dumps` then writes them without building them),
        else built."""
        return self.to_json()

    def locus(self, n: int) -> Locus:
        """Locus n alone (default: through :meth:`take`)."""
        return self.take(np.array([n])).loci()[0]

    @abstractmethod
    def take(self, rows: np.ndarray) -> "LocusBlock":
        """The block of the given rows."""



class ArcBlock(LocusBlock):
    """Elliptic arcs: ``edges`` (n, K), ``theta`` (n, 2) [lo, hi], ``center`` (n, 2), ``basis`` (n, 2, 2)."""

    kind = "arc"

    def __init__(self, query: Query, edges: np.ndarray, theta: np.ndarray, center: np.ndarray, basis: np.ndarray):
        self.query = query
        self.theta = np.asarray(theta, dtype=float).reshape(-1, 2)
        self.edges = np.asarray(edges, dtype=np.int64).reshape(len(self.theta), len(query.rig))
        self.center = np.asarray(center, dtype=float).reshape(-1, 2)
        self.basis = np.asarray(basis, dtype=float).reshape(-1, 2, 2)

    @classmethod
    def of(cls, arcs: Sequence[EllipticArc]) -> "ArcBlock":
        return cls(
            arcs[0].query,
            np.array([a.edges for a in arcs]),
            np.array([[a.theta_lo, a.theta_hi] for a in arcs]),
            np.array([a.center for a in arcs]),
            np.array([a.basis for a in arcs]),
        )

    def __len__(self) -> int:
        return len(self.theta)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"edges": self.edges, "theta": self.theta, "center": self.center, "basis": self.basis}

    def take(self, rows: np.ndarray) -> "ArcBlock":
        return ArcBlock(self.query, self.edges[rows], self.theta[rows], self.center[rows], self.basis[rows])

    def loci(self) -> list[Locus]:
        return EllipticArc._of_block(len(self), edges=self.edges, theta_lo=self.theta[:, 0], theta_hi=self.theta[:, 1],
                                     center=self.center, basis=self.basis, query=self.query)

    def lengths(self) -> np.ndarray:
        return arc_lengths(self.basis, self.theta[:, 0], self.theta[:, 1])

    def witness_poses(self) -> np.ndarray:
        """The witness pose of each arc (mid-range), (n, 3)."""
        mid = 0.5 * (self.theta[:, 0] + self.theta[:, 1])
        xy = self.center + np.cos(mid)[:, None] * self.basis[:, 0] + np.sin(mid)[:, None] * self.basis[:, 1]
        return np.column_stack([xy, np.fmod(mid, TWO_PI)])

    def json_records(self) -> "_core.Records":
        return describe(
            len(self), kind="arc", edges=self.edges, theta=self.theta, center=self.center, basis=self.basis,
            conic=conics(self.center, self.basis), witness=_witness_json(self.query, self.witness_poses()),
        )

    def to_json(self) -> list[dict]:
        return build(self.json_records())


class SegmentBlock(LocusBlock):
    """Straight pieces at fixed headings: ``edges`` (n, K), ``theta`` (n,), ``start``, ``end`` (n, 2)."""

    kind = "segment"

    def __init__(self, query: Query, edges: np.ndarray, theta: np.ndarray, start: np.ndarray, end: np.ndarray):
        self.query = query
        self.theta = np.asarray(theta, dtype=float).reshape(-1)
        self.edges = np.asarray(edges, dtype=np.int64).reshape(len(self.theta), len(query.rig))
        self.start = np.asarray(start, dtype=float).reshape(-1, 2)
        self.end = np.asarray(end, dtype=float).reshape(-1, 2)

    @classmethod
    def of(cls, segs: Sequence[Segment]) -> "SegmentBlock":
        return cls(
            segs[0].query, np.array([s.edges for s in segs]), np.array([s.theta for s in segs]),
            np.array([s.start for s in segs]), np.array([s.end for s in segs]),
        )

    def __len__(self) -> int:
        return len(self.theta)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"edges": self.edges, "theta": self.theta, "start": self.start, "end": self.end}

    def take(self, rows: np.ndarray) -> "SegmentBlock":
        return SegmentBlock(self.query, self.edges[rows], self.theta[rows], self.start[rows], self.end[rows])

    def loci(self) -> list[Locus]:
        return Segment._of_block(len(self), edges=self.edges, theta=self.theta, start=self.start, end=self.end, query=self.query)

    def lengths(self) -> np.ndarray:
        return np.hypot(*(self.end - self.start).T)

    def witness_poses(self) -> np.ndarray:
        xy = self.start + 0.5 * (self.end - self.start)
        return np.column_stack([xy, self.theta])

    def json_records(self) -> "_core.Records":
        return describe(
            len(self), kind="segment", edges=self.edges, theta=self.theta, start=self.start, end=self.end,
            witness=_witness_json(self.query, self.witness_poses()),
        )

    def to_json(self) -> list[dict]:
        return build(self.json_records())


class PointBlock(LocusBlock):
    """Isolated poses: ``edges`` (n, K), ``pose`` (n, 3) x, y, theta."""

    kind = "point"

    def __init__(self, query: Query, edges: np.ndarray, pose: np.ndarray):
        self.query = query
        self.pose = np.asarray(pose, dtype=float).reshape(-1, 3)
        self.edges = np.asarray(edges, dtype=np.int64).reshape(len(self.pose), len(query.rig))

    @classmethod
    def of(cls, points: Sequence[IsolatedPose]) -> "PointBlock":
        return cls(points[0].query, np.array([p.edges for p in points]), np.array([p.pose() for p in points]))

    def __len__(self) -> int:
        return len(self.pose)

    def arrays(self) -> dict[str, np.ndarray]:
        return {"edges": self.edges, "pose": self.pose}

    def take(self, rows: np.ndarray) -> "PointBlock":
        return PointBlock(self.query, self.edges[rows], self.pose[rows])

    def loci(self) -> list[Locus]:
        return IsolatedPose._of_block(len(self), edges=self.edges, theta=self.pose[:, 2], position=self.pose[:, :2], query=self.query)

    def lengths(self) -> np.ndarray:
        return np.zeros(len(self))

    def json_records(self) -> "_core.Records":
        return describe(
            len(self), kind="point", edges=self.edges, theta=self.pose[:, 2], position=self.pose[:, :2],
            witness=_witness_json(self.query, self.pose),
        )

    def to_json(self) -> list[dict]:
        return build(self.json_records())


class ObjectBlock(LocusBlock):
    """Loci given as objects (any kinds): what :meth:`LociList.of` wraps."""

    def __init__(self, items: Sequence[Locus]):
        self.items = list(items)
        self.query = self.items[0].query if self.items else None  # type: ignore[assignment]
        self.kind = "mixed"

    def __len__(self) -> int:
        return len(self.items)

    def arrays(self) -> dict[str, np.ndarray]:  # pragma: no cover - grouped by kind in Result.arrays
        raise TypeError("an ObjectBlock holds several kinds; see Result.arrays()")

    def by_kind(self) -> list[LocusBlock]:
        """The objects as columnar blocks, one per kind (in order of first appearance)."""
        kinds: dict[str, list[Locus]] = {}
        for item in self.items:
            kinds.setdefault(item.kind, []).append(item)
        out = []
        for kind, items in kinds.items():
            cls = _BLOCK_OF_KIND.get(kind)
            if cls is None:
                raise TypeError(f"no columnar form for loci of kind {kind!r}")
            out.append(cls.of(items))
        return out

    def take(self, rows: np.ndarray) -> "ObjectBlock":
        return ObjectBlock([self.items[int(r)] for r in rows])

    def locus(self, n: int) -> Locus:
        return self.items[n]

    def loci(self) -> list[Locus]:
        return list(self.items)

    def to_json(self) -> list[dict]:
        return [item.to_json() for item in self.items]


#: The columnar block of each locus kind (answer kinds of the other modules register here).
_BLOCK_OF_KIND: dict[str, type] = {"arc": ArcBlock, "segment": SegmentBlock, "point": PointBlock}


def register_block(kind: str, cls: type) -> None:
    """Declare the columnar block class of a locus kind (for :meth:`ObjectBlock.by_kind`)."""
    _BLOCK_OF_KIND[kind] = cls


class LociList(Sequence):
    """A read-only sequence of loci over columnar blocks.

    ``len()`` costs nothing; indexing builds one locus (and keeps it);
    iteration builds each block's loci in bulk.
    """

    def __init__(self, blocks: Sequence[LocusBlock] = ()):
        self.blocks: list[LocusBlock] = [b for b in blocks if len(b)]
        self._starts = np.cumsum([0] + [len(b) for b in self.blocks])
        self._built: dict[int, list[Locus]] = {}
        self._cache: dict[int, Locus] = {}

    @classmethod
    def of(cls, loci: Sequence[Locus]) -> "LociList":
        return cls([ObjectBlock(loci)])

    def __len__(self) -> int:
        return int(self._starts[-1])

    def _block_loci(self, b: int) -> list[Locus]:
        built = self._built.get(b)
        if built is None:
            built = self._built[b] = self.blocks[b].loci()
        return built

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(len(self)))]
        n = len(self)
        index = int(index)
        if index < 0:
            index += n
        if not 0 <= index < n:
            raise IndexError("locus index out of range")
        b = int(np.searchsorted(self._starts, index, side="right")) - 1
        j = index - int(self._starts[b])
        built = self._built.get(b)
        if built is not None:
            return built[j]
        hit = self._cache.get(index)
        if hit is None:
            hit = self._cache[index] = self.blocks[b].locus(j)
        return hit

    def __iter__(self) -> Iterator[Locus]:
        for b in range(len(self.blocks)):
            yield from self._block_loci(b)

    def __repr__(self) -> str:
        return f"LociList({len(self)} loci)"


@dataclass
class Result:
    """The answer to a query: every locus, the query and timing statistics.

    ``loci`` is a :class:`LociList` (a plain sequence of loci is wrapped in
    one); :meth:`arrays` gives the columnar form, :meth:`to_json` the
    ``rangeloc-loci/1`` document.
    """

    query: Query
    loci: Sequence[Locus]
    stats: dict

    FORMAT = "rangeloc-loci/1"

    def __post_init__(self) -> None:
        if not isinstance(self.loci, LociList):
            self.loci = LociList.of(list(self.loci))

    def _columnar(self) -> list[LocusBlock]:
        out: list[LocusBlock] = []
        for b in self.loci.blocks:  # type: ignore[attr-defined]
            out.extend(b.by_kind() if isinstance(b, ObjectBlock) else [b])
        return out

    def arrays(self) -> dict[str, dict[str, np.ndarray]]:
        """The loci as columns: ``{kind: {field: array}}``, rows in the order of :attr:`loci` within each kind.

        Kinds and fields: ``arc`` -- ``edges`` (n, K) int, ``theta`` (n, 2)
        [lo, hi] rad, ``center`` (n, 2) m, ``basis`` (n, 2, 2) (rows u, v, m);
        ``segment`` -- ``edges``, ``theta`` (n,) rad, ``start``, ``end``
        (n, 2) m; ``point`` -- ``edges``, ``pose`` (n, 3) (x, y in m, theta in
        rad); other answer kinds add their own (see their blocks).
        """
        groups: dict[str, list[dict[str, np.ndarray]]] = {}
        for b in self._columnar():
            groups.setdefault(b.kind, []).append(b.arrays())
        out = {}
        for kind, parts in groups.items():
            out[kind] = parts[0] if len(parts) == 1 else {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        return out

    def to_json(self) -> dict:
        loci: list[dict] = []
        for b in self.loci.blocks:  # type: ignore[attr-defined]
            loci.extend(b.to_json())
        return self._document(loci)

    def _document(self, loci) -> dict:
        return {
            "format": self.FORMAT,
            "query": self.query.to_json(),
            "loci": loci,
            "stats": dict(self.stats),
        }

    def dumps(self, indent: int | None = None) -> bytes:
        """The :meth:`to_json` document as JSON bytes, written from the columns (no dict per locus).

        ``indent=None``: compact (``","``, ``":"``); an integer: the bytes of
        ``json.dumps(self.to_json(), indent=indent)``.
        """
        parts = [b.json_records() for b in self.loci.blocks]  # type: ignore[attr-defined]
        return dumps(self._document(_core.JsonChain(parts)), indent)

    def __len__(self) -> int:
        return len(self.loci)

    def __iter__(self):
        return iter(self.loci)
