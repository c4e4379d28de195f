"""One laser scan, global pose: a lost robot localized from a single 2-D scan.

A scan (:class:`LaserScan`, the ROS ``sensor_msgs/LaserScan`` convention) is
hundreds of beams from one origin.  :func:`localize_scan` finds the poses of
the scan frame (its origin and the direction of angle 0) that explain it:

1. *Beams worth solving with.*  A beam whose neighbours' end points lie on a
   line (within the noise bound) and that meets that line at least
   ``SCAN_MIN_INCIDENCE`` away from grazing has most likely hit the middle of
   a flat wall: the exact three-beam solve of such beams is well conditioned
   and a corner is not mistaken for a wall under noise.  Fewer than
   ``SCAN_MIN_GOOD`` such beams: every returning beam is used.
2. *Triples.*  The chosen beams, sorted by angle, are split by count into
   thirds; a triple takes one beam uniformly at random from each (spread in
   angle, so that the heading and both position coordinates are pinned).
3. *Candidates.*  Each triple is solved exactly with the K = 3 solver
   (:func:`rangeloc.locate` with :meth:`rangeloc.Rig.from_beams`).  With noise
   the exact solve of the noisy readings still yields a pose near the truth
   (the solution moves continuously with the readings where the beams hit
   walls away from their ends, which step 1 favours); the gate of step 4
   accepts it.
4. *Verification.*  Every candidate's predicted ranges (compiled ray casting,
   :func:`rangeloc.hazmat.raycast.ray_first_hits`) are compared with the
   scan: a beam is an *inlier* when they differ by at most the noise bound
   (``abs + rel * range``; without noise, the exact gate
   ``SCAN_EXACT_GATE`` relative).  Candidates are pre-scored on
   ``SCAN_PRESCORE_BEAMS`` beams, then fully.  Beams with no return are
   neither inliers nor outliers.
5. *Refinement, merging, ranking.*  Gauss--Newton on the inliers (residual
   predicted minus measured range, hits re-cast at every step), duplicates
   merged (same pose within ``SCAN_MERGE`` bounds), ranked by most inliers,
   then smallest rms.
6. *Region.*  With noise bounds, each hypothesis gets a guaranteed region
   from three spread inlier beams (:func:`rangeloc.locate` with ``noise``,
   restricted to a :class:`rangeloc.solver.PoseWindow` around the hypothesis):
   every pose of the window whose true ranges of those beams lie within the
   bounds lies in some cell of the region.

**How many triples.**  Let a fraction at most eps of the chosen beams be
outliers (clutter, people, glass), arranged in any way.  A triple has one
beam drawn uniformly from each third; by the union bound it holds an outlier
with probability at most eps_1 + eps_2 + eps_3 = 3 eps (eps_s the fraction in
third s, whose mean is eps), whatever the arrangement.  So a triple is clean
with probability p >= 1 - 3 eps, and an exact solve of a clean triple yields a
candidate near the truth with a probability q (conditioning; ``SCAN_SOLVE_SUCCESS``:
1 without noise, measured with noise by ``bench/bench_scan.py``).  n independent
triples all fail with probability at most (1 - p q)^n, so
n = ceil(ln(delta) / ln(1 - p q)) triples reach confidence 1 - delta
(``SCAN_CONFIDENCE``).  At eps = 0.1: p >= 0.7; exact n = 6, noisy
(q = 0.5) n = 17, for delta = 1e-3.  Random outliers (independent per beam)
are kinder: p = (1 - eps)^3 = 0.73.  eps >= 1/3 leaves no bound by thirds:
triples are then drawn uniformly from all chosen beams, p ~ (1 - eps)^3.
Triples whose three walls are parallel (normals estimated from the
neighbouring end points) are redrawn: their solution is a continuum, not a
candidate; this conditioning leaves the bound for the clean triples' share
only approximately (walls of all directions in every third).
The search stops early once a hypothesis explains at least
``SCAN_EARLY_STOP * (1 - eps)`` of the returning beams (after at least
``SCAN_MIN_TRIPLES`` triples).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from . import tolerance as tol
from .errors import InputError
from .hazmat.grid import edge_grid
from .hazmat.raycast import ray_first_hits
from .loci import PointBlock
from .noise import Noise, as_noise
from .rig import Rig
from .solver import PoseWindow, locate
from .workspace import Workspace

TWO_PI = 2.0 * math.pi

#: Confidence 1 - delta that some triple is clean and well solved (sets the number of triples).
SCAN_CONFIDENCE = 0.999
#: Probability that an exact solve of a clean triple of noisy readings yields a candidate the
#: refinement converges from (measured on the office maps by bench/bench_scan.py; 1 when exact).
SCAN_SOLVE_SUCCESS = 0.5
#: Triples per scan, at least and at most.
SCAN_MIN_TRIPLES = 2
SCAN_MAX_TRIPLES = 64
#: Stop drawing triples once a hypothesis explains this fraction of (1 - outliers) of the returns.
SCAN_EARLY_STOP = 0.95
#: Without noise bounds: a beam is an inlier within this relative gate (the exact solver
#: reproduces readings to 1e-7 relative).
SCAN_EXACT_GATE = 1e-6
#: The least incidence (sine of the angle between beam and wall) of a beam used in a triple.
SCAN_MIN_INCIDENCE = 0.3
#: Fewer flat, non-grazing beams than this: every returning beam may be used in triples.
SCAN_MIN_GOOD = 12
#: A triple's walls must not all be parallel: some pair of normals at least this sine apart
#: (redrawn at most SCAN_REDRAWS times).
SCAN_MIN_CROSS = 0.25
SCAN_REDRAWS = 20
#: Beams that pre-score every candidate before the full verification.
SCAN_PRESCORE_BEAMS = 32
#: Gauss-Newton steps per round of the refinement, and rounds (inlier set re-taken).
SCAN_REFINE_STEPS = 10
SCAN_REFINE_ROUNDS = 4
#: Candidates closer than this many noise bounds (and this many bounds over the median range
#: in heading) are one hypothesis.
SCAN_MERGE = 5.0
#: The region's window around a hypothesis: radius in metres plus this many noise bounds;
#: half angle in radians plus as many bounds over the median range.
SCAN_WINDOW_RADIUS = 0.2
SCAN_WINDOW_ANGLE = 0.05
SCAN_WINDOW_BOUNDS = 20.0


# ----------------------------------------------------------------------
# the scan
@dataclass(frozen=True)
class LaserScan:
    """One scan of a 2-D laser scanner, in the ROS ``sensor_msgs/LaserScan`` convention.

    Beam k points at ``angle_min + k * angle_increment`` radians (counter-
    clockwise from the scan frame's x axis) and reads ``ranges[k]`` metres.
    A range that is inf, nan or outside [``range_min``, ``range_max``] is no
    return.

    Parameters
    ----------
    angle_min, angle_max, angle_increment : float
        Radians; ``angle_max`` is the last beam's angle (within one increment:
        drivers round differently).
    range_min, range_max : float
        Metres, 0 <= range_min < range_max.
    ranges : sequence of float
        Metres, one per beam.
    intensities : sequence of float, optional
        Empty, or one per beam.
    source : str
        Where the scan came from (named in error messages).

    Raises
    ------
    InputError
        Non-finite or inconsistent angle fields, bad range limits, intensities
        of the wrong length, or fewer than three returns.
    """

    angle_min: float
    angle_max: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray
    intensities: np.ndarray = field(default_factory=lambda: np.zeros(0))
    source: str = "scan"

    def __post_init__(self) -> None:
        src = self.source
        for name in ("angle_min", "angle_max", "angle_increment", "range_min", "range_max"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise InputError(f"{src}: {name} must be a number, got {value!r}") from None
            if math.isnan(value) or (math.isinf(value) and name != "range_max"):
                raise InputError(f"{src}: {name} must be finite, got {value!r}")
            object.__setattr__(self, name, value)
        try:
            ranges = np.array(self.ranges, dtype=float).reshape(-1)
            intensities = np.array(self.intensities if self.intensities is not None else [], dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise InputError(f"{src}: ranges and intensities must be lists of numbers") from None
        ranges.setflags(write=False)
        intensities.setflags(write=False)
        object.__setattr__(self, "ranges", ranges)
        object.__setattr__(self, "intensities", intensities)
        n = len(ranges)
        if n == 0:
            raise InputError(f"{src}: the scan has no ranges")
        inc = self.angle_increment
        if inc == 0.0 and n > 1:
            raise InputError(f"{src}: inconsistent angle fields: angle_increment is 0 with {n} ranges")
        last = self.angle_min + (n - 1) * inc
        if abs(last - self.angle_max) > abs(inc) * (1.0 + 1e-6) + 1e-9:
            raise InputError(
                f"{src}: inconsistent angle fields: {n} ranges from angle_min {self.angle_min:.6g} by "
                f"angle_increment {inc:.6g} end at {last:.6g} rad, not at angle_max {self.angle_max:.6g}"
            )
        if abs((n - 1) * inc) > TWO_PI * (1.0 + 1e-6) + abs(inc):
            raise InputError(f"{src}: inconsistent angle fields: {n} beams of {inc:.6g} rad span more than a turn")
        if not (self.range_min >= 0.0):
            raise InputError(f"{src}: range_min must be >= 0, got {self.range_min!r}")
        if not (self.range_max > self.range_min):
            raise InputError(f"{src}: range_max ({self.range_max!r}) must exceed range_min ({self.range_min!r})")
        if len(intensities) not in (0, n):
            raise InputError(f"{src}: {len(intensities)} intensities for {n} ranges (give none or one per range)")
        returns = int(self.valid.sum())
        if returns == 0:
            raise InputError(f"{src}: the scan has no finite ranges within [range_min, range_max]")
        if returns < 3:
            raise InputError(f"{src}: the scan has {returns} returns; localizing needs at least 3")

    @property
    def angles(self) -> np.ndarray:
        """Beam angles in the scan frame, (n,) radians."""
        return self.angle_min + np.arange(len(self.ranges)) * self.angle_increment

    @property
    def valid(self) -> np.ndarray:
        """Which beams returned: finite and within [range_min, range_max], (n,) bool."""
        r = self.ranges
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r >= self.range_min) & (r <= self.range_max)

    def __len__(self) -> int:
        return len(self.ranges)

    def to_dict(self) -> dict:
        """The message's fields (non-finite ranges as floats: ``inf``, ``nan``)."""
        return {
            "angle_min": self.angle_min, "angle_max": self.angle_max, "angle_increment": self.angle_increment,
            "range_min": self.range_min, "range_max": self.range_max,
            "ranges": self.ranges.tolist(), "intensities": self.intensities.tolist(),
        }


