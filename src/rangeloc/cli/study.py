"""``rangeloc study``: localizability of a map for one or more rig designs.

Runs :func:`rangeloc.study.study` on local worker processes (default: one
per core, a ``dask.distributed.LocalCluster``), in this process
(``--serial``), or on a running Dask scheduler (``--dask tcp://HOST:PORT``),
and writes ``poses.parquet``, ``summary.json``, ``localizability.png`` and
(with ``--rigs``) ``ranking.csv`` / ``ranking.md`` into the output directory.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from contextlib import ExitStack

from ..errors import InputError
from .common import add_rig_arguments, format_table, integer, load_map, number, numbers, rig_from_args

#: Seconds to reach a Dask scheduler (and for its first worker) before giving up.
CONNECT_TIMEOUT = 5.0


def register(sub) -> None:
    p = sub.add_parser(
        "study",
        help="localizability study: where the map is ambiguous, which rig localizes best",
        description="Place the rig at every pose of a grid over free space (STEP metres, N headings), "
        "simulate its readings, locate, and record per pose the number of loci, their total length and "
        "whether the true pose was found. Writes poses.parquet, summary.json and localizability.png "
        "(and with --rigs a ranking of the designs) into --out DIR. Finished chunks are kept: "
        "an interrupted study resumes where it stopped.",
    )
    p.add_argument("map", metavar="MAP", help="map file (any format rangeloc reads)")
    add_rig_arguments(p, readings=False)
    p.add_argument("--rigs", metavar="RIGS.yaml", help="several named rigs to compare (a rig-set file), instead of --alpha/--rig")
    g = p.add_argument_group("grid")
    g.add_argument("--grid", type=number, required=True, metavar="STEP", help="grid step, metres")
    g.add_argument("--headings", type=integer(1), default=16, metavar="N", help="headings per position (default 16)")
    g.add_argument("--clearance", type=number, default=0.0, metavar="M", help="leave out positions nearer than M metres to a wall (e.g. the robot's radius)")
    g.add_argument("--noise", type=numbers(3), metavar="ABS,REL,DEG", help="bounded noise of the readings (metres, fraction, degrees): answers are regions, the ambiguity their area (m2)")
    x = p.add_argument_group("execution (default: one local worker process per core)")
    how = x.add_mutually_exclusive_group()
    how.add_argument("--dask", metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS (tcp://HOST:PORT)")
    how.add_argument("--workers", type=integer(1), metavar="N", help="N local worker processes")
    how.add_argument("--serial", action="store_true", help="run in this process")
    x.add_argument("--chunk", type=integer(1), metavar="POSES", help="poses per task (default: about 2 s of work)")
    x.add_argument("--no-progress", action="store_true", help="no progress bar")
    o = p.add_argument_group("output")
    o.add_argument("--out", default="rangeloc-study", metavar="DIR", help="output directory (default ./rangeloc-study)")
    o.add_argument("--no-plot", action="store_true", help="do not draw localizability.png")
    o.add_argument("--dpi", type=number, default=110, help="heat map resolution (default 110)")
    p.set_defaults(func=run)


def _rigs(args: argparse.Namespace):
    if args.rigs is not None:
        if args.alpha is not None or args.t is not None or args.alpha2 is not None or args.rig is not None:
            raise InputError("--rigs replaces --alpha, --t, --alpha2 and --rig: give one or the other")
        from ..io.rigsets import load_rig_set

        return load_rig_set(args.rigs)
    if args.rig is None and args.alpha is None:  # rig_from_args would make it a single reading
        raise InputError("give the turn of beam 2 with --alpha DEG (or a rig file with --rig, or rigs with --rigs)")
    rig = rig_from_args(args)
    if args.rig is not None:
        from pathlib import Path

        name = Path(args.rig).stem
    else:
        name = f"alpha {args.alpha:g}"
        if args.t is not None:
            name += f" t {args.t[0]:g},{args.t[1]:g}"
        if args.alpha2 is not None:
            name += f" alpha2 {args.alpha2:g}"
    return [(name, rig)]


def _noise(args: argparse.Namespace):
    if args.noise is None:
        return None
    from ..noise import Noise

    a, r, deg = args.noise
    return Noise(a, r, math.radians(deg))


def _connect(address: str):
    """A client of the scheduler at ``address`` with at least one worker, or a one-line InputError."""
    from dask.distributed import Client

    try:
        client = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except (OSError, ValueError, TypeError) as exc:
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"cannot reach the Dask scheduler at {address} within {CONNECT_TIMEOUT:g} s: {detail}") from None
    try:
        client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError):
        client.close()
        raise InputError(f"the Dask scheduler at {address} has no worker (waited {CONNECT_TIMEOUT:g} s)") from None
    return client


def _check_workers(client, where: str) -> None:
    """Every worker imports rangeloc, of this version (also loads the kernels there before the first task)."""
    from .. import __version__
    from ..study import worker_version

    try:
        versions = client.run(worker_version)
    except ImportError as exc:
        raise InputError(f"the Dask workers {where} cannot import rangeloc ({exc}): install it there") from None
    bad = {w: v for w, v in versions.items() if v != __version__}
    if bad:
        w, v = next(iter(bad.items()))
        raise InputError(f"the Dask worker {w} {where} runs rangeloc {v}, this client {__version__}: install the same version")


def run(args: argparse.Namespace) -> int:
    from ..study import check_noise, check_output, percent, pose_grid, rank, study, write_ranking

    rigs = _rigs(args)
    noise = check_noise(_noise(args))
    if not math.isfinite(args.grid) or args.grid <= 0:
        raise InputError(f"--grid must be a positive step in metres, got {args.grid:g}")
    workspace = load_map(args.map)
    # Bad grids and an output directory holding another study fail before any worker starts.
    grid = pose_grid(workspace, args.grid, args.headings, args.clearance)
    check_output(args.out, workspace, rigs, grid.step, grid.headings, noise, args.chunk, args.clearance)
    print(
        f"{workspace.source}: {workspace.n_edges} edges; grid {grid.step:g} m x {grid.headings} headings: "
        f"{len(grid.positions):,} positions, {grid.n_poses:,} poses per rig; {len(rigs)} rig{'s' if len(rigs) != 1 else ''}",
        flush=True,
    )
    with ExitStack() as stack:
        client, where = None, "in this process"
        if args.dask is not None:
            client = stack.enter_context(_connect(args.dask))
            where = f"at {args.dask}"
            _check_workers(client, where)
        elif not args.serial:
            from dask.distributed import Client

            from ..study import local_cluster

            n = args.workers or os.cpu_count() or 1
            cluster = stack.enter_context(local_cluster(n))
            client = stack.enter_context(Client(cluster, set_as_default=False))
            where = f"on {n} local worker process{'es' if n != 1 else ''}"
            _check_workers(client, where)
        result = study(
            workspace, rigs, grid.step, grid.headings, noise, client, clearance=args.clearance,
            out=args.out, chunk=args.chunk, progress=not args.no_progress,
        )
    rate = result.computed * result.chunk / result.wall_seconds if result.computed and result.wall_seconds > 0 else 0.0
    print(
        f"{result.chunks} chunks of {result.chunk} poses: {result.computed} computed {where}"
        + (f" in {result.wall_seconds:.1f} s (about {rate:,.0f} poses/s)" if result.computed else "")
        + (f", {result.reused} reused from {args.out}" if result.reused else "")
    )
    rows = []
    for r in result.summary["rigs"]:
        a = r["ambiguity"]
        rows.append(
            [
                r["name"], str(len(r["beams"])), f"{a['unit']}",
                "-" if a["median"] is None else f"{a['median']:.4g}", "-" if a["p95"] is None else f"{a['p95']:.4g}",
                percent(r["uniquely_localized"]),
                str(r["poses"]), str(r["skipped"]), str(r["not_found"]),
            ]
        )
    print(format_table(rows, ["rig", "beams", "ambiguity", "median", "p95", "uniquely localized", "poses", "skipped", "not found"]))
    written = ["poses.parquet", "summary.json"]
    if args.rigs is not None:
        from ..study import ranking_cells, RANKING_HEADER

        ranking = rank(result.summary)
        print("\nranking (by median ambiguity, then p95, then uniquely localized; per beam count):")
        print(format_table(ranking_cells(ranking), RANKING_HEADER))
        write_ranking(ranking, args.out)
        written += ["ranking.csv", "ranking.md"]
    if not args.no_plot:
        from pathlib import Path

        from ..plot_study import plot_localizability

        plot_localizability(workspace, result, Path(args.out) / "localizability.png", dpi=args.dpi)
        written.append("localizability.png")
    print(f"written to {args.out}/: {', '.join(written)}")
    if result.not_found:
        first = next(r for r in result.summary["rigs"] if r["not_found"])
        x, y, th = first["not_found_poses"][0]
        print(
            f"rangeloc: self-check FAILED: {result.not_found} true poses are on no returned locus "
            f"(first: rig {first['name']!r} at x={x:.6g}, y={y:.6g}, theta={math.degrees(th):.6g} deg); "
            "see summary.json",
            file=sys.stderr,
        )
        return 1
    return 0
