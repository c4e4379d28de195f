"""Localizability studies: where a map is ambiguous, and which rig localizes best.

A study places the robot at every pose of a grid over free space, simulates
each rig's readings there, locates from them and records how much the answer
leaves open.  It runs in this process, or as Dask tasks (``client``): on
local worker processes or on any ``dask.distributed`` cluster, with the same
results (deterministic grid, order and chunks; nothing random).

The grid
--------
Positions are the centres of square cells of side ``step`` (metres) laid
over the map's bounding box and centred on it (``ceil(width / step)`` columns,
as many rows as the height needs), kept where they lie in free space (the
open interior).  Headings are ``theta_k = 2 pi (k + 1/2) / N``, k = 0..N-1
(radians; the half step keeps rays off the axis directions that maps are
often drawn along).  Poses are ordered by position (rows from the bottom,
x fastest), then heading.  Positions nearer to a wall than ``clearance``
(metres; at least ``tolerance.STUDY_CLEARANCE`` times the map's scale, where
rounding blurs free and wall) are left out.  A pose where another beam's
origin (an offset sensor) is not in free space that far from the walls is
skipped for that rig and counted in the summary (``skipped``).

Per pose and rig (one row of the table)
---------------------------------------
``rig`` (its name), ``x``, ``y`` (metres), ``theta`` (radians), ``readings``
(metres, one per beam), ``n_loci`` (loci in the answer), ``length`` (total
length, metres, of the loci's position curves: arcs in closed form,
:func:`rangeloc.loci.arc_lengths`; segments from their end points; isolated poses
0) and ``found``: whether the true pose lies on a returned locus within
:data:`rangeloc.tolerance.TRUE_POSE` (heading in its range and position at
that heading, or the isolated pose itself).  ``found`` must always be true: a
study is also a large self-check of the solver, and every miss is reported in
the summary.

Ambiguity and unique localization
---------------------------------
* Two readings answer with curves.  The *ambiguity* of a pose is ``length``
  (metres): how far the robot could be anywhere along all the poses that
  explain its readings.  It is *uniquely localized* when the answer is one
  locus (``n_loci == 1``): no other place or wall pair explains the
  readings, only a slide along the one curve through the true pose.
* Three or more readings answer with isolated poses.  The ambiguity is
  ``n_loci`` (the number of poses that explain the readings, 1 at best); a
  pose is uniquely localized when the answer is exactly one isolated pose
  (``n_loci == 1`` and ``length == 0``; a continuum of poses, which symmetric
  maps allow, is not).

The summary gives, per rig, the median and 95th percentile of the ambiguity
over all its poses and the fraction uniquely localized; :func:`rank` orders
designs of the same beam count by median ambiguity, then 95th percentile,
then fraction uniquely localized.

Bounded noise
-------------
``noise`` (a :class:`rangeloc.noise.Noise`) is threaded to every query
(:class:`rangeloc.loci.Query` carries it).  With noise the answers are
regions (:class:`rangeloc.regions.Region`), and the metrics become:
``n_loci`` the number of regions (pose clusters, for three or more
readings), ``area`` (m^2) the xy-area of the union of all their cells (the
ambiguity, for any number of beams), ``length`` 0, and ``found`` whether a
cell contains the true pose (it must: the regions are guaranteed to hold
every pose whose readings are within the bounds).  Each pose is queried
with its exact simulated readings, the centre of the bounds: the answer is
the set of poses a robot reading exactly those values could be at, given
that its sensor may be off by the bounds.  A pose is uniquely localized when
the answer is one region.

Chunks and resume
-----------------
Each rig's poses are cut into consecutive chunks of ``chunk`` poses (one
task each, seconds of work: by default sized from a few timed queries).
With ``out``, finished chunks are kept in ``out/chunks/`` (one parquet file
each, written atomically) under ``out/manifest.json``, which records the
study's parameters; a restarted study computes only the missing chunks, and
a different study in the same directory is refused.  The table is assembled
in (rig, chunk) order and written to ``out/poses.parquet``, the summary to
``out/summary.json``.

Dask and pyarrow are imported inside the functions that need them.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
import weakref
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np
import shapely

from . import tolerance as tol
from .errors import InputError
from .loci import Query, Result, arc_lengths
from .noise import Noise, as_noise
from .regions import cells_union
from .rig import Rig
from .solver import beam_rays, locate, simulate
from .workspace import Workspace

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pyarrow as pa

TWO_PI = 2.0 * math.pi

FORMAT = "rangeloc-study/1"
SUMMARY_FORMAT = "rangeloc-study-summary/1"

#: Seconds of work per task that the default chunk size aims at.
TASK_SECONDS = 2.0
#: Bounds of the default chunk size (poses per task).
MIN_CHUNK, MAX_CHUNK = 8, 100_000
#: With a cluster, at least this many chunks per worker (load balance).
CHUNKS_PER_WORKER = 4
#: Queries timed per rig to size the chunks.
CALIBRATION_POSES = 6
#: Largest grid (cells over the bounding box) a study lays out.
MAX_GRID_CELLS = 10**8
#: Not-found poses listed by name in the summary, per rig.
LISTED_MISSES = 20

COLUMNS = ("rig", "x", "y", "theta", "readings", "n_loci", "length", "area", "found")


# ----------------------------------------------------------------------
# the grid
@dataclass(frozen=True, eq=False)
class PoseGrid:
    """Positions on a square grid over free space, and headings.

    Attributes
    ----------
    step : float
        Cell side, metres.
    headings : int
        Headings per position.
    origin : tuple of float
        Centre of cell (0, 0), metres.
    shape : tuple of int
        (columns, rows) of the grid over the bounding box.
    cells : ndarray (m, 2) int
        (column, row) of each position kept (free space), rows from the
        bottom, columns fastest.
    positions : ndarray (m, 2)
        The positions, metres.
    clearance : float
        Positions (and offset beam origins) are at least this far from every
        wall, metres.
    """

    step: float
    headings: int
    origin: tuple[float, float]
    shape: tuple[int, int]
    cells: np.ndarray
    positions: np.ndarray
    clearance: float = 0.0

    @property
    def thetas(self) -> np.ndarray:
        """The headings, radians: 2 pi (k + 1/2) / N."""
        return TWO_PI * (np.arange(self.headings) + 0.5) / self.headings

    @property
    def n_poses(self) -> int:
        return len(self.positions) * self.headings

    def poses(self) -> np.ndarray:
        """Every pose (n, 3): x, y (metres), theta (radians); by position, then heading."""
        n = self.headings
        xy = np.repeat(self.positions, n, axis=0)
        th = np.tile(self.thetas, len(self.positions))
        return np.column_stack([xy, th])

    def to_json(self) -> dict:
        return {
            "step": self.step,
            "headings": self.headings,
            "origin": list(self.origin),
            "shape": list(self.shape),
            "positions": int(len(self.positions)),
            "clearance": self.clearance,
        }


_BOUNDARIES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def clear_of_walls(workspace: Workspace, points: np.ndarray, clearance: float) -> np.ndarray:
    """Which points (n, 2) lie in free space at least ``clearance`` metres from every wall."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    free = workspace.contains(points)
    if clearance > 0 and free.any():
        boundary = _BOUNDARIES.get(workspace)
        if boundary is None:
            boundary = _BOUNDARIES[workspace] = workspace.geometry.boundary
            shapely.prepare(boundary)
        free[free] = ~shapely.dwithin(boundary, shapely.points(points[free]), clearance)
    return free


