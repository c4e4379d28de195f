"""``rangeloc convert``: turn a map into another format (ROS occupancy grids into polygons)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..errors import InputError
from .common import number

#: Output formats and the file endings that select them (checked longest first).
FORMATS = {"geojson": (".geojson", ".json"), "txt": (".txt",), "fdml": (".fdml.json",)}


def register(sub) -> None:
    p = sub.add_parser(
        "convert",
        help="convert a map (e.g. a ROS occupancy grid) into GeoJSON, the paper's text format or FDML JSON",
        description="Read MAP (any supported format; ROS map_server .yaml grids are traced into polygons), "
        "print its size and, for grids, the fidelity of the conversion, and write it to OUT. "
        "OUT's ending picks the format: .geojson/.json (GeoJSON Feature), .txt (the paper's text format), "
        ".fdml.json (FDML scene JSON); --format overrides it.",
    )
    p.add_argument("map", metavar="MAP", help="map file: ROS .yaml, GeoJSON, FDML scene JSON, paper .txt, .poly")
    p.add_argument("-o", "--output", metavar="OUT", help="file to write (omit to only print the figures)")
    p.add_argument("--format", choices=sorted(FORMATS), help="output format (default: from OUT's ending)")
    grid = p.add_argument_group("occupancy grids (.yaml)")
    grid.add_argument("--tolerance", type=number, metavar="M", help="simplification tolerance, metres (default half a cell)")
    grid.add_argument("--min-area", type=number, metavar="M2", help="drop holes and regions under this, m^2 (default 4 cells)")
    grid.add_argument(
        "--keep",
        type=_keep,
        default=None,
        metavar="largest|all|X,Y",
        help="free regions to keep: the largest (default), all, or the one containing map point X,Y (metres)",
    )
    p.set_defaults(func=run)


def _keep(text: str):
    t = text.strip().lower()
    if t in ("largest", "all"):
        return t
    parts = t.replace(" ", "").split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected 'largest', 'all' or a point X,Y, got {text!r}")
    try:
        return (number(parts[0]), number(parts[1]))
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected 'largest', 'all' or a point X,Y, got {text!r}") from None


def output_format(path: str, explicit: str | None) -> str:
    """The output format: ``explicit`` if given, else from the file's ending."""
    if explicit:
        return explicit
    name = path.lower()
    for fmt, endings in sorted(FORMATS.items(), key=lambda kv: -max(len(e) for e in kv[1])):
        if name.endswith(endings):
            return fmt
    raise InputError(
        f"{path}: cannot tell the output format from the file name; use .geojson, .json, .txt or "
        ".fdml.json, or --format"
    )


def run(args: argparse.Namespace) -> int:
    from ..workspace import Workspace

    path = Path(args.map)
    is_grid = path.suffix.lower() in (".yaml", ".yml")
    fmt = output_format(args.output, args.format) if args.output else None
    stats = None
    if is_grid:
        from ..io.occupancy import convert_occupancy

        geom, stats = convert_occupancy(
            path, args.tolerance, args.min_area, args.keep if args.keep is not None else "largest"
        )
        workspace = Workspace.from_shapely(geom, source=str(path))
    else:
        given = [f"--{n}" for n, v in (("tolerance", args.tolerance), ("min-area", args.min_area), ("keep", args.keep)) if v is not None]
        if given:
            raise InputError(f"{path}: {', '.join(given)} appl{'y' if len(given) > 1 else 'ies'} to occupancy-grid (.yaml) maps only")
        from ..io import load_workspace

        workspace = load_workspace(path)

    print(_summary(workspace, stats))
    if args.output:
        text = _render(workspace, fmt, stats)
        with open(args.output, "w", encoding="utf-8") as fh:
            fh.write(text)
        print(f"wrote {args.output} ({_FORMAT_NAMES[fmt]})")
    return 0


_FORMAT_NAMES = {"geojson": "GeoJSON Feature", "txt": "the paper's text format", "fdml": "FDML scene JSON"}


def _summary(workspace, stats) -> str:
    holes = sum(len(p) - 1 for p in workspace.rings)
    area = float(workspace.geometry.area)
    lines = [f"map       {workspace.source}"]
    if stats is not None:
        lines.append(
            f"grid      {stats.width} x {stats.height} cells at {stats.resolution:g} m; "
            f"{stats.free_cells} free, {stats.kept_cells} kept (keep {stats.keep})"
        )
        lines.append(
            f"options   tolerance {stats.tolerance:g} m, min area {stats.min_area:g} m^2; "
            f"dropped {stats.dropped_holes} holes, {stats.dropped_regions} regions"
        )
    lines.append(f"polygons  {len(workspace.rings)}")
    lines.append(f"edges     {workspace.n_edges}")
    lines.append(f"holes     {holes}")
    lines.append(f"area      {area:.6g} m^2")
    if stats is not None:
        lines.append(f"IoU       {stats.iou:.5f} (cells whose centre is inside vs the kept free cells)")
        lines.append(
            f"deviation {_metres(stats.max_vertex_deviation)} m largest vertex to cell boundary; "
            f"{_metres(stats.hausdorff)} m Hausdorff of the walls"
        )
        how = f"from cache (conversion took {stats.seconds:.3f} s)" if stats.cached else f"{stats.seconds:.3f} s"
        lines.append(f"time      {how}")
    return "\n".join(lines)


def _metres(v: float) -> str:
    # Rounding noise of the frame transform (1e-15 m) reads better as 0.
    return "0" if abs(v) < 1e-9 else f"{v:.3g}"


def _render(workspace, fmt: str, stats) -> str:
    from ..io.maps import to_fdml_scene, to_paper_text

    if fmt in ("txt", "fdml") and len(workspace.rings) != 1:
        hint = " (convert with --keep largest or --keep X,Y)" if stats is not None else ""
        raise InputError(
            f"{workspace.source}: {_FORMAT_NAMES[fmt]} holds one polygon, this map has {len(workspace.rings)}{hint}; "
            "use GeoJSON for several"
        )
    if fmt == "txt":
        return to_paper_text(workspace)
    if fmt == "fdml":
        return json.dumps(to_fdml_scene(workspace)) + "\n"
    props: dict = {"source": workspace.source}
    if stats is not None:
        s = stats.to_dict()
        for k in ("resolution", "tolerance", "min_area", "keep", "width", "height", "iou",
                  "max_vertex_deviation", "hausdorff", "dropped_holes", "dropped_regions"):
            props[k] = s[k]
    props["edges"] = workspace.n_edges
    props["holes"] = sum(len(p) - 1 for p in workspace.rings)
    props["area"] = float(workspace.geometry.area)
    feature = {"type": "Feature", "geometry": workspace.to_geojson(), "properties": props}
    return json.dumps(feature) + "\n"