# ----------------------------------------------------------------------
# the answer
@dataclass
class ScanHypothesis:
    """One pose of the scan frame that explains the scan.

    Attributes
    ----------
    pose : ndarray
        (x, y, theta): metres, radians; the scan frame's origin and the world
        direction of its angle 0.  Least squares over the inliers.
    inliers : int
        Returning beams whose predicted range is within the gate.
    beams : int
        Returning beams.
    rms : float
        Root mean square of predicted minus measured range over the inliers, metres.
    region : Region or None
        With noise bounds: the guaranteed region (see :func:`localize_scan`),
        in the frame of ``region_beams[0]`` (its headings are the scan frame's
        plus that beam's angle); None without noise.
    region_beams : tuple of int
        The scan beams (indices) the region was computed from.
    """

    pose: np.ndarray
    inliers: int
    beams: int
    rms: float
    region: Any = None
    region_beams: tuple[int, ...] = ()
    region_offset: float = 0.0
    inlier_mask: np.ndarray | None = field(default=None, repr=False)

    def region_contains(self, pose: Sequence[float], slack: float = 0.0) -> bool:
        """Whether the scan-frame pose (x, y, theta) lies in the region (False without one)."""
        if self.region is None:
            return False
        x, y, th = (float(v) for v in pose)
        return bool(self.region.contains((x, y, th + self.region_offset), slack))

    def to_json(self) -> dict:
        out = {"pose": [float(v) for v in self.pose], "inliers": int(self.inliers), "beams": int(self.beams),
               "rms": float(self.rms), "region": None}
        if self.region is not None:
            out["region"] = _shift_region_json(self.region.to_json(), -self.region_offset)
            out["region"]["beams"] = [int(k) for k in self.region_beams]
        return out