def pose_grid(workspace: Workspace, step: float, headings: int, clearance: float = 0.0) -> PoseGrid:
    """The study grid over ``workspace`` (see the module docstring).

    Parameters
    ----------
    workspace : Workspace
    step : float
        Cell side, metres, > 0.
    headings : int
        Headings per position, >= 1.
    clearance : float
        Leave out positions nearer than this to a wall, metres (e.g. the
        robot's radius); at least ``tol.STUDY_CLEARANCE`` times the
        workspace scale.

    Raises
    ------
    InputError
        A step that is not a positive finite number, a heading count that is
        not a positive integer, a negative clearance, a grid of more than
        ``MAX_GRID_CELLS`` cells, or no grid position in free space.
    """
    try:
        step = float(step)
    except (TypeError, ValueError):
        raise InputError(f"grid step must be a number of metres, got {step!r}") from None
    if not math.isfinite(step) or step <= 0:
        raise InputError(f"grid step must be a positive number of metres, got {step:g}")
    if isinstance(headings, bool) or not isinstance(headings, (int, np.integer)) or headings < 1:
        raise InputError(f"headings must be a positive whole number, got {headings!r}")
    try:
        clearance = float(clearance)
    except (TypeError, ValueError):
        raise InputError(f"clearance must be a number of metres, got {clearance!r}") from None
    if not math.isfinite(clearance) or clearance < 0:
        raise InputError(f"clearance must be a non-negative number of metres, got {clearance:g}")
    clearance = max(clearance, tol.STUDY_CLEARANCE * max(workspace.scale, 1.0))
    x0, y0, x1, y1 = workspace.bounds
    w, h = x1 - x0, y1 - y0
    nx, ny = max(1, math.ceil(w / step)), max(1, math.ceil(h / step))
    if nx * ny > MAX_GRID_CELLS:
        raise InputError(
            f"grid step {step:g} m over {workspace.source} ({w:.6g} x {h:.6g} m) makes {nx * ny:,} cells, "
            f"more than {MAX_GRID_CELLS:,}: use a larger step"
        )
    ox = x0 + 0.5 * (w - (nx - 1) * step)
    oy = y0 + 0.5 * (h - (ny - 1) * step)
    iy, ix = np.divmod(np.arange(nx * ny, dtype=np.int64), nx)
    xy = np.column_stack([ox + ix * step, oy + iy * step])
    free = clear_of_walls(workspace, xy, clearance)
    if not free.any():
        raise InputError(
            f"no grid position at step {step:g} m lies in free space of {workspace.source} "
            f"{clearance:.3g} m or more from the walls ({nx} x {ny} cell centres tried): use a smaller step"
        )
    cells = np.column_stack([ix[free], iy[free]])
    return PoseGrid(step, int(headings), (float(ox), float(oy)), (int(nx), int(ny)), cells, xy[free], clearance)


