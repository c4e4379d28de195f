"""Non-free space as convex pieces: what blocks a beam, for the bounded-noise cells.

A ray that meets non-free space (a hole's interior or boundary, or the outside
of the outer ring) before distance lo reads less than lo, or starts outside
free space.  The bounded-noise kernel (:mod:`rangeloc.hazmat.cells`) proves
that every pose of a cell is blocked by showing that every ray of the cell
meets one *convex* piece of non-free space; convex pieces make that a test on
a few vertices.  The pieces are the holes (kept whole when convex) and a frame
around the map minus its polygons, cut by a constrained Delaunay triangulation
(GEOS) and merged back into convex pieces where a diagonal can go
(Hertel-Mehlhorn: at most four times the fewest convex pieces).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import Polygon, box

from .hazmat.grid import EdgeGrid

#: The frame around the map reaches this far beyond its bounding box, relative to its size.
FRAME = 0.1


@dataclass
class ConvexPieces:
    """Convex polygons (counter-clockwise) covering non-free space near the map.

    ``start`` (n + 1,) offsets into ``xy`` (v, 2); ``grid`` indexes their bounding boxes;
    ``edge_piece`` (e,) the piece that has workspace edge e as one of its own edges
    (same end points), -1 if none.
    """

    start: np.ndarray
    xy: np.ndarray
    grid: EdgeGrid  # an edge grid over the pieces' bounding-box diagonals
    edge_piece: np.ndarray

    def __len__(self) -> int:
        return len(self.start) - 1


def _convex_parts(poly: Polygon) -> list[np.ndarray]:
    """Convex polygons (vertex arrays, CCW, not closed) whose union is ``poly``."""
    poly = shapely.orient_polygons(poly) if hasattr(shapely, "orient_polygons") else shapely.geometry.polygon.orient(poly)
    if not poly.interiors and abs(poly.convex_hull.area - poly.area) <= 1e-12 * max(poly.area, 1e-300):
        return [np.asarray(poly.exterior.coords)[:-1]]
    tris = shapely.get_parts(shapely.constrained_delaunay_triangles(poly))
    pieces = [shapely.geometry.polygon.orient(t) for t in tris if t.area > 0]
    return _merge_convex([np.asarray(t.exterior.coords)[:-1] for t in pieces])


def _is_convex(ring: np.ndarray) -> bool:
    d = np.roll(ring, -1, axis=0) - ring
    cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
    return bool(np.all(cross >= -1e-12 * np.abs(d).max() ** 2))


def _merge_convex(rings: list[np.ndarray]) -> list[np.ndarray]:
    """Greedily join pieces across shared edges while the union stays convex (Hertel-Mehlhorn)."""
    pieces = {k: [tuple(p) for p in r] for k, r in enumerate(rings)}
    edge_owner: dict[tuple, int] = {}
    for k, r in pieces.items():
        for a, b in zip(r, r[1:] + r[:1]):
            edge_owner[(a, b)] = k
    changed = True
    while changed:
        changed = False
        for (a, b), k in list(edge_owner.items()):
            j = edge_owner.get((b, a))
            if j is None or j == k or k not in pieces or j not in pieces:
                continue
            rk, rj = pieces[k], pieces[j]
            cand = _splice(rk, rj, a, b)
            if cand is None or not _is_convex(np.asarray(cand)):
                continue
            # The joined ring must be the union of the two (interiors disjoint: areas add up).
            if abs(_area(cand) - _area(rk) - _area(rj)) > 1e-9 * (abs(_area(rk)) + abs(_area(rj))):
                continue
            pieces[k] = cand
            del pieces[j]
            for p, q in zip(rj, rj[1:] + rj[:1]):
                edge_owner.pop((p, q), None)
            edge_owner.pop((a, b), None)
            for p, q in zip(cand, cand[1:] + cand[:1]):
                edge_owner[(p, q)] = k
            changed = True
    return [np.asarray(r, dtype=float) for r in pieces.values()]


def _area(ring: list) -> float:
    r = np.asarray(ring, dtype=float)
    return 0.5 * float(np.sum(r[:, 0] * np.roll(r[:, 1], -1) - np.roll(r[:, 0], -1) * r[:, 1]))


def _splice(rk: list, rj: list, a, b) -> list | None:
    """The ring of rk and rj joined across their shared edge (a -> b in rk, b -> a in rj)."""
    ia = rk.index(a)
    ib = rk.index(b)
    if (ia + 1) % len(rk) != ib:
        return None
    jb = rj.index(b)
    ja = rj.index(a)
    if (jb + 1) % len(rj) != ja:
        return None
    # rk: ..., a, b, ...  ; rj: ..., b, a, ...  -> rk up to a, then rj from after a round to before b, then b onwards.
    tail_j = []
    t = (ja + 1) % len(rj)
    while t != jb:
        tail_j.append(rj[t])
        t = (t + 1) % len(rj)
    out = rk[: ia + 1] + tail_j + rk[ib:] if ib > ia else None
    if out is None:  # b wraps to index 0
        out = rk[: ia + 1] + tail_j
    return out


def _edge_pieces(ws, start: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Per workspace edge, the piece with an edge of the same two end points (exactly), else -1.

    The pieces come from an overlay and a triangulation that keep the map's
    vertices as they are, so every edge is found; one that is not (-1) only
    loses the kernel a shortcut (``rangeloc.hazmat.cells``: the piece of a
    beam's own wall is not tested for blocking that beam).
    """
    owner: dict = {}
    for q in range(len(start) - 1):
        ring = xy[start[q] : start[q + 1]]
        nxt = np.roll(ring, -1, axis=0)
        for a, b in zip(map(tuple, ring.tolist()), map(tuple, nxt.tolist())):
            owner[(a, b)] = owner[(b, a)] = q
    a, b = ws.a.tolist(), ws.b.tolist()
    return np.array([owner.get((tuple(p), tuple(r)), -1) for p, r in zip(a, b)], dtype=np.int64)


_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def convex_pieces(ws) -> ConvexPieces:
    """The workspace's non-free space near the map as convex pieces (built once per workspace)."""
    got = _CACHE.get(ws)
    if got is not None:
        return got
    x0, y0, x1, y1 = ws.bounds
    m = FRAME * max(ws.scale, 1e-9)
    frame = box(x0 - m, y0 - m, x1 + m, y1 + m)
    parts: list[np.ndarray] = []
    # (The holes are parts of the difference too.)
    outside = frame.difference(ws.geometry)
    for piece in shapely.get_parts(outside):
        parts.extend(_convex_parts(piece))
    parts = [np.asarray(shapely.geometry.polygon.orient(Polygon(p)).exterior.coords)[:-1] for p in parts]
    counts = np.array([len(p) for p in parts], dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    xy = np.ascontiguousarray(np.concatenate(parts), dtype=float) if parts else np.zeros((0, 2))
    lo = np.array([p.min(axis=0) for p in parts]) if parts else np.zeros((0, 2))
    hi = np.array([p.max(axis=0) for p in parts]) if parts else np.zeros((0, 2))
    # A grid over segments lists those whose bounding box meets a cell: over the boxes' diagonals, the pieces'.
    got = ConvexPieces(start, xy, EdgeGrid(np.ascontiguousarray(lo), np.ascontiguousarray(hi)), _edge_pieces(ws, start, xy))
    _CACHE[ws] = got
    return got