@dataclass
class ScanResult:
    """The hypotheses of :func:`localize_scan`, best first, and its counters.

    ``ambiguous`` is the number of hypotheses as well supported as the first
    (inliers within ``max(1, 2 %)`` of its count): more than one means the
    map does not tell them apart from this scan.
    """

    hypotheses: list[ScanHypothesis]
    stats: dict
    ambiguous: int = 0

    def arrays(self) -> dict[str, np.ndarray]:
        """Columns: ``pose`` (n, 3), ``inliers``, ``beams``, ``rms`` (n,)."""
        h = self.hypotheses
        return {
            "pose": np.array([x.pose for x in h], dtype=float).reshape(-1, 3),
            "inliers": np.array([x.inliers for x in h], dtype=np.int64),
            "beams": np.array([x.beams for x in h], dtype=np.int64),
            "rms": np.array([x.rms for x in h], dtype=float),
        }

    def to_json(self) -> dict:
        """The ``rangeloc-poses/1`` document."""
        return {"format": "rangeloc-poses/1", "hypotheses": [h.to_json() for h in self.hypotheses],
                "ambiguous": int(self.ambiguous), "stats": _plain(self.stats)}


def _plain(value):
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _shift_region_json(doc: dict, delta: float) -> dict:
    """A region's JSON with every heading turned by ``delta`` (rig frame to scan frame)."""

    def turn(lo_hi):
        lo, hi = float(lo_hi[0]) + delta, float(lo_hi[1]) + delta
        shift = math.floor(lo / TWO_PI) * TWO_PI
        return [lo - shift, hi - shift]

    doc = dict(doc)
    doc["theta"] = turn(doc["theta"])
    doc["cells"] = [dict(c, theta=turn(c["theta"])) for c in doc.get("cells", [])]
    if doc.get("pose") is not None:
        p = list(doc["pose"])
        p[2] = math.fmod(float(p[2]) + delta + 4 * TWO_PI, TWO_PI)
        doc["pose"] = p
    if doc.get("bbox") is not None:
        (x0, y0, t0), (x1, y1, t1) = doc["bbox"]
        doc["bbox"] = [[x0, y0, t0 + delta], [x1, y1, t1 + delta]]
    if isinstance(doc.get("witness"), dict) and "theta" in doc["witness"]:
        w = dict(doc["witness"])
        w["theta"] = math.fmod(float(w["theta"]) + delta + 4 * TWO_PI, TWO_PI)
        doc["witness"] = w
    return doc