# ----------------------------------------------------------------------
# rigs
def named_rigs(rigs: Rig | Mapping[str, Rig] | Sequence[Rig | tuple[str, Rig]]) -> list[tuple[str, Rig]]:
    """The rigs of a study as (name, rig) pairs.

    A single :class:`Rig` is named ``"rig"``; a sequence of rigs ``"rig 1"``,
    ``"rig 2"``...; a mapping or a sequence of (name, rig) pairs keeps its
    names, which must be distinct non-empty strings.
    """
    if isinstance(rigs, Rig):
        items: list[tuple[Any, Any]] = [("rig", rigs)]
    elif isinstance(rigs, Mapping):
        items = list(rigs.items())
    else:
        items = []
        for k, r in enumerate(rigs):
            items.append((f"rig {k + 1}", r) if isinstance(r, Rig) else tuple(r))
    if not items:
        raise InputError("a study needs at least one rig")
    seen: set[str] = set()
    for name, rig in items:
        if not isinstance(name, str) or not name.strip():
            raise InputError(f"rig names must be non-empty strings, got {name!r}")
        if not isinstance(rig, Rig):
            raise InputError(f"rig {name!r} is not a rangeloc.Rig but a {type(rig).__name__}")
        if name in seen:
            raise InputError(f"two rigs are named {name!r}: names must be distinct")
        if len(rig) < 2:  # one reading's answer is an area: nothing a study measures
            raise InputError(f"rig {name!r} has {len(rig)} beam: a study needs two or more")
        seen.add(name)
    return [(str(n), r) for n, r in items]


def check_noise(noise: Noise | None) -> Noise | None:
    """The noise of a study's queries: ``None`` for exact readings (or all-zero bounds).

    Raises
    ------
    InputError
        Negative or non-finite bounds (see :class:`rangeloc.noise.Noise`).
    """
    return as_noise(noise)


def worker_version() -> str:
    """The rangeloc version where this runs (a Dask worker's check that it has the study code)."""
    from . import __version__

    return __version__


# ----------------------------------------------------------------------
# per-pose metrics
class PoseMetrics(NamedTuple):
    """What a study keeps of one answer (see :func:`pose_metrics`)."""

    n_loci: int
    length: float
    area: float
    found: bool


