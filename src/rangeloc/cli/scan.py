"""``rangeloc scan``: the global pose of one laser scan."""

from __future__ import annotations

import argparse
import json
import math
import sys

from .common import format_table, integer, load_map, number


def _fraction(text: str) -> float:
    value = number(text)
    if not 0.0 <= value < 0.9:
        raise argparse.ArgumentTypeError(f"an outlier fraction must lie in [0, 0.9), got {text!r}")
    return value


def register(sub) -> None:
    p = sub.add_parser(
        "scan",
        help="localize one laser scan globally (the kidnapped robot)",
        description="Find the poses of the scan frame (origin and the direction of angle 0) in MAP that explain one "
        "laser scan (sensor_msgs/LaserScan: YAML as ros2 topic echo prints it, JSON, or a message of a ROS 1/2 bag). "
        "Prints a table of hypotheses, best first; --json writes the rangeloc-poses/1 JSON.",
    )
    p.add_argument("map", metavar="MAP", help="map file: GeoJSON, FDML scene JSON, paper .txt, .poly, ROS .yaml")
    src = p.add_argument_group("the scan (one of)")
    src.add_argument("--scan", metavar="FILE", help="a scan as YAML (ros2 topic echo --once /scan) or JSON")
    src.add_argument("--bag", metavar="BAG", help="a ROS 1 .bag file or a ROS 2 bag directory")
    src.add_argument("--topic", default="/scan", help="the bag's LaserScan topic (default /scan)")
    src.add_argument("--index", type=integer(0, "a message index counts from 0"), default=0, metavar="K", help="message K of the topic, from 0 (default 0)")
    g = p.add_argument_group("model")
    g.add_argument("--noise", type=number, metavar="ABS", help="range error bound, metres (without noise bounds: exact ranges)")
    g.add_argument("--noise-rel", type=number, metavar="FRACTION", help="range error bound relative to the range")
    g.add_argument("--outliers", type=_fraction, default=0.1, metavar="FRACTION",
                   help="fraction of returning beams that may be outliers (default 0.1)")
    g.add_argument("--top", type=integer(1), default=5, metavar="N", help="hypotheses reported, at most (default 5)")
    g.add_argument("--seed", type=int, default=0, help="seed of the triples drawn (default 0)")
    out = p.add_argument_group("output")
    out.add_argument("--json", metavar="PATH", help="write the rangeloc-poses/1 JSON to PATH ('-' for stdout)")
    out.add_argument("--plot", metavar="FILE", help="draw the map, the best hypothesis' beams and the regions (.png, .svg, .pdf)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..noise import Noise
    from ..scan import localize_scan

    if (args.scan is None) == (args.bag is None):
        raise InputError("give the scan with --scan FILE or --bag BAG (one of them)")
    noise = None
    if args.noise is not None or args.noise_rel is not None:
        noise = Noise(abs=args.noise or 0.0, rel=args.noise_rel or 0.0)
    if args.scan is not None:
        from ..io.scans import load_scan

        scan = load_scan(args.scan)
    else:
        from ..io.scans import load_bag_scan

        scan = load_bag_scan(args.bag, args.topic, args.index)
    workspace = load_map(args.map)
    result = localize_scan(workspace, scan, noise=noise, outliers=args.outliers, top=args.top, rng=args.seed)
    table_out = sys.stderr if args.json == "-" else sys.stdout
    s = result.stats
    print(
        f"{workspace.source}: {workspace.n_edges} edges; scan of {s['beams']} beams, {s['returns']} returns"
        + (f"; noise +-({noise.abs:g} m + {noise.rel:g} r)" if noise else "; exact ranges")
        + f"; outliers <= {args.outliers:g}; {s['triples']} triples, {len(result.hypotheses)} hypotheses"
        + f" in {1000 * s['seconds']['total']:.0f} ms",
        file=table_out,
    )
    rows = []
    for k, h in enumerate(result.hypotheses):
        x, y, th = h.pose
        region = "-"
        if h.region is not None:
            region = f"{h.region.area:.3g} m2, {len(h.region.cells)} cells"
        rows.append([str(k + 1), f"{x:.4f}", f"{y:.4f}", f"{math.degrees(th):.3f}", f"{h.inliers}/{h.beams}",
                     f"{h.rms:.3g}", region])
    if rows:
        print(format_table(rows, ["#", "x (m)", "y (m)", "theta (deg)", "inliers", "rms (m)", "region"]), file=table_out)
    if not result.hypotheses:
        print("no pose of the map explains the scan", file=table_out)
    elif result.ambiguous > 1:
        print(f"ambiguous: {result.ambiguous} hypotheses are equally supported (the map does not tell them apart "
              "from this scan)", file=table_out)
    if args.json:
        text = json.dumps(result.to_json(), indent=1, allow_nan=False)
        if args.json == "-":
            print(text)
        else:
            with open(args.json, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")
    if args.plot:
        from ..plot import plot_scan

        plot_scan(workspace, scan, result, args.plot)
        print(f"figure written to {args.plot}", file=table_out)
    return 0
