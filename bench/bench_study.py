"""Throughput of localizability studies: serial, local worker processes, a Dask cluster.

Usage::

    python bench/bench_study.py                       # turtlebot3_world, 0.1 m, 8 headings, 2 workers
    python bench/bench_study.py --grid 0.2 --rounds 1 --map /path/to/map.yaml

Each round runs the same study (one rotating rig, alpha 90 degrees, fixed
chunk size) three ways, interleaved so that a change of the machine's load
shows in every mode:

* ``serial``: :func:`rangeloc.study.study` in this process (what
  ``rangeloc study --serial`` does: the solver's kernels on up to two
  threads);
* ``serial-1``: the same with one kernel thread (one core's rate);
* ``processes``: on a ``LocalCluster`` of worker processes started in this
  process (what ``rangeloc study --workers N`` does);
* ``cluster``: on a ``LocalCluster`` on 127.0.0.1 reached by its TCP address
  with a separate ``Client`` (what ``rangeloc study --dask ADDRESS`` does).

Cluster start-up (processes spawned, rangeloc imported, kernels loaded) is
timed apart from the study.  Per mode the table gives the wall time, poses per
second, the speed-up over serial, and the overhead: the workers' time not
spent in the tasks' own work, ``(workers * wall - sum(work)) / sum(work)``
(scheduling, transfers, the tail of the last chunks).  A last line times
empty tasks that take the scattered map (the pure per-task round trip).

Targets (2-core machine, 2 workers): speed-up >= 1.7, overhead < 5 %.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from rangeloc import Rig, solver  # noqa: E402
from rangeloc.io.maps import load_workspace  # noqa: E402
from rangeloc.study import local_cluster, pose_grid, study  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MAP = ROOT.parent / "shared" / "maps" / "ros" / "turtlebot3_world.yaml"


def _touch(workspace) -> int:
    """An empty task on the scattered map (the per-task round trip)."""
    return workspace.n_edges


def _cluster(workers: int):
    return local_cluster(workers)


def _warm(client, ws, rig, step, headings, chunk) -> None:
    """One small study: every worker imports rangeloc and loads its kernels before timing."""
    study(ws, rig, step * 4, headings, client=client, chunk=max(4, chunk // 50))


def _run(label, ws, rig, step, headings, chunk, client, workers):
    threads = solver.THREADS
    if label == "serial-1":
        solver.THREADS = 1
    try:
        r = study(ws, rig, step, headings, client=client, chunk=chunk)
    finally:
        solver.THREADS = threads
    poses = r.table.num_rows
    overhead = (workers * r.wall_seconds - r.work_seconds) / r.work_seconds
    return {"mode": label, "workers": workers, "poses": poses, "tasks": r.computed, "wall": r.wall_seconds,
            "work": r.work_seconds, "rate": poses / r.wall_seconds, "overhead": overhead, "table": r.table}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default=str(DEFAULT_MAP))
    ap.add_argument("--grid", type=float, default=0.1, help="grid step, metres (default 0.1)")
    ap.add_argument("--headings", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk", type=int, default=1000, help="poses per task (default 1000)")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()

    from dask.distributed import Client

    ws = load_workspace(args.map)
    rig = Rig.rotating(math.radians(90))
    grid = pose_grid(ws, args.grid, args.headings)
    print(f"{ws.source}: {ws.n_edges} edges; grid {args.grid:g} m x {args.headings} headings = {grid.n_poses:,} poses; "
          f"chunk {args.chunk}; {args.workers} workers; cpu count {os.cpu_count()}")
    print(f"load average at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")

    t0 = time.perf_counter()
    processes = _cluster(args.workers)
    proc_client = Client(processes, set_as_default=False)
    _warm(proc_client, ws, rig, args.grid, args.headings, args.chunk)
    start_proc = time.perf_counter() - t0
    t0 = time.perf_counter()
    external = _cluster(args.workers)
    ext_client = Client(external.scheduler_address, timeout=10, set_as_default=False)
    _warm(ext_client, ws, rig, args.grid, args.headings, args.chunk)
    start_ext = time.perf_counter() - t0
    study(ws, rig, args.grid * 4, args.headings, chunk=args.chunk)  # this process's kernels too

    results = []
    reference = None
    for k in range(args.rounds):
        modes = (("serial", None, 1), ("serial-1", None, 1), ("processes", proc_client, args.workers), ("cluster", ext_client, args.workers))
        for label, client, workers in modes:
            res = _run(label, ws, rig, args.grid, args.headings, args.chunk, client, workers)
            if reference is None:
                reference = res["table"]
            elif not res["table"].equals(reference):
                raise SystemExit(f"round {k + 1}, {label}: the table differs from the serial one")
            del res["table"]
            res["round"] = k + 1
            results.append(res)
            print(f"  round {res['round']} {label:9s} {res['wall']:7.2f} s  {res['rate']:7.0f} poses/s  "
                  f"overhead {100 * res['overhead']:5.1f} %  (load {os.getloadavg()[0]:.2f})", flush=True)

    # Empty tasks on the scattered map: the round trip of one task.
    ws_future = ext_client.scatter(ws, broadcast=True, hash=False)
    ext_client.gather([ext_client.submit(_touch, ws_future, pure=False) for _ in range(20)])
    n = 400
    t0 = time.perf_counter()
    ext_client.gather([ext_client.submit(_touch, ws_future, pure=False) for _ in range(n)])
    per_task = (time.perf_counter() - t0) * args.workers / n

    serial = statistics.median(r["rate"] for r in results if r["mode"] == "serial")
    one = statistics.median(r["rate"] for r in results if r["mode"] == "serial-1")
    print()
    print("| mode | workers | poses | tasks | wall s (median) | poses/s | speed-up | vs one thread | overhead |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for mode in ("serial", "serial-1", "processes", "cluster"):
        rs = [r for r in results if r["mode"] == mode]
        rate = statistics.median(r["rate"] for r in rs)
        wall = statistics.median(r["wall"] for r in rs)
        over = statistics.median(r["overhead"] for r in rs)
        print(f"| {mode} | {rs[0]['workers']} | {rs[0]['poses']:,} | {rs[0]['tasks']} | {wall:.2f} | {rate:,.0f} | "
              f"{rate / serial:.2f} | {rate / one:.2f} | {100 * over:.1f} % |")
    work_per_task = statistics.median(r["work"] / r["tasks"] for r in results if r["mode"] in ("processes", "cluster"))
    print()
    print(f"cluster start-up and warm-up: {start_proc:.1f} s (processes), {start_ext:.1f} s (cluster by address)")
    print(f"empty task on the scattered map: {1000 * per_task:.1f} ms of a worker's time per task "
          f"({100 * per_task / work_per_task:.2f} % of a task's {work_per_task:.2f} s of work)")
    print(f"load average at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    for c in (proc_client, ext_client):
        c.close()
    processes.close()
    external.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
