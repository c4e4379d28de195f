"""Map, rig and pose generators for the property tests.

Plain builders (``convex_ring``, ``star_ring``, ...) take a numpy Generator so
that they can be used outside hypothesis too; the hypothesis strategies draw
the structural parameters (kind, size, rotation, scale, offset, rig) and a
seed for the vertex jitter and the poses.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from hypothesis import strategies as st
from shapely.geometry import Polygon, box
from shapely.ops import unary_union

from rangeloc import Rig, Workspace

TWO_PI = 2.0 * math.pi


# ----------------------------------------------------------------------
# rings in the unit disc / unit square
def _sorted_angles(rng: np.random.Generator, n: int, min_gap: float) -> np.ndarray:
    """n angles in [0, 2 pi), cyclic gaps >= min_gap and < 0.9 pi."""
    assert n * min_gap < TWO_PI
    for _ in range(1000):
        gaps = rng.dirichlet(np.ones(n)) * (TWO_PI - n * min_gap) + min_gap
        if gaps.max() < 0.9 * math.pi:  # keeps star-shaped rings simple (origin inside)
            break
    return np.mod(rng.uniform(0, TWO_PI) + np.cumsum(gaps) - gaps[0], TWO_PI)


def convex_ring(rng: np.random.Generator, n: int) -> np.ndarray:
    """A convex polygon inscribed in the unit circle (counter-clockwise)."""
    ang = np.sort(_sorted_angles(rng, n, 0.35 * TWO_PI / n))
    return np.column_stack([np.cos(ang), np.sin(ang)])


def star_ring(rng: np.random.Generator, n: int) -> np.ndarray:
    """A star-shaped, generally non-convex polygon around the origin."""
    ang = np.sort(_sorted_angles(rng, n, 0.3 * TWO_PI / n))
    r = rng.uniform(0.35, 1.0, n)
    return np.column_stack([r * np.cos(ang), r * np.sin(ang)])


def rectilinear_ring(rng: np.random.Generator, n_rect: int, collinear: bool) -> np.ndarray:
    """An axis-aligned polygon (union of grid rectangles), optionally with collinear vertices.

    Collinear vertices split some edges into two or three collinear edges.
    """
    for _ in range(200):
        rects = []
        for _ in range(n_rect):
            x0, y0 = rng.integers(0, 6, 2)
            w, h = rng.integers(1, 4, 2)
            rects.append(box(x0, y0, x0 + w, y0 + h))
        u = unary_union(rects)
        if u.geom_type == "Polygon" and len(u.interiors) == 0:
            u = shapely.simplify(u, 0.0)
            ring = np.asarray(u.exterior.coords)[:-1]
            break
    else:  # pragma: no cover - practically unreachable
        ring = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    ring = (ring - 3.0) / 4.0
    if not collinear:
        return ring
    out = []
    for k in range(len(ring)):
        a, b = ring[k], ring[(k + 1) % len(ring)]
        out.append(a)
        m = int(rng.integers(0, 3))
        for f in np.sort(rng.uniform(0.15, 0.85, m)):
            if m == 2 and abs(f - 0.5) < 1e-3:
                continue
            out.append(a + f * (b - a))
    return np.array(out)


def holes_layout(rng: np.random.Generator, n_holes: int, outer: str = "square"):
    """An outer ring and up to 4 holes, each inside its own cell of a 2 x 2 grid.

    Holes are convex or star-shaped, rotated, and never touch each other or
    the outer ring.
    """
    if outer == "square":
        shell = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
        shell_poly = Polygon(shell)
    else:
        shell = convex_ring(rng, int(rng.integers(6, 10))) * 1.4
        shell_poly = Polygon(shell)
    cells = rng.permutation(4)[:n_holes]
    holes = []
    for c in cells:
        cx, cy = (-0.5 if c % 2 == 0 else 0.5), (-0.5 if c < 2 else 0.5)
        for _ in range(50):
            size = rng.uniform(0.08, 0.3)
            kind = rng.integers(0, 3)
            if kind == 0:
                ring = convex_ring(rng, int(rng.integers(3, 7)))
            elif kind == 1:
                ring = star_ring(rng, int(rng.integers(5, 9)))
            else:
                ring = np.array([[-1, -0.6], [1, -0.6], [1, 0.6], [-1, 0.6]], dtype=float)
            phi = rng.uniform(0, TWO_PI)
            R = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
            ring = ring @ R.T * size + [cx + rng.uniform(-0.1, 0.1), cy + rng.uniform(-0.1, 0.1)]
            poly = Polygon(ring)
            if poly.is_valid and shell_poly.buffer(-0.05).contains(poly):
                holes.append(ring)
                break
    return shell, holes


def transform(rings, rotation: float, scale: float, offset) -> list[np.ndarray]:
    c, s = math.cos(rotation), math.sin(rotation)
    R = np.array([[c, -s], [s, c]])
    off = np.asarray(offset, dtype=float)
    return [np.asarray(r, dtype=float) @ R.T * scale + off for r in rings]


def build_map(kind: str, rng: np.random.Generator, rotation: float = 0.0, scale: float = 1.0, offset=(0.0, 0.0)):
    """A Workspace of the given kind (see MAP_KINDS), transformed."""
    if kind == "convex":
        rings = [convex_ring(rng, int(rng.integers(3, 10)))]
    elif kind == "star":
        rings = [star_ring(rng, int(rng.integers(5, 13)))]
    elif kind == "rectilinear":
        rings = [rectilinear_ring(rng, int(rng.integers(2, 5)), collinear=False)]
    elif kind == "collinear":
        rings = [rectilinear_ring(rng, int(rng.integers(1, 4)), collinear=True)]
    elif kind == "holes":
        shell, holes = holes_layout(rng, int(rng.integers(1, 5)), outer="square")
        rings = [shell] + holes
    elif kind == "holes_convex":
        shell, holes = holes_layout(rng, int(rng.integers(1, 4)), outer="convex")
        rings = [shell] + holes
    else:  # pragma: no cover
        raise ValueError(kind)
    if rng.random() < 0.5:  # clockwise rings too: the library must not care
        rings = [r[::-1] for r in rings]
    return Workspace([transform(rings, rotation, scale, offset)], source=f"random-{kind}")


MAP_KINDS = ("convex", "star", "rectilinear", "collinear", "holes", "holes_convex")


def random_free_pose(ws: Workspace, rig: Rig, rng: np.random.Generator, tries: int = 2000):
    """A pose (x, y, theta) whose beam origins are all in free space, or None."""
    x0, y0, x1, y1 = ws.bounds
    s = np.array([b.origin for b in rig.beams], dtype=float)
    for _ in range(tries // 50):
        p = rng.uniform([x0, y0], [x1, y1], size=(50, 2))
        th = rng.uniform(0, TWO_PI, 50)
        ok = np.ones(50, dtype=bool)
        for k in range(len(s)):
            c, sn = np.cos(th), np.sin(th)
            o = p + np.column_stack([c * s[k, 0] - sn * s[k, 1], sn * s[k, 0] + c * s[k, 1]])
            ok &= ws.contains(o)
        if ok.any():
            i = int(np.argmax(ok))
            return float(p[i, 0]), float(p[i, 1]), float(th[i])
    return None


# ----------------------------------------------------------------------
# hypothesis strategies
ALPHAS_SPECIAL = (math.pi, -math.pi, math.pi / 2, -math.pi / 2, 1e-3, -1e-3, 2 * math.pi + 0.4, -7.5, 10.0)


@st.composite
def alphas(draw):
    """Rig angles in radians: special values, negative ones, beyond a full turn."""
    if draw(st.booleans()):
        return draw(st.sampled_from(ALPHAS_SPECIAL))
    a = draw(st.floats(-4 * math.pi, 4 * math.pi, allow_nan=False))
    r = math.fmod(a, TWO_PI)
    # Only a turn indistinguishable from none (the same ray twice) is avoided; tiny turns
    # are ill-conditioned queries, checked against their own conditioning estimate.
    if min(abs(r), TWO_PI - abs(r)) < 1e-12:
        a += 0.5
    return a


@st.composite
def maps(draw, kinds=MAP_KINDS, far: bool | None = None):
    """(Workspace, characteristic size, numpy Generator) for a random map."""
    kind = draw(st.sampled_from(kinds))
    seed = draw(st.integers(0, 2**32 - 1))
    rotation = draw(st.floats(0, TWO_PI, allow_nan=False))
    scale = draw(st.sampled_from([0.05, 0.3, 1.0, 4.0, 25.0, 150.0]))
    if far is None:
        far = draw(st.booleans())
    if far:
        off = draw(st.tuples(st.floats(-1.2e4, 1.2e4), st.floats(-1.2e4, 1.2e4)))
    else:
        off = draw(st.tuples(st.floats(-3, 3), st.floats(-3, 3)))
    rng = np.random.default_rng(seed)
    ws = build_map(kind, rng, rotation, scale, off)
    return ws, scale, rng


@st.composite
def rigs(draw, size: float, two_sensor: bool | None = None):
    a = draw(alphas())
    if two_sensor is None:
        two_sensor = draw(st.booleans())
    if not two_sensor:
        return Rig.rotating(a)
    tx = draw(st.floats(-0.3, 0.3)) * size
    ty = draw(st.floats(-0.3, 0.3)) * size
    if abs(tx) + abs(ty) < 1e-9 * size:
        tx = 0.1 * size
    return Rig.two_sensor(a, (tx, ty))