def pose_metrics(result: Result, pose: Sequence[float], scale: float) -> PoseMetrics:
    """``(n_loci, length, area, found)`` of one answer, for its true pose.

    Parameters
    ----------
    result : Result
        The answer: arcs, segments, isolated poses (exact readings) or
        regions (bounded noise).
    pose : (x, y, theta)
        The true pose, metres and radians.
    scale : float
        The workspace scale (metres), for the position tolerance.

    Returns
    -------
    n_loci : int
    length : float
        Total length of the loci's position curves, metres (0 for regions).
    area : float
        xy-area of the union of the regions' cells, m^2 (0 for exact answers).
    found : bool
        The true pose lies on a locus: heading within ``tol.TRUE_POSE`` rad
        of its range and position within ``tol.TRUE_POSE * max(scale, 1)`` m
        (plus the rounding of far-away ellipse parameters) at that heading;
        or it is an isolated pose within the same bounds; or a region's cell
        contains it (within the same bounds).
    """
    x, y, th = (float(v) for v in pose)
    slack = tol.TRUE_POSE
    reach = tol.TRUE_POSE * max(float(scale), 1.0)
    length = area = 0.0
    found = False
    for block in result.loci.blocks:
        if block.kind == "region" and len(block):
            area += float(shapely.area(cells_union(block.polygons())))
            found = found or bool(block.contains((x, y, th), slack=max(slack, reach)).any())
    for kind, cols in result.arrays().items():
        if kind == "region":
            continue
        if kind == "arc":
            lo, hi = cols["theta"][:, 0], cols["theta"][:, 1]
            length += float(arc_lengths(cols["basis"], lo, hi).sum())
            if not found:
                # Heading within [lo - slack, hi + slack], on the circle.
                on = np.mod(th - lo + slack, TWO_PI) <= (hi - lo) + 2.0 * slack
                c, b = cols["center"][on], cols["basis"][on]
                p = c + math.cos(th) * b[:, 0] + math.sin(th) * b[:, 1]
                floor = 64 * np.finfo(float).eps * (np.abs(c).max(axis=1) + np.abs(b).max(axis=2).sum(axis=1))
                found = bool(np.any(np.hypot(p[:, 0] - x, p[:, 1] - y) <= reach + floor))
        elif kind == "segment":
            a, e = cols["start"], cols["end"]
            d = e - a
            length += float(np.hypot(d[:, 0], d[:, 1]).sum())
            if not found:
                on = np.abs(np.remainder(cols["theta"] - th + math.pi, TWO_PI) - math.pi) <= slack
                a, d = a[on], d[on]
                dd = np.einsum("ij,ij->i", d, d)
                s = np.clip(((x - a[:, 0]) * d[:, 0] + (y - a[:, 1]) * d[:, 1]) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
                found = bool(np.any(np.hypot(a[:, 0] + s * d[:, 0] - x, a[:, 1] + s * d[:, 1] - y) <= reach))
        elif kind == "point":
            if not found:
                q = cols["pose"]
                dth = np.abs(np.remainder(q[:, 2] - th + math.pi, TWO_PI) - math.pi)
                found = bool(np.any((np.hypot(q[:, 0] - x, q[:, 1] - y) <= reach) & (dth <= slack)))
        else:
            raise TypeError(f"a study does not know answers of kind {kind!r}")
    return PoseMetrics(len(result.loci), length, area, found)


def study_rows(
    workspace: Workspace, rig: Rig, poses: np.ndarray, clearance: float = 0.0, noise: Noise | None = None
) -> dict[str, np.ndarray]:
    """Simulate, locate and measure ``rig`` at each pose (n, 3): one row per pose kept.

    A pose is kept when every offset beam origin is in free space and at
    least ``clearance`` metres from the walls (the grid sees to beam 1's
    origin).  Returns columns
    ``x``, ``y``, ``theta``, ``readings`` (n, K), ``n_loci``, ``length``,
    ``area``, ``found`` as numpy arrays.  With ``noise`` each pose's exact
    readings are located with those bounds.
    """
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    K = len(rig)
    keep = np.zeros(len(poses), dtype=bool)
    readings = np.zeros((len(poses), K))
    n_loci = np.zeros(len(poses), dtype=np.int64)
    length = np.zeros(len(poses))
    area = np.zeros(len(poses))
    found = np.zeros(len(poses), dtype=bool)
    scale = workspace.scale
    # An offset beam may start outside free space where beam 1 does not.
    offset = bool(np.any(rig.origins != 0.0))
    for i, pose in enumerate(poses):
        if offset:
            origins, _ = beam_rays(rig, pose)
            if not clear_of_walls(workspace, origins, clearance).all():
                continue
        keep[i] = True
        d = simulate(workspace, rig, pose)
        readings[i] = d
        result = locate(workspace, rig, Query(rig, tuple(d.tolist()), noise))
        n_loci[i], length[i], area[i], found[i] = pose_metrics(result, pose, scale)
    return {
        "x": poses[keep, 0],
        "y": poses[keep, 1],
        "theta": poses[keep, 2],
        "readings": readings[keep],
        "n_loci": n_loci[keep],
        "length": length[keep],
        "area": area[keep],
        "found": found[keep],
    }


def _run_chunk(
    workspace: Workspace, rig: Rig, poses: np.ndarray, clearance: float, noise: Noise | None
) -> tuple[dict[str, np.ndarray], float]:
    """One task: the rows of a chunk and the seconds of work they took (on the worker)."""
    t0 = time.perf_counter()
    rows = study_rows(workspace, rig, poses, clearance, noise)
    return rows, time.perf_counter() - t0


def _cluster_task(
    workspace: Workspace, rig: Rig, poses: np.ndarray, clearance: float, noise: Noise | None
) -> tuple[dict[str, np.ndarray], float]:
    """One task on a Dask worker: a chunk with one kernel thread.

    The cluster's processes (and threads) are the parallelism; the solver's
    own kernel threads on top of them would only compete for the same cores.
    """
    from . import solver

    solver.THREADS = 1
    return _run_chunk(workspace, rig, poses, clearance, noise)


# ----------------------------------------------------------------------
# tables
def _schema():
    import pyarrow as pa

    return pa.schema(
        [
            ("rig", pa.string()),
            ("x", pa.float64()),
            ("y", pa.float64()),
            ("theta", pa.float64()),
            ("readings", pa.list_(pa.float64())),
            ("n_loci", pa.int64()),
            ("length", pa.float64()),
            ("area", pa.float64()),
            ("found", pa.bool_()),
        ]
    )


def _chunk_table(name: str, rows: dict[str, np.ndarray]) -> "pa.Table":
    import pyarrow as pa

    n, K = rows["readings"].shape
    offsets = pa.array(np.arange(0, n * K + 1, K, dtype=np.int32))
    readings = pa.ListArray.from_arrays(offsets, pa.array(rows["readings"].reshape(-1)))
    cols = [
        pa.array([name] * n, pa.string()),
        pa.array(rows["x"]),
        pa.array(rows["y"]),
        pa.array(rows["theta"]),
        readings,
        pa.array(rows["n_loci"]),
        pa.array(rows["length"]),
        pa.array(rows["area"]),
        pa.array(rows["found"]),
    ]
    return pa.Table.from_arrays(cols, schema=_schema())


# ----------------------------------------------------------------------
# parameters, manifest and chunk store
def map_fingerprint(workspace: Workspace) -> str:
    """SHA-256 of the map's rings (vertex coordinates and ring structure), hex."""
    h = hashlib.sha256()
    for poly in workspace.rings:
        h.update(b"P")
        for ring in poly:
            arr = np.ascontiguousarray(ring, dtype="<f8")
            h.update(b"R" + len(arr).to_bytes(8, "little") + arr.tobytes())
    return h.hexdigest()


def study_parameters(workspace: Workspace, rigs: list[tuple[str, Rig]], grid: PoseGrid, noise: Noise | None) -> dict:
    """What defines a study's results (JSON): map, rigs, grid, noise, format and version."""
    from . import __version__

    return {
        "format": FORMAT,
        "rangeloc": __version__,
        "map": {"sha256": map_fingerprint(workspace), "edges": int(workspace.n_edges)},
        "rigs": [{"name": n, "beams": r.to_json()["beams"]} for n, r in rigs],
        "grid": grid.to_json(),
        "noise": None if noise is None else noise.to_json(),
    }


def _key(params: dict) -> str:
    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()


class _ChunkStore:
    """Finished chunks: in memory, or one parquet file each under ``out/chunks`` with a manifest."""

    def __init__(self, out: Path | None, params: dict, source: str):
        self.out = out
        self.params = params
        self.key = _key(params)
        self.source = source
        self.chunk: int | None = None
        self.memory: dict[tuple[int, int], "pa.Table"] = {}
        if out is not None:
            self.manifest = out / "manifest.json"
            self.dir = out / "chunks"
            if self.manifest.is_file():
                try:
                    old = json.loads(self.manifest.read_text(encoding="utf-8"))
                except (OSError, ValueError) as exc:
                    raise InputError(f"{self.manifest}: not a readable study manifest ({exc})") from None
                if old.get("key") != self.key:
                    raise InputError(
                        f"{out} holds a different study ({_difference(old.get('params', {}), params)} differ): "
                        "choose another output directory or remove it"
                    )
                self.chunk = int(old["chunk"])
            elif self.dir.is_dir() and any(self.dir.iterdir()):
                raise InputError(f"{self.dir} holds chunks but {out} has no manifest.json: choose another output directory")

    def begin(self, chunk: int) -> None:
        self.chunk = chunk
        if self.out is None:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        doc = {"format": FORMAT, "key": self.key, "source": self.source, "chunk": chunk, "params": self.params}
        _write_atomic(self.manifest, (json.dumps(doc, indent=1) + "\n").encode())

    def path(self, rig: int, chunk: int) -> Path:
        return self.dir / f"rig{rig:03d}-chunk{chunk:06d}.parquet"

    def has(self, rig: int, chunk: int) -> bool:
        return (rig, chunk) in self.memory if self.out is None else self.path(rig, chunk).is_file()

    def put(self, rig: int, chunk: int, table: "pa.Table") -> None:
        if self.out is None:
            self.memory[(rig, chunk)] = table
            return
        import pyarrow.parquet as pq

        path = self.path(rig, chunk)
        tmp = path.with_name(path.name + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, path)

    def get(self, rig: int, chunk: int) -> "pa.Table":
        if self.out is None:
            return self.memory[(rig, chunk)]
        import pyarrow.parquet as pq

        return pq.read_table(self.path(rig, chunk), schema=_schema())


def _difference(old: dict, new: dict) -> str:
    names = [k for k in ("map", "rigs", "grid", "noise", "format", "rangeloc") if old.get(k) != new.get(k)]
    return ", ".join(names) or "parameters"


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


# ----------------------------------------------------------------------
# the study
@dataclass
class Study:
    """The outcome of :func:`study`.

    Attributes
    ----------
    table : pyarrow.Table
        One row per pose and rig (columns :data:`COLUMNS`), rigs in order,
        poses in grid order.
    summary : dict
        Per rig: counts, ambiguity percentiles, fraction uniquely localized,
        poses not found (see :func:`summarize`).
    grid : PoseGrid
    rigs : list of (name, Rig)
    chunk : int
        Poses per chunk (task).
    chunks : int
        Chunks in the study.
    computed, reused : int
        Chunks computed by this call, and found finished in ``out``.
    wall_seconds, work_seconds : float
        Elapsed time of the computation, and the sum of the tasks' own
        seconds of work (on the workers).
    out : Path or None
    """

    table: Any
    summary: dict
    grid: PoseGrid
    rigs: list[tuple[str, Rig]]
    chunk: int
    chunks: int
    computed: int
    reused: int
    wall_seconds: float
    work_seconds: float
    out: Path | None = None
    task_seconds: list[float] = field(default_factory=list, repr=False)

    @property
    def not_found(self) -> int:
        """Poses (over all rigs) whose true pose the answer missed: 0 unless the solver is wrong."""
        return int(self.summary["not_found"])

    def ranking(self) -> list[dict]:
        """The designs ranked (see :func:`rank`)."""
        return rank(self.summary)

    def medians(self, rig: str) -> np.ndarray:
        """Per grid cell, the median ambiguity of ``rig`` over the headings: (rows, columns), NaN where no pose."""
        return position_medians(self.table, self.grid, rig, _rig_by_name(self.rigs, rig), self.noisy)

    @property
    def noisy(self) -> bool:
        """Whether the readings were studied with bounded noise (answers are regions)."""
        return self.summary.get("noise") is not None


def _rig_by_name(rigs: list[tuple[str, Rig]], name: str) -> Rig:
    for n, r in rigs:
        if n == name:
            return r
    raise InputError(f"no rig named {name!r} in the study (rigs: {', '.join(n for n, _ in rigs)})")


def study(
    workspace: Workspace,
    rigs: Rig | Mapping[str, Rig] | Sequence[Rig | tuple[str, Rig]],
    grid: float,
    headings: int,
    noise: Noise | None = None,
    client: Any = None,
    *,
    clearance: float = 0.0,
    out: str | Path | None = None,
    chunk: int | None = None,
    progress: bool | Callable[[int, int], None] = False,
) -> Study:
    """Run a localizability study of ``rigs`` over ``workspace``.

    Parameters
    ----------
    workspace : Workspace
    rigs : Rig, mapping name -> Rig, or sequence of Rig / (name, Rig)
        The designs to compare (see :func:`named_rigs`).
    grid : float
        Grid step, metres (see :func:`pose_grid`).
    headings : int
        Headings per position.
    noise : Noise, optional
        Bounds of the readings' errors, threaded to every query: answers are
        regions, measured by their area (see "Bounded noise" above).
    client : dask.distributed.Client, optional
        Run the chunks as tasks on that client's cluster (the map is sent to
        each worker once); default: in this process.
    clearance : float
        Study only positions (and offset beam origins) at least this far from
        the walls, metres (see :func:`pose_grid`).
    out : path, optional
        Directory of the study's files: finished chunks (resumed from),
        ``poses.parquet`` and ``summary.json``.
    chunk : int, optional
        Poses per task; default: about ``TASK_SECONDS`` of work, from a few
        timed queries (with a cluster, also at least ``CHUNKS_PER_WORKER``
        chunks per worker).  A resumed study keeps the chunking it started
        with.
    progress : bool or callable
        True: a progress bar (tqdm) on stderr; a callable is called as
        ``progress(done, total)`` (chunks) after each chunk.

    Returns
    -------
    Study

    Raises
    ------
    InputError
        A bad step, heading count, rig or chunk size, no free grid position,
        non-zero noise, or an output directory holding a different study.
    """
    noise = check_noise(noise)
    rigs = named_rigs(rigs)
    pgrid = pose_grid(workspace, grid, headings, clearance)
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1):
        raise InputError(f"chunk must be a positive whole number of poses, got {chunk!r}")
    store = _open_store(out, workspace, rigs, pgrid, noise, chunk)
    out_dir = store.out
    poses = pgrid.poses()
    if store.chunk is not None:
        size = store.chunk
    else:
        size = int(chunk) if chunk is not None else _default_chunk(workspace, rigs, poses, pgrid.clearance, noise, client)
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    store.begin(size)
    per_rig = -(-len(poses) // size)
    tasks = [(r, c) for r in range(len(rigs)) for c in range(per_rig)]
    missing = [t for t in tasks if not store.has(*t)]
    total = len(tasks)
    report = _progress(progress if missing else False, total)
    done = total - len(missing)
    report(done)
    task_seconds: list[float] = []
    t0 = time.perf_counter()
    run = _run_here if client is None else partial(_run_on_cluster, client)
    try:
        for (r, c), rows, work in run(workspace, rigs, poses, size, missing, pgrid.clearance, noise):
            store.put(r, c, _chunk_table(rigs[r][0], rows))
            task_seconds.append(work)
            done += 1
            report(done)
    finally:
        report(None)
    wall = time.perf_counter() - t0
    import pyarrow as pa

    table = pa.concat_tables([store.get(r, c) for r, c in tasks]) if tasks else _schema().empty_table()
    summary = summarize(table, rigs, pgrid, workspace, noise)
    if out_dir is not None:
        import pyarrow.parquet as pq

        tmp = out_dir / "poses.parquet.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, out_dir / "poses.parquet")
        _write_atomic(out_dir / "summary.json", (json.dumps(summary, indent=1) + "\n").encode())
    return Study(
        table, summary, pgrid, rigs, size, total, len(missing), total - len(missing), wall, float(sum(task_seconds)), out_dir, task_seconds
    )


def _open_store(out, workspace: Workspace, rigs, pgrid: PoseGrid, noise, chunk) -> _ChunkStore:
    out_dir = None if out is None else Path(out)
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"{out_dir} exists and is not a directory")
    store = _ChunkStore(out_dir, study_parameters(workspace, rigs, pgrid, noise), workspace.source)
    if store.chunk is not None and chunk is not None and int(chunk) != store.chunk:
        raise InputError(f"{out_dir} holds this study in chunks of {store.chunk} poses, not {chunk}: resume it with the same chunk size")
    return store


