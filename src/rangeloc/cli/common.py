"""Argument types and helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
import math

from ..errors import InputError


def number(text: str) -> float:
    """A finite float (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def metres(text: str) -> float:
    """A finite length or coordinate within ``tolerance.MAX_COORDINATE`` (argparse type).

    Beyond it no answer would be within the solver's tolerances (and no map
    rangeloc reads reaches that far), so it is refused up front.
    """
    from .. import tolerance as tol

    value = number(text)
    if abs(value) > tol.MAX_COORDINATE:
        raise argparse.ArgumentTypeError(
            f"{text} m is beyond the {tol.MAX_COORDINATE:g} m the solver's tolerances hold for"
        )
    return value


def numbers(count: int | None = None, item=number):
    """Comma-separated finite floats, e.g. ``-0.1,0.05`` (argparse type); ``item`` parses each."""

    def parse(text: str) -> tuple[float, ...]:
        parts = [p for p in text.replace(" ", "").split(",")]
        if any(p == "" for p in parts):
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")
        values = tuple(item(p) for p in parts)
        if count is not None and len(values) != count:
            raise argparse.ArgumentTypeError(f"expected {count} comma-separated numbers, got {text!r}")
        return values

    return parse


def integer(minimum: int, too_small: str | None = None):
    """Whole numbers of at least ``minimum`` (argparse type); ``too_small`` words the refusal
    of a smaller one (default: "must be at least <minimum>"), the value follows it."""
    refusal = too_small or f"must be at least {minimum}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{refusal}, got {value}")
        return value

    return parse