# ----------------------------------------------------------------------
# simulation
def simulate_scan(
    workspace: Workspace,
    pose: Sequence[float],
    n_beams: int = 360,
    sigma: float = 0.0,
    outliers: float = 0.0,
    missing: float = 0.0,
    rng: np.random.Generator | int | None = None,
    *,
    fov: float = TWO_PI,
    range_min: float = 0.05,
    range_max: float = 30.0,
) -> LaserScan:
    """The scan a scanner at ``pose`` = (x, y, theta) would read (metres, radians).

    Parameters
    ----------
    n_beams : int
        Beams, evenly spread over ``fov`` radians centred on angle 0 (a full
        turn: ``angle_min = -pi``, no beam repeated).
    sigma : float
        Range noise: Gaussian of this standard deviation (metres), truncated
        at 3 sigma, so that ``Noise(abs=3 * sigma)`` bounds it.
    outliers : float
        Fraction of the returning beams replaced by clutter: a range uniform
        between ``range_min`` and the true range (something in front of the wall).
    missing : float
        Fraction of the beams set to no return (inf).
    rng : Generator or seed
    range_min, range_max : float
        Metres; true ranges beyond ``range_max`` read inf.
    """
    from .solver import _cast_rays

    rng = np.random.default_rng(rng)
    if n_beams < 3:
        raise InputError(f"a scan needs at least 3 beams, got {n_beams}")
    x, y, th = (float(v) for v in pose)
    if fov >= TWO_PI - 1e-12:
        inc = TWO_PI / n_beams
        amin = -math.pi
    else:
        inc = fov / (n_beams - 1)
        amin = -0.5 * fov
    angles = amin + inc * np.arange(n_beams)
    dirs = np.column_stack([np.cos(th + angles), np.sin(th + angles)])
    origins = np.tile([x, y], (n_beams, 1))
    reach = np.full(n_beams, range_max * 2.0 + workspace.scale)
    true, _ = _cast_rays(workspace, origins, dirs, reach)
    r = true.copy()
    if sigma > 0:
        r += np.clip(rng.normal(0.0, sigma, n_beams), -3 * sigma, 3 * sigma)
    r[(true > range_max) | ~np.isfinite(true)] = np.inf
    if outliers > 0:
        ok = np.flatnonzero(np.isfinite(r))
        pick = rng.choice(ok, size=int(round(outliers * len(ok))), replace=False)
        r[pick] = rng.uniform(range_min, np.maximum(true[pick], range_min * 1.01))
    if missing > 0:
        pick = rng.choice(n_beams, size=int(round(missing * n_beams)), replace=False)
        r[pick] = np.inf
    return LaserScan(amin, amin + (n_beams - 1) * inc, inc, range_min, range_max, r, source="simulated scan")