def check_output(
    out: str | Path,
    workspace: Workspace,
    rigs: Rig | Mapping[str, Rig] | Sequence[Rig | tuple[str, Rig]],
    grid: float,
    headings: int,
    noise: Noise | None = None,
    chunk: int | None = None,
    clearance: float = 0.0,
) -> int:
    """Whether :func:`study` can write (or resume) this study in ``out``: the chunks finished there.

    Raises the :class:`~rangeloc.errors.InputError` that :func:`study` would
    (``out`` not a directory, holding a different study or another chunk
    size), without computing anything: a caller checks before it starts
    workers.
    """
    store = _open_store(out, workspace, named_rigs(rigs), pose_grid(workspace, grid, headings, clearance), check_noise(noise), chunk)
    if store.chunk is None or not store.dir.is_dir():
        return 0
    return sum(1 for p in store.dir.glob("rig*-chunk*.parquet"))


def _default_chunk(workspace: Workspace, rigs: list[tuple[str, Rig]], poses: np.ndarray, clearance: float, noise, client) -> int:
    """Poses per task for about ``TASK_SECONDS`` of work, from a few timed queries here."""
    n = len(poses)
    pick = np.unique(np.linspace(0, n - 1, min(n, CALIBRATION_POSES)).round().astype(np.int64))
    spent = 0.0
    for _, rig in rigs:
        # One untimed query first: a process's first query of a kind loads its kernels.
        study_rows(workspace, rig, poses[pick[:1]], clearance, noise)
        t0 = time.perf_counter()
        study_rows(workspace, rig, poses[pick], clearance, noise)
        spent += time.perf_counter() - t0
    per_pose = max(spent / (len(pick) * len(rigs)), 1e-6)
    size = int(np.clip(math.ceil(TASK_SECONDS / per_pose), MIN_CHUNK, MAX_CHUNK))
    if client is not None:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        size = min(size, max(MIN_CHUNK, math.ceil(n * len(rigs) / (CHUNKS_PER_WORKER * workers))))
    return size