def join_negative_values(argv: list[str]) -> list[str]:
    """Turn ``--t -0.1,0.05`` into ``--t=-0.1,0.05``.

    argparse reads a value that starts with ``-`` and is not a plain number
    (``-0.1,0.05``) as an option; every option of ours that takes such a
    value takes exactly one.
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        if a.startswith("--") and "=" not in a and len(nxt) > 1 and nxt[0] == "-" and (nxt[1].isdigit() or nxt[1] == "."):
            out.append(f"{a}={nxt}")
            i += 2
        else:
            out.append(a)
            i += 1
    return out


def require(condition: bool, message: str) -> None:
    if not condition:
        raise InputError(message)


# ----------------------------------------------------------------------
# rigs from the command line
def add_rig_arguments(parser: argparse.ArgumentParser, readings: bool) -> None:
    """The rig options shared by ``locate`` and ``simulate`` (degrees, metres).

    No second beam (no ``--alpha``, ``--rig``) is a single reading.
    """
    g = parser.add_argument_group("rig (degrees and metres)")
    g.add_argument("--alpha", type=number, metavar="DEG", help="turn (CCW) of beam 2 relative to beam 1 (none: a single reading)")
    g.add_argument("--t", type=numbers(2, metres), metavar="TX,TY", help="beam 2's origin in beam 1's frame (two-sensor rig)")
    g.add_argument("--alpha2", type=number, metavar="DEG", help="a third beam, turned a further DEG from beam 2 (same origin as beam 2)")
    g.add_argument("--rig", metavar="RIG", help="rig file (JSON or YAML) with any number of beams, instead of --alpha/--t/--alpha2")
    if readings:
        r = parser.add_argument_group("readings (metres)")
        r.add_argument("--d1", type=metres, help="reading of beam 1 (alone: a single reading, answered by regions)")
        r.add_argument("--d2", type=metres, help="reading of beam 2")
        r.add_argument("--d3", type=metres, help="reading of beam 3 (with --alpha2)")
        r.add_argument("--readings", type=numbers(item=metres), metavar="D1,D2,...", help="all readings, in beam order (with --rig)")


def rig_from_args(args: argparse.Namespace):
    """Build the :class:`~rangeloc.rig.Rig` the options describe (no second beam: :meth:`Rig.single`)."""
    import math

    from ..rig import Beam, Rig

    if args.rig is not None:
        if args.alpha is not None or args.t is not None or args.alpha2 is not None:
            raise InputError("--rig replaces --alpha, --t and --alpha2: give one or the other")
        from ..io import load_rig

        return load_rig(args.rig)
    if args.alpha is None:
        more = [name for name, v in (("--t", args.t), ("--alpha2", args.alpha2), ("--d2", getattr(args, "d2", None)),
                                     ("--d3", getattr(args, "d3", None))) if v is not None]
        readings = getattr(args, "readings", None)
        if more or (readings is not None and len(readings) != 1):  # one --readings value is a single reading too
            raise InputError("give the turn of beam 2 with --alpha DEG (or a rig file with --rig)")
        return Rig.single()
    t = args.t if args.t is not None else (0.0, 0.0)
    if math.fmod(args.alpha, 360.0) == 0.0 and t == (0.0, 0.0):
        raise InputError(
            f"--alpha {args.alpha:g} is a whole turn: without an offset --t both readings are the same ray"
        )
    beams = [Beam(), Beam(t, math.radians(args.alpha))]
    if args.alpha2 is not None:
        beams.append(Beam(t, math.radians(args.alpha + args.alpha2)))
    return Rig(tuple(beams))


def _beams(n: int) -> str:
    return f"{n} beam" + ("" if n == 1 else "s")


def readings_from_args(args: argparse.Namespace, n_beams: int) -> tuple[float, ...]:
    if args.readings is not None:
        if any(v is not None for v in (args.d1, args.d2, args.d3)):
            raise InputError("--readings replaces --d1/--d2/--d3: give one or the other")
        values = args.readings
    else:
        values = tuple(v for v in (args.d1, args.d2, args.d3) if v is not None)
        names = ["--d1", "--d2", "--d3"][:n_beams]
        missing = [n for n, v in zip(names, (args.d1, args.d2, args.d3)) if v is None]
        if n_beams > 3:
            raise InputError(f"the rig has {n_beams} beams: give all readings with --readings D1,D2,...")
        if missing:
            raise InputError(f"missing reading {', '.join(missing)} for a rig of {_beams(n_beams)}")
        if args.d3 is not None and n_beams < 3:
            raise InputError("--d3 needs a third beam (--alpha2 DEG)")
    if len(values) != n_beams:
        raise InputError(f"got {len(values)} readings for a rig of {_beams(n_beams)}")
    for k, v in enumerate(values):
        if not v > 0:
            raise InputError(f"reading d{k + 1} must be a positive distance in metres, got {v:g}")
    return tuple(values)


# ----------------------------------------------------------------------
# noise bounds from the command line
def add_noise_arguments(parser: argparse.ArgumentParser, knob: bool = True) -> None:
    """The bounded-noise options (metres, a fraction, degrees); with ``knob``, also ``--tightness`` and ``--tolerance``."""
    g = parser.add_argument_group("noise bounds (with any of them the answer is regions that hold every consistent pose)")
    g.add_argument("--noise", type=metres, metavar="ABS", help="absolute error bound of every reading, metres")
    g.add_argument("--noise-rel", type=number, metavar="FRACTION", help="error bound relative to the reading (e.g. 0.01 for 1 %%)")
    g.add_argument("--angle-noise", type=number, metavar="DEG",
                   help="direction error bound of beams 2.. relative to beam 1, degrees (none with a single reading)")
    if knob:
        g.add_argument(
            "--tightness", type=number, metavar="K", default=None,
            help="two or more readings with noise: chord error of a cell relative to its width "
            "(default 0.05; smaller: tighter and slower)",
        )
        g.add_argument("--tolerance", type=metres, metavar="T",
                       help="a single reading (--d1 alone): largest distance (metres) between an area's polygon and its "
                       "exact boundary (default 0.001)")


def noise_from_args(args: argparse.Namespace):
    """The :class:`~rangeloc.noise.Noise` the options describe, or None for exact readings."""
    from ..noise import Noise

    values = (args.noise, args.noise_rel, args.angle_noise)
    if all(v is None for v in values):
        return None
    return Noise(
        abs=args.noise if args.noise is not None else 0.0,
        rel=args.noise_rel if args.noise_rel is not None else 0.0,
        angle=math.radians(args.angle_noise) if args.angle_noise is not None else 0.0,
    )


def load_map(path: str):
    from ..io import load_workspace

    return load_workspace(path)


def format_table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(h), *(len(r[c]) for r in rows)) if rows else len(h) for c, h in enumerate(header)]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    for r in rows:
        out.append("  ".join(v.ljust(w) for v, w in zip(r, widths)))
    return "\n".join(out)


def regions_table(result) -> str:
    """The readable table of a bounded-noise result: one row per region.

    Two readings: edges, heading range, xy-area, cells.  Three or more: each
    cluster's least-squares pose and its extent ("give or take"): half the
    bounding box in cm and degrees.
    """
    rows = []
    K = len(result.query.rig)
    for n, reg in enumerate(result.loci):
        edges = ",".join(str(e) if e >= 0 else "*" for e in reg.edges)
        lo, hi = reg.theta
        if K >= 3 and reg.pose_fit is not None:
            x, y, th = reg.pose_fit
            b = reg.bbox
            ex, ey = 50 * (b[1, 0] - b[0, 0]), 50 * (b[1, 1] - b[0, 1])
            et = 0.5 * math.degrees(b[1, 2] - b[0, 2])
            rows.append([str(n), edges, f"({x:.4f}, {y:.4f})", f"{math.degrees(th):.3f}", f"+-{ex:.2f} / +-{ey:.2f}", f"+-{et:.3f}", str(len(reg.cells))])
        else:
            rows.append([str(n), edges, f"{math.degrees(lo):.3f} .. {math.degrees(hi):.3f}", f"{1e4 * reg.area:.4g}", str(len(reg.cells)), "yes" if reg.witness_pose is not None else "no"])
    if K >= 3:
        header = ["#", "edges", "position (m)", "theta (deg)", "extent x / y (cm)", "extent theta (deg)", "cells"]
    else:
        header = ["#", "edges", "theta (deg)", "area (cm^2)", "cells", "witness"]
    return format_table(rows, header)


def loci_table(result) -> str:
    """The readable table of a result: one row per locus."""
    import math

    loci = list(result.loci)
    if loci and all(l.kind == "area" for l in loci):  # one reading (with or without noise)
        rows = []
        for n, a in enumerate(loci):
            x, y, th = a.pose()
            holes = len(a.rings) - 1
            rows.append([str(n), "area", str(a.edges[0]), f"{a.area:.6g}", str(holes), f"{math.degrees(th):.4f}", f"({x:.6f}, {y:.6f})"])
        return format_table(rows, ["#", "kind", "edge", "area (m2)", "holes", "witness theta (deg)", "witness position (m)"])
    if result.query.noise is not None:
        return regions_table(result)
    rows = []
    for n, locus in enumerate(loci):
        edges = ",".join(str(e) for e in locus.edges)
        if locus.kind == "arc":
            theta = f"{math.degrees(locus.theta_lo):.4f} .. {math.degrees(locus.theta_hi):.4f}"
            rows.append([str(n), "arc", edges, theta, f"{locus.length:.6g}", ""])
        elif locus.kind == "segment":
            rows.append([str(n), "segment", edges, f"{math.degrees(locus.theta):.4f}", f"{locus.length:.6g}", ""])
        else:
            x, y, th = locus.pose()
            rows.append([str(n), "point", edges, f"{math.degrees(th):.4f}", "0", f"({x:.6f}, {y:.6f})"])
    header = ["#", "kind", "edges", "theta (deg)", "length (m)", "position (m)"]
    if not any(r[5] for r in rows):
        header = header[:5]
        rows = [r[:5] for r in rows]
    return format_table(rows, header)
