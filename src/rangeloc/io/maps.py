"""Readers (and writers) of map files.

Supported formats, chosen by content and extension:

* GeoJSON: Polygon, MultiPolygon, Feature, FeatureCollection (every polygonal
  feature in order; each Polygon is one polygon, a MultiPolygon several).
* FDML scene JSON: ``{"scene_boundary": [[x, y], ...], "holes": [[[x, y], ...], ...]}``.
* The paper's text format (``.txt``): vertex count, then ``x y`` lines; then,
  optionally, the hole count and each hole in the same form.
* ``.poly``: one closed ring as ``x y`` lines (SVG-like ``m``/``l`` path
  commands at the start of a line are ignored).
* ROS map_server occupancy grids (``.yaml`` beside a PGM/PNG image).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import MapError
from ..workspace import Workspace
from .limits import DEFAULT_LIMITS, ReadLimits, decode_text, describe, parse_json, read_bytes


def load_workspace(path: str | Path, *, limits: ReadLimits = DEFAULT_LIMITS, **options) -> Workspace:
    """Load any supported map file into a :class:`~rangeloc.workspace.Workspace`.

    Parameters
    ----------
    path : str or Path
        GeoJSON (Polygon, MultiPolygon, Feature, FeatureCollection), FDML
        scene JSON, the paper's text format, ``.poly``, or a ROS map_server
        ``.yaml`` (with its image).
    limits : ReadLimits
        File size, vertex, pixel bounds (:mod:`rangeloc.io.limits`).
    **options
        Conversion options of occupancy grids (``tolerance``, ``min_area``,
        ``keep``; see :func:`rangeloc.io.occupancy.grid_to_geometry`).

    Raises
    ------
    MapError
        One line naming the file and the problem: unreadable, malformed,
        over a limit, or invalid geometry (with the ring and vertex).
    """
    path = Path(path)
    name = str(path)
    if not path.exists():
        raise MapError(f"{name}: no such file")
    if path.is_dir():
        raise MapError(f"{name}: is a directory, not a map file")
    if not path.is_file():
        raise MapError(f"{name}: not a regular file")
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        from .occupancy import load_occupancy_workspace

        return load_occupancy_workspace(path, limits=limits, **options)
    if options:
        raise MapError(f"{name}: conversion options apply to occupancy-grid (.yaml) maps only")
    text = decode_text(read_bytes(path, name, limits=limits, error=MapError), name, "map file", MapError)
    if suffix in (".json", ".geojson") or text.lstrip().startswith("{"):
        data = parse_json(text, name, MapError)
        return Workspace(polygons_from_json(data, name, limits), source=name)
    if suffix == ".poly":
        return Workspace([[parse_poly(text, name, limits)]], source=name)
    return Workspace(parse_paper_text(text, name, limits), source=name)


class _VertexBudget:
    """Counts vertices as a reader meets them; refuses a map over the limit."""

    def __init__(self, name: str, limits: ReadLimits):
        self.name, self.left, self.limit = name, limits.max_vertices, limits.max_vertices

    def take(self, n: int, where: str) -> None:
        self.left -= n
        if self.left < 0:
            raise MapError(f"{self.name}: {where}: more than {self.limit:,} vertices in the map, the limit of a map rangeloc reads")


def polygons_from_json(data, name: str, limits: ReadLimits = DEFAULT_LIMITS) -> list[list[list]]:
    """Polygons (lists of rings) from GeoJSON or FDML scene JSON data."""
    budget = _VertexBudget(name, limits)
    if not isinstance(data, dict):
        raise MapError(f"{name}: expected a JSON object (GeoJSON or FDML scene), got {type(data).__name__}")
    if "scene_boundary" in data:
        holes = data.get("holes", []) or []
        if not isinstance(holes, list):
            raise MapError(f"{name}: 'holes' must be a list of rings")
        return [[_ring(data["scene_boundary"], name, "scene_boundary", budget)] + [
            _ring(h, name, f"holes[{i}]", budget) for i, h in enumerate(holes)
        ]]
    kind = data.get("type")
    if kind == "FeatureCollection":
        features = data.get("features")
        if not isinstance(features, list):
            raise MapError(f"{name}: the FeatureCollection's 'features' must be a list, got {describe(features)}")
        out = []
        for i, feat in enumerate(features):
            if not isinstance(feat, dict):
                raise MapError(f"{name}: features[{i}] is not a Feature object: {describe(feat)}")
            geom = feat.get("geometry")
            if isinstance(geom, dict) and geom.get("type") in ("Polygon", "MultiPolygon"):
                out.extend(_geometry(geom, name, f"features[{i}]", budget))
        if not out:
            raise MapError(f"{name}: the FeatureCollection has no Polygon or MultiPolygon feature")
        return out
    if kind == "Feature":
        geom = data.get("geometry")
        if not isinstance(geom, dict):
            raise MapError(f"{name}: the Feature has no geometry")
        return _geometry(geom, name, "geometry", budget)
    if kind in ("Polygon", "MultiPolygon"):
        return _geometry(data, name, "", budget)
    raise MapError(
        f"{name}: unsupported JSON map (type {describe(kind)}); expected GeoJSON Polygon, MultiPolygon, "
        "Feature, FeatureCollection or an FDML scene with 'scene_boundary'"
    )


def _geometry(geom: dict, name: str, where: str, budget: _VertexBudget) -> list[list[list]]:
    kind = geom.get("type")
    coords = geom.get("coordinates")
    prefix = f"{where}: " if where else ""
    if kind not in ("Polygon", "MultiPolygon"):
        raise MapError(f"{name}: {prefix}geometry type {describe(kind)} is not polygonal")
    if not isinstance(coords, list):
        raise MapError(f"{name}: {prefix}{kind} has no coordinates list")
    polys = [coords] if kind == "Polygon" else coords
    out = []
    for pi, rings in enumerate(polys):
        if not isinstance(rings, list) or not rings:
            raise MapError(f"{name}: {prefix}polygon {pi} has no rings")
        out.append([_ring(r, name, f"{prefix}polygon {pi} ring {ri}", budget) for ri, r in enumerate(rings)])
    return out


def _ring(ring, name: str, where: str, budget: _VertexBudget) -> list:
    if not isinstance(ring, list):
        raise MapError(f"{name}: {where}: a ring must be a list of [x, y] positions, got {describe(ring)}")
    budget.take(len(ring), where)
    out = []
    for k, p in enumerate(ring):
        if (
            not isinstance(p, list)
            or len(p) < 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p[:2])
        ):
            raise MapError(f"{name}: {where}: vertex {k} is not an [x, y] pair of numbers: {describe(p)}")
        out.append((float(p[0]), float(p[1])))
    return out


def parse_paper_text(text: str, name: str, limits: ReadLimits = DEFAULT_LIMITS) -> list[list[np.ndarray]]:
    """The paper's text format: outer ring, then optionally holes (see module doc)."""
    lines = [(i + 1, ln.split()) for i, ln in enumerate(text.splitlines()) if ln.strip()]
    pos = 0
    budget = _VertexBudget(name, limits)

    def count(what: str) -> int:
        nonlocal pos
        if pos >= len(lines):
            raise MapError(f"{name}: unexpected end of file, expected the {what}")
        lineno, tok = lines[pos]
        if len(tok) != 1:
            raise MapError(f"{name}: line {lineno}: expected the {what} (one integer), got {describe(' '.join(tok))}")
        try:
            n = int(tok[0]) if len(tok[0]) <= 18 else -1
        except ValueError:
            raise MapError(f"{name}: line {lineno}: expected the {what} (an integer), got {describe(tok[0])}") from None
        if len(tok[0]) > 18:
            raise MapError(f"{name}: line {lineno}: the {what} {describe(tok[0])} is beyond any limit")
        if n < 0:
            raise MapError(f"{name}: line {lineno}: the {what} must not be negative")
        pos += 1
        return n

    def ring(what: str) -> np.ndarray:
        nonlocal pos
        n = count(f"vertex count of the {what}")
        budget.take(n, f"line {lines[pos - 1][0]}: the {what}")
        pts = []
        for k in range(n):
            if pos >= len(lines):
                raise MapError(f"{name}: unexpected end of file in the {what} (vertex {k} of {n})")
            lineno, tok = lines[pos]
            try:
                if len(tok) != 2:
                    raise ValueError
                x, y = float(tok[0]), float(tok[1])
            except ValueError:
                raise MapError(f"{name}: line {lineno}: expected 'x y' for vertex {k} of the {what}") from None
            pts.append((x, y))
            pos += 1
        return np.array(pts, dtype=float).reshape(-1, 2)

    rings = [ring("exterior ring")]
    if pos < len(lines):
        n_holes = count("hole count")
        for h in range(n_holes):
            rings.append(ring(f"hole {h}"))
    if pos < len(lines):
        # Report bad geometry of the declared rings first: it says more than "extra lines".
        Workspace([rings], source=name)
        raise MapError(
            f"{name}: line {lines[pos][0]}: unexpected content after the last declared ring "
            f"(the file declares {len(rings) - 1} holes)"
        )
    return [rings]