def _run_here(workspace: Workspace, rigs, poses: np.ndarray, size: int, missing, clearance: float, noise):
    """Yield ``((rig, chunk), rows, seconds)`` for the missing chunks, computed in this process, in order."""
    for r, c in missing:
        rows, work = _run_chunk(workspace, rigs[r][1], poses[c * size : (c + 1) * size], clearance, noise)
        yield (r, c), rows, work


def local_cluster(workers: int | None = None):
    """A ``dask.distributed.LocalCluster`` of worker processes on 127.0.0.1 for studies.

    ``workers`` processes (default: one per core) of one thread each, no
    dashboard, its HTTP endpoint on a free port (not 8787, which another
    cluster may hold), quiet logs.  Close it (or use it as a context manager)
    when done.
    """
    import logging

    from dask.distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    return LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}, silence_logs=logging.ERROR,
    )


def _run_on_cluster(client, workspace: Workspace, rigs, poses: np.ndarray, size: int, missing, clearance: float, noise):
    """Yield ``((rig, chunk), rows, seconds)`` as the cluster finishes the missing chunks."""
    from dask.distributed import as_completed

    if not missing:
        return
    # The map once per worker; tasks refer to it, so it never travels with them.
    ws_future = client.scatter(workspace, broadcast=True, hash=False)
    futures = {}
    for r, c in missing:
        f = client.submit(_cluster_task, ws_future, rigs[r][1], poses[c * size : (c + 1) * size], clearance, noise, pure=False)
        futures[f] = (r, c)
    try:
        for f in as_completed(list(futures), loop=client.loop):
            rows, work = f.result()
            yield futures[f], rows, work
            f.release()
    finally:
        client.cancel([f for f in futures if not f.done()])
        client.cancel([ws_future])