# ----------------------------------------------------------------------
# localization
def _good_beams(scan: LaserScan, bound: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Returning beams whose two neighbours on each side end on a line through
    its end point (a flat wall, not a corner) met at incidence at least
    ``SCAN_MIN_INCIDENCE``: indices into the scan, and the (n, 2) unit normals
    of those lines in the scan frame (nan for the other beams)."""
    r, a, ok = scan.ranges, scan.angles, scan.valid
    n = len(r)
    pts = np.column_stack([np.where(ok, r, 0) * np.cos(a), np.where(ok, r, 0) * np.sin(a)])
    good = np.zeros(n, dtype=bool)
    periodic = abs(n * scan.angle_increment) >= TWO_PI * (1 - 1e-9)
    idx = np.arange(n)
    nb = [idx + s for s in (-2, -1, 1, 2)]
    if periodic:
        nb = [q % n for q in nb]
    inside = np.ones(n, dtype=bool)
    for q in nb:
        inside &= (q >= 0) & (q < n)
    nb = [np.clip(q, 0, n - 1) for q in nb]
    both = ok & inside
    for q in nb:
        both &= ok[q]
    k = np.flatnonzero(both)
    normals = np.full((n, 2), np.nan)
    if len(k) == 0:
        return k, normals
    P = np.stack([pts[q[k]] for q in nb] + [pts[k]], axis=1)  # (m, 5, 2)
    c = P.mean(axis=1, keepdims=True)
    Q = P - c
    cov = np.einsum("mki,mkj->mij", Q, Q)
    w, v = np.linalg.eigh(cov)
    normal = v[:, :, 0]  # direction of least spread: the line's normal
    resid = np.abs(np.einsum("mki,mi->mk", Q, normal)).max(axis=1)
    u = np.column_stack([np.cos(a[k]), np.sin(a[k])])
    incidence = np.abs(np.einsum("mi,mi->m", u, normal))
    flat = resid <= 2.0 * bound[k] + 1e-9 * (1.0 + r[k])
    sel = flat & (incidence >= SCAN_MIN_INCIDENCE)
    good[k[sel]] = True
    normals[k[sel]] = normal[sel]
    return np.flatnonzero(good), normals


def _triple_count(eps: float, q: float, confidence: float) -> int:
    p = (1.0 - 3.0 * eps) if eps < 1.0 / 3.0 else (1.0 - eps) ** 3
    pq = max(p * q, 1e-6)
    if pq >= 1.0:
        return SCAN_MIN_TRIPLES
    n = math.ceil(math.log(1.0 - confidence) / math.log1p(-pq))
    return int(min(max(n, SCAN_MIN_TRIPLES), SCAN_MAX_TRIPLES))


def _draw_triple(chosen: np.ndarray, eps: float, rng: np.random.Generator, normals: np.ndarray) -> np.ndarray:
    """One beam from each third of ``chosen`` (or three at random, eps >= 1/3), redrawn
    (up to ``SCAN_REDRAWS`` times) while the three walls' normals are parallel: beams
    that all hit parallel walls leave the position along them free (a continuum)."""
    m = len(chosen)
    for _ in range(SCAN_REDRAWS):
        if eps < 1.0 / 3.0:
            cuts = [0, m // 3, (2 * m) // 3, m]
            trip = np.array([chosen[rng.integers(cuts[s], cuts[s + 1])] for s in range(3)])
        else:
            trip = np.sort(rng.choice(chosen, size=3, replace=False))
        nv = normals[trip]
        if np.isnan(nv).any():
            return trip
        cross = np.abs([nv[0, 0] * nv[1, 1] - nv[0, 1] * nv[1, 0], nv[0, 0] * nv[2, 1] - nv[0, 1] * nv[2, 0],
                        nv[1, 0] * nv[2, 1] - nv[1, 1] * nv[2, 0]])
        if cross.max() >= SCAN_MIN_CROSS:
            return trip
    return trip


class _Scorer:
    """Predicted ranges of the scan's returning beams at candidate poses."""

    def __init__(self, ws: Workspace, scan: LaserScan, gate: np.ndarray):
        self.ws = ws
        self.grid = edge_grid(ws)
        self.beam = np.flatnonzero(scan.valid)
        self.angle = scan.angles[self.beam]
        self.range = scan.ranges[self.beam]
        self.gate = gate[self.beam]
        self.pad = tol.BOX_MARGIN * max(ws.scale, 1.0)

    def cast(self, poses: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, len(rows)) predicted ranges (inf beyond the gate's reach) and edges hit."""
        n, m = len(poses), len(rows)
        phi = poses[:, 2:3] + self.angle[rows][None, :]
        d = np.ascontiguousarray(np.stack([np.cos(phi), np.sin(phi)], axis=-1).reshape(-1, 2))
        o = np.ascontiguousarray(np.repeat(poses[:, :2], m, axis=0))
        reach = np.ascontiguousarray(np.tile(self.range[rows] + self.gate[rows] * 2.0, n) + self.pad)
        from .solver import _in_chunks

        def run(lo, hi):
            return ray_first_hits(o[lo:hi], d[lo:hi], reach[lo:hi], self.pad, tol.RAY_PARAM, self.ws.a, self.ws.b, self.grid)

        parts = _in_chunks(len(o), run)
        t = np.concatenate([p[0] for _, p in parts]) if parts else np.zeros(0)
        e = np.concatenate([p[1] for _, p in parts]) if parts else np.zeros(0, np.int64)
        return t.reshape(n, m), e.reshape(n, m)

    def inliers(self, poses: np.ndarray, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(n, m) inlier mask, residuals (predicted - measured) and edges."""
        rows = np.arange(len(self.beam)) if rows is None else rows
        t, e = self.cast(poses, rows)
        res = t - self.range[rows][None, :]
        with np.errstate(invalid="ignore"):
            ok = np.abs(res) <= self.gate[rows][None, :]
        return ok, res, e

    def refine(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Gauss-Newton on the inliers: (pose, inlier mask, rms).

        Rounds of Gauss-Newton over a fixed inlier set (steps halved until the
        set's sum of squares falls; hits re-cast at every trial), the set then
        re-taken at the new pose, until it no longer changes (at most
        ``SCAN_REFINE_ROUNDS`` rounds; the last round's set is kept, so the
        pose is the least-squares pose of the inliers reported, of which a
        beam at the edge of the gate may lie just outside it).
        """
        best = pose.copy()
        ok, res, e = (v[0] for v in self.inliers(best[None]))
        for last in range(SCAN_REFINE_ROUNDS):
            if ok.sum() < 3:
                break
            best = self._gauss_newton(best, ok)
            ok2, res, e = (v[0] for v in self.inliers(best[None]))
            if np.array_equal(ok2, ok):
                break
            if last == SCAN_REFINE_ROUNDS - 1 and ok2.sum() >= 3:
                # Still changing (beams at the gate's edge): a last round on the new set, which is kept,
                # so that the pose is the least-squares pose of the inliers reported.
                best = self._gauss_newton(best, ok2)
                res = self.inliers(best[None])[1][0]
            ok = ok2
        with np.errstate(invalid="ignore"):
            cost = float(np.sum(res[ok] ** 2)) if ok.any() else math.inf
        rms = math.sqrt(cost / ok.sum()) if ok.any() else math.inf
        best[2] = math.fmod(best[2] + 4 * TWO_PI, TWO_PI)
        return best, ok, rms

    def _gauss_newton(self, pose: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """Least squares of predicted minus measured range over the beams ``ok`` (a fixed set)."""
        ws = self.ws
        k = np.flatnonzero(ok)

        def residuals(p):
            t, e = self.cast(p[None], k)
            return t[0] - self.range[k], e[0]

        best = pose.copy()
        res, e = residuals(best)
        cost = float(np.sum(res**2))
        for _ in range(SCAN_REFINE_STEPS):
            if not np.all(np.isfinite(res)):
                break
            phi = best[2] + self.angle[k]
            u = np.column_stack([np.cos(phi), np.sin(phi)])
            up = np.column_stack([-np.sin(phi), np.cos(phi)])
            nrm = ws.normals[e]
            nu = np.einsum("ij,ij->i", nrm, u)
            t = self.range[k] + res
            # t = n.(a - p) / n.u: dt/dp = -n / n.u, dt/dtheta = -t n.u_perp / n.u.
            J = np.column_stack([-nrm[:, 0] / nu, -nrm[:, 1] / nu, -t * np.einsum("ij,ij->i", nrm, up) / nu])
            step, *_ = np.linalg.lstsq(J, -res, rcond=None)
            moved = False
            for scale in (1.0, 0.5, 0.25, 0.125):
                trial = best + scale * step
                r2, e2 = residuals(trial)
                c2 = float(np.sum(r2**2))
                if np.isfinite(c2) and c2 <= cost:
                    moved = c2 < cost
                    best, res, e, cost = trial, r2, e2, c2
                    break
            if not moved or np.abs(step[:2]).max() <= 1e-15 * max(ws.scale, 1.0):
                break
        return best


def localize_scan(
    workspace: Workspace,
    scan: LaserScan,
    noise: Noise | None = None,
    outliers: float = 0.1,
    top: int = 5,
    *,
    rng: np.random.Generator | int | None = 0,
    confidence: float = SCAN_CONFIDENCE,
    regions: bool = True,
) -> ScanResult:
    """Poses of the scan frame in ``workspace`` that explain ``scan`` (see the module docstring).

    Parameters
    ----------
    workspace : Workspace
    scan : LaserScan
    noise : Noise, optional
        Range error bounds (``abs`` metres + ``rel`` of the range); ``angle``
        is passed to the regions' queries.  Without noise the ranges are
        taken as exact (inlier gate ``SCAN_EXACT_GATE`` relative) and
        hypotheses have no region.
    outliers : float
        The fraction of returning beams that may be outliers, 0 <= outliers < 0.9.
    top : int
        Hypotheses returned, at most (>= 1).
    rng : Generator or seed
        Draws the triples (default seed 0: reproducible answers).
    confidence : float
        Sets the number of triples (module docstring), 0 < confidence < 1.
    regions : bool
        Compute each hypothesis' region (with noise).

    Returns
    -------
    ScanResult
        Hypotheses best first (most inliers, then smallest rms); pose
        (x, y, theta) in metres and radians of the scan frame.

    Raises
    ------
    InputError
        Bad ``outliers``, ``top`` or ``confidence``.
    """
    t0 = time.perf_counter()
    noise = as_noise(noise)
    try:
        outliers = float(outliers)
    except (TypeError, ValueError):
        raise InputError(f"outliers must be a fraction, got {outliers!r}") from None
    if not (0.0 <= outliers < 0.9):
        raise InputError(f"outliers must be a fraction in [0, 0.9), got {outliers!r}")
    if not (isinstance(top, (int, np.integer)) and top >= 1):
        raise InputError(f"top must be a positive integer, got {top!r}")
    if not (0.0 < confidence < 1.0):
        raise InputError(f"confidence must lie in (0, 1), got {confidence!r}")
    rng = np.random.default_rng(rng)
    ws = workspace
    r = np.where(scan.valid, scan.ranges, 0.0)
    if noise is None:
        gate = SCAN_EXACT_GATE * np.maximum(r, 1.0) + 1e-9 * max(ws.scale, 1.0)
        bound = gate
    else:
        bound = noise.abs + noise.rel * r
        gate = bound + 1e-9 * max(ws.scale, 1.0)
    scorer = _Scorer(ws, scan, gate)
    n_ret = len(scorer.beam)
    good, normals = _good_beams(scan, bound)
    chosen = good if len(good) >= SCAN_MIN_GOOD else scorer.beam
    # The worst case: every outlier among the chosen beams.
    eps = min(0.99, outliers * n_ret / max(1, len(chosen)))
    q = 1.0 if noise is None else SCAN_SOLVE_SUCCESS
    n_triples = _triple_count(eps, q, confidence)
    pre = np.sort(rng.choice(n_ret, size=min(SCAN_PRESCORE_BEAMS, n_ret), replace=False))
    need = SCAN_EARLY_STOP * (1.0 - outliers) * n_ret
    angles = scan.angles

    found: list[tuple[np.ndarray, np.ndarray, float]] = []  # (pose, inlier mask, rms)
    stats: dict[str, Any] = {"returns": n_ret, "beams": len(scan), "good_beams": int(len(good)), "triples_planned": n_triples,
                             "triples": 0, "candidates": 0, "verified": 0, "outliers": outliers,
                             "noise": None if noise is None else noise.to_json()}
    t_solve = t_verify = 0.0
    best_inliers = 0
    for it in range(n_triples):
        if it >= SCAN_MIN_TRIPLES and best_inliers >= need:
            break
        trip = _draw_triple(chosen, eps, rng, normals)
        stats["triples"] += 1
        a = angles[trip]
        rig = Rig.from_beams([((0.0, 0.0), 0.0), ((0.0, 0.0), float(a[1] - a[0])), ((0.0, 0.0), float(a[2] - a[0]))])
        ts = time.perf_counter()
        try:
            res = locate(ws, rig, [float(v) for v in scan.ranges[trip]])
        except InputError:
            continue  # a degenerate triple (e.g. beams a half turn apart hitting parallel walls)
        points = [b for b in res.loci.blocks if isinstance(b, PointBlock)]
        t_solve += time.perf_counter() - ts
        if not points:
            continue
        cand = np.concatenate([b.pose for b in points])
        cand[:, 2] -= a[0]  # the rig's heading is beam trip[0]'s: the scan frame's is a[0] less
        stats["candidates"] += len(cand)
        tv = time.perf_counter()
        ok_pre, _, _ = scorer.inliers(cand, pre)
        frac = ok_pre.mean(axis=1)
        # Half the inlier share expected of the truth on the pre-scoring beams.
        keep = frac >= 0.5 * (1.0 - outliers)
        cand = cand[keep]
        stats["verified"] += len(cand)
        if len(cand):
            ok_all, _, _ = scorer.inliers(cand)
            counts = ok_all.sum(axis=1)
            floor = max(3, int(0.5 * counts.max())) if len(counts) else 3
            for c in np.flatnonzero(counts >= floor):
                pose, mask, rms = scorer.refine(cand[c])
                found.append((pose, mask, rms))
                best_inliers = max(best_inliers, int(mask.sum()))
        t_verify += time.perf_counter() - tv

    hyps = _merge(found, bound, r, scorer)
    hyps.sort(key=lambda h: (-int(h[1].sum()), h[2]))
    hyps = hyps[:top]
    out = [ScanHypothesis(h[0], int(h[1].sum()), n_ret, float(h[2]), inlier_mask=h[1]) for h in hyps]
    tr = time.perf_counter()
    if noise is not None and regions:
        for h in out:
            _attach_region(ws, scan, scorer, h, noise, bound, good)
    stats["seconds"] = {"solve": t_solve, "verify": t_verify, "regions": time.perf_counter() - tr, "total": time.perf_counter() - t0}
    ambiguous = 0
    if out:
        tie = max(1, int(math.ceil(0.02 * out[0].inliers)))
        ambiguous = sum(1 for h in out if h.inliers >= out[0].inliers - tie)
    return ScanResult(out, stats, ambiguous)


def _merge(found, bound: np.ndarray, r: np.ndarray, scorer: _Scorer) -> list:
    """One entry per distinct pose: the best supported of each cluster of candidates."""
    if not found:
        return []
    med_b = float(np.median(bound[scorer.beam]))
    med_r = max(float(np.median(r[scorer.beam])), 1e-9)
    dpos = SCAN_MERGE * med_b + 1e-9 * max(scorer.ws.scale, 1.0)
    dang = SCAN_MERGE * med_b / med_r + 1e-12
    order = sorted(range(len(found)), key=lambda i: (-int(found[i][1].sum()), found[i][2]))
    kept: list = []
    for i in order:
        p = found[i][0]
        dup = False
        for k in kept:
            if np.hypot(p[0] - k[0][0], p[1] - k[0][1]) <= dpos and abs(math.remainder(p[2] - k[0][2], TWO_PI)) <= dang:
                dup = True
                break
        if not dup:
            kept.append(found[i])
    return kept


def _attach_region(ws: Workspace, scan: LaserScan, scorer: _Scorer, h: ScanHypothesis, noise: Noise, bound: np.ndarray,
                   good: np.ndarray) -> None:
    """The hypothesis' guaranteed region from three spread inlier beams (windowed bounded-noise query)."""
    inl = scorer.beam[h.inlier_mask]
    pool = np.intersect1d(inl, good)
    if len(pool) < 6:
        pool = inl
    if len(pool) < 3:
        return
    m = len(pool)
    # The middle beam of each third: spread in angle, deterministic.
    trip = pool[[m // 6, m // 2, (5 * m) // 6]]
    a = scan.angles[trip]
    rig = Rig.from_beams([((0.0, 0.0), 0.0), ((0.0, 0.0), float(a[1] - a[0])), ((0.0, 0.0), float(a[2] - a[0]))])
    med_b = float(np.median(bound[trip]))
    med_r = max(float(np.median(scan.ranges[trip])), 1e-9)
    window = PoseWindow(
        float(h.pose[0]), float(h.pose[1]), float(h.pose[2] + a[0]),
        SCAN_WINDOW_RADIUS + SCAN_WINDOW_BOUNDS * med_b, SCAN_WINDOW_ANGLE + SCAN_WINDOW_BOUNDS * med_b / med_r,
    )
    try:
        res = locate(ws, rig, [float(v) for v in scan.ranges[trip]], noise=noise, window=window)
    except InputError:
        return
    regions = list(res.loci)
    if not regions:
        return
    target = (float(h.pose[0]), float(h.pose[1]), float(h.pose[2] + a[0]))
    inside = [g for g in regions if g.contains(target, 1e-9)]
    if inside:
        region = inside[0]
    else:
        def dist(g):
            p = g.pose_fit if g.pose_fit is not None else np.array(g.pose())
            return math.hypot(p[0] - target[0], p[1] - target[1])

        region = min(regions, key=dist)
    h.region = region
    h.region_beams = tuple(int(k) for k in trip)
    h.region_offset = float(a[0])
