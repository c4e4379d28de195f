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

import json
import math
from pathlib import Path

import numpy as np

from ..errors import MapError
from ..workspace import Workspace


def load_workspace(path: str | Path, **options) -> Workspace:
    """Load any supported map file into a :class:`~rangeloc.workspace.Workspace`."""
    path = Path(path)
    name = str(path)
    if not path.exists():
        raise MapError(f"{name}: no such file")
    if path.is_dir():
        raise MapError(f"{name}: is a directory, not a map file")
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        from .occupancy import load_occupancy_workspace

        return load_occupancy_workspace(path, **options)
    if options:
        raise MapError(f"{name}: conversion options apply to occupancy-grid (.yaml) maps only")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise MapError(f"{name}: not a text map file (not UTF-8)") from None
    if suffix in (".json", ".geojson") or text.lstrip().startswith("{"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise MapError(f"{name}: invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}") from None
        return Workspace(polygons_from_json(data, name), source=name)
    if suffix == ".poly":
        return Workspace([[parse_poly(text, name)]], source=name)
    return Workspace(parse_paper_text(text, name), source=name)


def polygons_from_json(data, name: str) -> list[list[list]]:
    """Polygons (lists of rings) from GeoJSON or FDML scene JSON data."""
    if not isinstance(data, dict):
        raise MapError(f"{name}: expected a JSON object (GeoJSON or FDML scene)")
    if "scene_boundary" in data:
        holes = data.get("holes", []) or []
        if not isinstance(holes, list):
            raise MapError(f"{name}: 'holes' must be a list of rings")
        return [[_ring(data["scene_boundary"], name, "scene_boundary")] + [
            _ring(h, name, f"holes[{i}]") for i, h in enumerate(holes)
        ]]
    kind = data.get("type")
    if kind == "FeatureCollection":
        out = []
        for i, feat in enumerate(data.get("features") or []):
            geom = (feat or {}).get("geometry")
            if geom and geom.get("type") in ("Polygon", "MultiPolygon"):
                out.extend(_geometry(geom, name, f"features[{i}]"))
        if not out:
            raise MapError(f"{name}: the FeatureCollection has no Polygon or MultiPolygon feature")
        return out
    if kind == "Feature":
        geom = data.get("geometry")
        if not isinstance(geom, dict):
            raise MapError(f"{name}: the Feature has no geometry")
        return _geometry(geom, name, "geometry")
    if kind in ("Polygon", "MultiPolygon"):
        return _geometry(data, name, "")
    raise MapError(
        f"{name}: unsupported JSON map (type {kind!r}); expected GeoJSON Polygon, MultiPolygon, "
        "Feature, FeatureCollection or an FDML scene with 'scene_boundary'"
    )


def _geometry(geom: dict, name: str, where: str) -> list[list[list]]:
    kind = geom.get("type")
    coords = geom.get("coordinates")
    prefix = f"{where}: " if where else ""
    if not isinstance(coords, list):
        raise MapError(f"{name}: {prefix}{kind} has no coordinates list")
    if kind == "Polygon":
        polys = [coords]
    elif kind == "MultiPolygon":
        polys = coords
    else:
        raise MapError(f"{name}: {prefix}geometry type {kind!r} is not polygonal")
    out = []
    for pi, rings in enumerate(polys):
        if not isinstance(rings, list) or not rings:
            raise MapError(f"{name}: {prefix}polygon {pi} has no rings")
        out.append([_ring(r, name, f"{prefix}polygon {pi} ring {ri}") for ri, r in enumerate(rings)])
    return out


def _ring(ring, name: str, where: str) -> list:
    if not isinstance(ring, list):
        raise MapError(f"{name}: {where}: a ring must be a list of [x, y] positions")
    out = []
    for k, p in enumerate(ring):
        if (
            not isinstance(p, (list, tuple))
            or len(p) < 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p[:2])
        ):
            raise MapError(f"{name}: {where}: vertex {k} is not an [x, y] pair of numbers: {p!r}")
        out.append((float(p[0]), float(p[1])))
    return out


def parse_paper_text(text: str, name: str) -> list[list[np.ndarray]]:
    """The paper's text format: outer ring, then optionally holes (see module doc)."""
    lines = [(i + 1, ln.split()) for i, ln in enumerate(text.splitlines()) if ln.strip()]
    pos = 0

    def count(what: str) -> int:
        nonlocal pos
        if pos >= len(lines):
            raise MapError(f"{name}: unexpected end of file, expected the {what}")
        lineno, tok = lines[pos]
        if len(tok) != 1:
            raise MapError(f"{name}: line {lineno}: expected the {what} (one integer), got {' '.join(tok)!r}")
        try:
            n = int(tok[0])
        except ValueError:
            raise MapError(f"{name}: line {lineno}: expected the {what} (an integer), got {tok[0]!r}") from None
        if n < 0:
            raise MapError(f"{name}: line {lineno}: the {what} must not be negative")
        pos += 1
        return n

    def ring(what: str) -> np.ndarray:
        nonlocal pos
        n = count(f"vertex count of the {what}")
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


def parse_poly(text: str, name: str) -> np.ndarray:
    """A ``.poly`` point list: one ``x y`` per line, optional ``m``/``l`` path commands."""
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
            raise MapError(f"{name}: line {lineno}: expected 'x y', got {line.strip()!r}") from None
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