def _progress(progress, total: int) -> Callable[[int | None], None]:
    """``report(done)`` after each chunk, ``report(None)`` at the end."""
    if callable(progress):
        return lambda done: None if done is None else progress(done, total)
    if not progress:
        return lambda done: None
    from tqdm import tqdm

    bar = tqdm(total=total, unit="chunk", desc="study", leave=False, dynamic_ncols=True)

    def report(done):
        if done is None:
            bar.close()
        else:
            bar.update(done - bar.n)

    return report


# ----------------------------------------------------------------------
# summary and ranking
def ambiguity_measure(rig: Rig, noisy: bool = False) -> tuple[str, str]:
    """(column, unit) of the ambiguity of a rig's answers: ``("length", "m")`` for
    two beams (curves), ``("n_loci", "poses")`` for three or more (isolated poses),
    ``("area", "m2")`` with bounded noise (regions), whatever the beams."""
    if noisy:
        return ("area", "m2")
    return ("length", "m") if len(rig) == 2 else ("n_loci", "poses")


def uniquely_localized(rig: Rig, n_loci: np.ndarray, length: np.ndarray, noisy: bool = False) -> np.ndarray:
    """Which answers localize uniquely: one locus (two beams), one isolated pose
    (three or more), one region (bounded noise)."""
    one = np.asarray(n_loci) == 1
    return one if (noisy or len(rig) == 2) else one & (np.asarray(length) == 0.0)


def _stats(values: np.ndarray) -> dict:
    if len(values) == 0:
        return {"median": None, "p95": None, "max": None}
    v = np.asarray(values, dtype=float)
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "max": float(v.max())}


def summarize(table: "pa.Table", rigs: list[tuple[str, Rig]], grid: PoseGrid, workspace: Workspace, noise: Noise | None = None) -> dict:
    """The study's summary (JSON): per rig, counts, ambiguity, unique localization, misses.

    Per rig: ``poses`` (rows), ``skipped`` (grid poses where a beam origin is
    not in free space), ``ambiguity`` (``measure``, ``unit``, ``median``,
    ``p95``, ``max``), ``uniquely_localized`` (fraction of rows) and
    ``unique`` (count), ``n_loci`` and ``length`` percentiles,
    ``not_found`` (count) and ``not_found_poses`` (the first few, [x, y,
    theta]).  Top level: the map, grid, noise and the total ``not_found``.
    """
    names = np.asarray(table.column("rig").to_numpy(zero_copy_only=False))
    cols = {k: table.column(k).to_numpy() for k in ("x", "y", "theta", "n_loci", "length", "area", "found")}
    noisy = noise is not None
    per_rig = []
    misses = 0
    for name, rig in rigs:
        sel = names == name
        n_loci, length, found = cols["n_loci"][sel], cols["length"][sel], cols["found"][sel]
        measure, unit = ambiguity_measure(rig, noisy)
        amb = cols[measure][sel]
        unique = uniquely_localized(rig, n_loci, length, noisy)
        lost = np.flatnonzero(~found)
        misses += len(lost)
        pose_cols = np.column_stack([cols["x"][sel], cols["y"][sel], cols["theta"][sel]])
        per_rig.append(
            {
                "name": name,
                "beams": rig.to_json()["beams"],
                "poses": int(sel.sum()),
                "skipped": int(grid.n_poses - sel.sum()),
                "ambiguity": {"measure": measure, "unit": unit, **_stats(amb)},
                "uniquely_localized": float(unique.mean()) if len(unique) else None,
                "unique": int(unique.sum()),
                "n_loci": _stats(n_loci),
                "length": _stats(length),
                "area": _stats(cols["area"][sel]),
                "not_found": int(len(lost)),
                "not_found_poses": pose_cols[lost[:LISTED_MISSES]].tolist(),
            }
        )
    return {
        "format": SUMMARY_FORMAT,
        "map": {"source": workspace.source, "edges": int(workspace.n_edges), "sha256": map_fingerprint(workspace)},
        "grid": {**grid.to_json(), "poses": grid.n_poses},
        "noise": None if noise is None else noise.to_json(),
        "rigs": per_rig,
        "not_found": int(misses),
    }