def parse_poly(text: str, name: str, limits: ReadLimits = DEFAULT_LIMITS) -> np.ndarray:
    """A ``.poly`` point list: one ``x y`` per line, optional ``m``/``l`` path commands."""
    budget = _VertexBudget(name, limits)
    pts = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        tok = line.replace(",", " ").split()
        if not tok:
            continue
        tok = [t for t in tok if t.lower() not in ("m", "l", "z")]
        if not tok:
            continue
        try:
            if len(tok) != 2:
                raise ValueError
            pts.append((float(tok[0]), float(tok[1])))
        except ValueError:
            raise MapError(f"{name}: line {lineno}: expected 'x y', got {describe(line.strip())}") from None
        budget.take(1, f"line {lineno}")
    return np.array(pts, dtype=float).reshape(-1, 2)


# ----------------------------------------------------------------------
# writers
def to_paper_text(workspace: Workspace) -> str:
    """The paper's text format (one polygon with holes only)."""
    if len(workspace.rings) != 1:
        raise MapError(
            f"{workspace.source}: the paper's text format holds one polygon, this map has {len(workspace.rings)}"
        )
    rings = workspace.rings[0]

    def block(r: np.ndarray) -> list[str]:
        return [str(len(r))] + [f"{_num(x)} {_num(y)}" for x, y in r]

    lines = block(rings[0])
    if len(rings) > 1:
        lines.append(str(len(rings) - 1))
        for r in rings[1:]:
            lines += block(r)
    return "\n".join(lines) + "\n"


def to_fdml_scene(workspace: Workspace) -> dict:
    """FDML's scene JSON (one polygon with holes only)."""
    if len(workspace.rings) != 1:
        raise MapError(f"{workspace.source}: an FDML scene holds one polygon, this map has {len(workspace.rings)}")
    rings = workspace.rings[0]
    scene = {"scene_boundary": rings[0].tolist()}
    if len(rings) > 1:
        scene["holes"] = [r.tolist() for r in rings[1:]]
    return scene


def _num(v: float) -> str:
    return repr(float(v)) if not float(v).is_integer() or not math.isfinite(v) else str(int(v))
