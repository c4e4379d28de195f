"""The viewer under load: 64 concurrent clients on loopback for a few seconds.

Starts the real ``rangeloc view`` (its own process, 127.0.0.1, a free port)
and drives it with the clients of ``bench/load_viewer.py``: valid and invalid
bodies, slow clients, oversize bodies, simulate calls.  Bounded: at most 640
requests and 6 seconds of driving.  The server must stay up, answer only the
documented statuses (no 503 either: 64 clients never exceed the queue bound
of 64 pending solver calls), give every valid query an answer with loci, and
keep its memory flat.  Speed is measured by the benchmark script, not here.
"""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import load_viewer as L  # noqa: E402

from rangeloc.viewer import Limits  # noqa: E402

CLIENTS = 64


@pytest.fixture(scope="module")
def turtlebot(maps_dir):
    return maps_dir / "ros" / "turtlebot3_world.yaml"


def test_64_clients_mixed_bodies(turtlebot):
    assert CLIENTS <= Limits().max_pending  # the documented queue bound covers them
    queries = L.valid_queries(turtlebot, 64, seed=1)
    proc, port = L.start_server(turtlebot)
    try:
        info = L.map_limits(port)
        L.warm_up(port, queries, 4)
        fig = asyncio.run(L.drive(port, proc.pid, queries, info["scale"], info["limits"]["max_body_bytes"],
                                  CLIENTS, requests=640, seconds=6.0, mix=dict(L.DEFAULT_MIX), seed=1))
        assert proc.poll() is None, "the server died under load"
        L.warm_up(port, queries, 2)  # and still answers afterwards
    finally:
        stderr = L.stop_server(proc)
    assert not fig["problems"], fig["problems"][:5]
    assert fig["busy_503"] == 0, fig["statuses"]
    assert fig["valid_answers"] > 0
    seen = {k.split()[0] for k in fig["statuses"]}
    assert {"valid", "invalid", "oversize"} <= seen, fig["statuses"]
    assert "Traceback" not in stderr, stderr
    m = fig["memory_mib"]
    assert m["end"] - m["start"] < 64, m  # flat: no growth with the number of requests