def rank(summary: dict) -> list[dict]:
    """The designs of a summary, best first, within each beam count.

    Ambiguity is measured in metres for two beams and in poses for three or
    more, so designs are ranked among those with the same number of beams:
    by median ambiguity, then 95th percentile, then fraction uniquely
    localized (higher first), then name.  Rows: ``rank``, ``rig``,
    ``beams``, ``measure``, ``unit``, ``median``, ``p95``,
    ``uniquely_localized``, ``loci_median`` (median number of loci),
    ``poses``, ``not_found``.
    """
    rows = []
    for r in summary["rigs"]:
        a = r["ambiguity"]
        rows.append(
            {
                "rig": r["name"],
                "beams": len(r["beams"]),
                "measure": a["measure"],
                "unit": a["unit"],
                "median": a["median"],
                "p95": a["p95"],
                "uniquely_localized": r["uniquely_localized"],
                "loci_median": r["n_loci"]["median"],
                "poses": r["poses"],
                "not_found": r["not_found"],
            }
        )

    def key(row):
        inf = math.inf
        return (
            row["beams"] > 2,
            row["beams"],
            inf if row["median"] is None else row["median"],
            inf if row["p95"] is None else row["p95"],
            -(row["uniquely_localized"] or 0.0),
            row["rig"],
        )

    rows.sort(key=key)
    last, n = None, 0
    for row in rows:
        n = n + 1 if row["beams"] == last else 1
        last = row["beams"]
        row["rank"] = n
    return [{"rank": row.pop("rank"), **row} for row in rows]


def percent(fraction: float | None) -> str:
    """A fraction as a percentage for tables: ``-`` for none, three significant digits."""
    return "-" if fraction is None else f"{100 * fraction:.3g} %"


#: The ambiguity measures in words (tables and figures).
MEASURE_LABELS = {"length": "total locus length (m)", "n_loci": "poses found (count)", "area": "area of the regions (m2)"}

RANKING_HEADER = ["rank", "rig", "beams", "ambiguity", "median", "p95", "uniquely localized", "loci (median)", "poses", "not found"]


def ranking_cells(rows: list[dict]) -> list[list[str]]:
    """The ranking as text cells (header :data:`RANKING_HEADER`)."""

    def num(v):
        return "-" if v is None else f"{v:.4g}"

    out = []
    for r in rows:
        measure = MEASURE_LABELS[r["measure"]]
        unique = percent(r["uniquely_localized"])
        out.append(
            [str(r["rank"]), r["rig"], str(r["beams"]), measure, num(r["median"]), num(r["p95"]), unique, num(r["loci_median"]),
             str(r["poses"]), str(r["not_found"])]
        )
    return out


def ranking_markdown(rows: list[dict]) -> str:
    """The ranking as a Markdown table."""
    lines = ["| " + " | ".join(RANKING_HEADER) + " |", "|" + " --- |" * len(RANKING_HEADER)]
    for cells in ranking_cells(rows):
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


def write_ranking(rows: list[dict], out: str | Path) -> tuple[Path, Path]:
    """Write ``ranking.csv`` (the rows' values) and ``ranking.md`` (the table) into ``out``."""
    import csv
    import io

    out = Path(out)
    buf = io.StringIO()
    fields = list(rows[0]) if rows else ["rank", "rig", "beams", "measure", "unit", "median", "p95", "uniquely_localized", "loci_median", "poses", "not_found"]
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if v is None else v) for k, v in r.items()})
    csv_path, md_path = out / "ranking.csv", out / "ranking.md"
    _write_atomic(csv_path, buf.getvalue().encode())
    _write_atomic(md_path, ranking_markdown(rows).encode())
    return csv_path, md_path


def position_medians(table: "pa.Table", grid: PoseGrid, name: str, rig: Rig, noisy: bool = False) -> np.ndarray:
    """Per grid cell, the median ambiguity of rig ``name`` over its headings.

    Returns an array (rows, columns) of the grid's shape, row 0 at the
    bottom, NaN at cells with no pose of that rig.
    """
    names = np.asarray(table.column("rig").to_numpy(zero_copy_only=False))
    sel = names == name
    measure, _ = ambiguity_measure(rig, noisy)
    x = table.column("x").to_numpy()[sel]
    y = table.column("y").to_numpy()[sel]
    amb = table.column(measure).to_numpy()[sel].astype(float)
    nx, ny = grid.shape
    ix = np.rint((x - grid.origin[0]) / grid.step).astype(np.int64)
    iy = np.rint((y - grid.origin[1]) / grid.step).astype(np.int64)
    cell = iy * nx + ix
    out = np.full(nx * ny, np.nan)
    if len(cell):
        order = np.argsort(cell, kind="stable")
        cell, amb = cell[order], amb[order]
        starts = np.flatnonzero(np.r_[True, cell[1:] != cell[:-1]])
        for s, e in zip(starts, np.r_[starts[1:], len(cell)]):
            out[cell[s]] = np.median(amb[s:e])
    return out.reshape(ny, nx)
