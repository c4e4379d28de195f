"""``rangeloc locate``: every pose consistent with the readings."""

from __future__ import annotations

import argparse
import json
import math
import sys

from ..errors import InputError
from .common import add_noise_arguments, add_rig_arguments, load_map, loci_table, noise_from_args, numbers, readings_from_args, rig_from_args


def register(sub) -> None:
    p = sub.add_parser(
        "locate",
        help="find every pose consistent with the readings",
        description="Find every pose (x, y, theta) of the rig in MAP that explains the readings. "
        "Prints a table of loci; --json writes the rangeloc-loci/1 JSON. A single reading (--d1 alone) "
        "gives the regions of possible positions (areas).",
    )
    p.add_argument("map", metavar="MAP", help="map file: GeoJSON, FDML scene JSON, paper .txt, .poly, ROS .yaml")
    add_rig_arguments(p, readings=True)
    add_noise_arguments(p)
    out = p.add_argument_group("output")
    out.add_argument("--json", metavar="PATH", help="write the rangeloc-loci/1 JSON to PATH ('-' for stdout)")
    out.add_argument("--geojson", metavar="PATH", help="write the loci as GeoJSON features")
    out.add_argument("--plot", metavar="FILE", help="draw the map, loci and witnesses (.png, .svg or .pdf)")
    out.add_argument("--dpi", type=int, default=150, help="figure resolution (default 150)")
    out.add_argument("--size", type=numbers(2), default=(7.0, 7.0), metavar="W,H", help="figure size in inches (default 7,7)")
    p.set_defaults(func=run)


def _noun(n: int, singular: str) -> str:
    """``singular`` for one, its plural otherwise (loci: the Latin plural of locus)."""
    if n == 1:
        return singular
    return "loci" if singular == "locus" else singular + "s"


def run(args: argparse.Namespace) -> int:
    from .. import conditioning
    from ..solver import locate

    rig = rig_from_args(args)
    readings = readings_from_args(args, len(rig))
    noise = noise_from_args(args)
    single = len(rig) == 1
    if single and args.tightness is not None:
        raise InputError("--tightness applies to two or more readings with noise; a single reading's area takes --tolerance")
    if single and args.angle_noise is not None:
        raise InputError("--angle-noise bounds the directions of beams 2.. relative to beam 1: a single reading (--d1 alone) has none")
    if not single and args.tolerance is not None:
        raise InputError("--tolerance applies to a single reading (--d1 alone) only; two or more readings with noise take --tightness")
    if args.tolerance is not None and not args.tolerance > 0:
        raise InputError(f"--tolerance must be a positive distance in metres, got {args.tolerance:g}")
    workspace = load_map(args.map)
    options = {} if args.tightness is None else {"tightness": args.tightness}
    if args.tolerance is not None:
        options["tolerance"] = args.tolerance
    result = locate(workspace, rig, readings, noise=noise, **options)
    caution = conditioning.warning(result.stats["conditioning"]) if "conditioning" in result.stats else None
    if caution:  # one line, not an error: the answer stands, with the accuracy it says
        print(f"rangeloc: warning: {caution}", file=sys.stderr)
    # With the JSON on stdout the table goes to stderr, so stdout stays parseable.
    table_out = sys.stderr if args.json == "-" else sys.stdout
    s = result.stats
    print(
        f"{workspace.source}: {workspace.n_edges} edges; readings "
        + ", ".join(f"d{k + 1}={d:g}" for k, d in enumerate(readings))
        + (f" ± {noise.bound(readings[0]):g} m" if noise and single else "")
        + (f"; noise +-({noise.abs:g} m + {noise.rel:g} d), angle +-{math.degrees(noise.angle):g} deg" if noise and not single else "")
        + f"; {len(result.loci)} {_noun(len(result.loci), 'area' if single else 'region' if noise else 'locus')} in {1000 * s['seconds']:.1f} ms",
        file=table_out,
    )
    if noise is not None and s.get("coarse"):
        print("rangeloc: note: the refinement budget ran out; the regions are sound but coarser", file=sys.stderr)
    if result.loci:
        print(loci_table(result), file=table_out)
    if args.json:
        text = result.dumps(indent=1).decode()  # json.dumps(result.to_json(), indent=1), written from the columns
        if args.json == "-":
            print(text)
        else:
            with open(args.json, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")
    if args.geojson:
        from ..io.export import result_to_geojson

        with open(args.geojson, "w", encoding="utf-8") as fh:
            json.dump(result_to_geojson(result), fh, indent=1)
    if args.plot:
        from ..plot import plot_result

        plot_result(workspace, result, args.plot, dpi=args.dpi, size=tuple(args.size))
        print(f"figure written to {args.plot}", file=table_out)
    return 0
