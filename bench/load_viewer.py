"""Load and soak test of the viewer (``rangeloc view``) on loopback.

Usage::

    python bench/load_viewer.py                                   # turtlebot3_world, 64 clients, 20 s
    python bench/load_viewer.py --seconds 600 --requests 200000   # a soak run
    python bench/load_viewer.py --map map.geojson --clients 128 --mix valid=1

It starts ``rangeloc view MAP --host 127.0.0.1 --port 0`` in a child process
(its own interpreter, so that the clients do not share its GIL), then drives
it with ``--clients`` concurrent clients over HTTP/1.1 keep-alive
connections, each sending requests back to back (no think time) until its
share of ``--requests`` is sent or ``--seconds`` have passed, whichever comes
first: every loop is bounded in count and time and the run stops by itself.
Only 127.0.0.1 is ever contacted.

The mix (``--mix kind=weight,...``, default ``valid=16,invalid=4,slow=1,oversize=1,simulate=2``):

* ``valid``: ``POST /api/locate`` with readings simulated at a random free
  pose (so at least one locus must come back), alpha random;
* ``invalid``: bodies the API must refuse with 422 (negative, string or
  missing readings, unknown fields, broken or deeply nested JSON, readings
  longer than the map allows) or 415 (not JSON);
* ``slow``: a valid locate body sent in three pieces 0.2 s apart;
* ``oversize``: a body over the server's limit, declared (Content-Length) or
  chunked without a length: 413;
* ``simulate``: ``POST /api/simulate`` at a random pose.

Reported: answers per second (valid 200 answers of ``/api/locate``), p50 /
p99 / max latency of those, the count of each status per kind, unexpected
statuses or broken answers, and the server's resident memory (after warm-up,
at half time, at the end, peak).  Documented statuses: 200, 413, 415, 422,
503 (more than the queue bound of pending solver calls), 504 (time limit).
Exit status 1 when the server died, answered an undocumented status or a
broken answer.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import queue
import random
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MAP = ROOT.parent / "shared" / "maps" / "ros" / "turtlebot3_world.yaml"
DEFAULT_MIX = {"valid": 16, "invalid": 4, "slow": 1, "oversize": 1, "simulate": 2}
#: Statuses the API documents; anything else is a failure.
DOCUMENTED = {200, 413, 415, 422, 503, 504}
#: What each kind may legitimately get (503/504 aside, which any solver call may get).
EXPECTED = {"valid": {200}, "slow": {200}, "simulate": {200}, "invalid": {415, 422}, "oversize": {413}}
HOST = "127.0.0.1"

try:  # the clients parse every answer: with the stdlib's parser they would need a core of their own
    from orjson import loads
except ImportError:  # pragma: no cover
    from json import loads


# ----------------------------------------------------------------------
# the server
def start_server(map_path: str | Path, extra: list[str] = (), timeout: float = 180.0) -> tuple[subprocess.Popen, int]:
    """``rangeloc view MAP`` on 127.0.0.1 and a free port: (process, port)."""
    cmd = [sys.executable, "-m", "rangeloc", "view", str(map_path), "--host", HOST, "--port", "0", *extra]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    lines: "queue.Queue[str]" = queue.Queue()

    def pump():  # the server's stdout, line by line, until it closes
        for line in proc.stdout:
            lines.put(line)

    threading.Thread(target=pump, daemon=True).start()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.2)
        except queue.Empty:
            if proc.poll() is not None:
                raise RuntimeError(f"the viewer exited with {proc.returncode}: {proc.stderr.read()}") from None
            continue
        if "serving at http://" in line:
            url = line.split("serving at ", 1)[1].split()[0]
            port = int(url.rstrip("/").rsplit(":", 1)[1])
            # The socket is bound before uvicorn listens on it: wait until it accepts.
            while time.monotonic() < deadline and proc.poll() is None:
                try:
                    socket.create_connection((HOST, port), timeout=1.0).close()
                    return proc, port
                except OSError:
                    time.sleep(0.05)
            break
    proc.kill()
    raise RuntimeError("the viewer did not start in time")


def stop_server(proc: subprocess.Popen) -> str:
    """Stop the server (SIGINT, then kill), return its stderr."""
    import signal

    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return proc.stderr.read() if proc.stderr else ""


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far, seconds (Linux /proc)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def rss_mib(pid: int) -> float:
    """Resident memory of a process, MiB (Linux /proc)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


# ----------------------------------------------------------------------
# request bodies
def valid_queries(map_path: str | Path, n: int, seed: int) -> list[dict]:
    """``n`` locate bodies with readings simulated at random free poses (degrees, metres)."""
    from rangeloc import Rig, load_workspace, simulate

    ws = load_workspace(map_path)
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = ws.bounds
    out = []
    while len(out) < n:
        p = rng.uniform([x0, y0], [x1, y1])
        if not ws.contains(p):
            continue
        alpha = float(rng.uniform(-179, 179))
        if abs(alpha) < 1:
            continue
        theta = float(rng.uniform(0, 2 * math.pi))
        d = simulate(ws, Rig.rotating(math.radians(alpha)), (p[0], p[1], theta))
        out.append({"d1": float(d[0]), "alpha": alpha, "d2": float(d[1]),
                    "_pose": [float(p[0]), float(p[1]), math.degrees(theta)]})
    return out


def invalid_bodies(scale: float) -> list[tuple[bytes, str]]:
    """(body, content type) pairs the API must refuse (422, or 415 for the non-JSON ones)."""
    j = "application/json"
    cases = [
        ({"d1": -1.0, "alpha": 45, "d2": 1.0}, j),
        ({"d1": "1", "alpha": 45, "d2": 1.0}, j),
        ({"d1": True, "alpha": 45, "d2": 1.0}, j),
        ({"alpha": 45}, j),
        ({"d1": 1.0, "alpha": 45, "d2": 1.0, "alpa": 3}, j),
        ({"d1": 1.0, "alpha": 45, "d2": 40 * scale}, j),
        ({"d1": 1.0, "alpha": 1e300, "d2": 1.0}, j),
        ({"beams": [{"origin": [0, 0], "angle_deg": 0}] * 40, "readings": [1.0] * 40}, j),
        ([1, 2, 3], j),
        ({"d1": 1.0, "alpha": 45, "d2": 1.0}, "text/plain"),
    ]
    out = [(json.dumps(b).encode(), ct) for b, ct in cases]
    out += [(b'{"d1": 1, "alpha": ', j), (b"", j), (b"\xff\xfe", j), (b"[" * 4000 + b"]" * 4000, j),
            (b'{"d1": 1e999, "alpha": 45, "d2": 1}', j), (b'{"d1": NaN, "alpha": 45, "d2": 1}', j)]
    return out


# ----------------------------------------------------------------------
# the clients
@dataclass
class Tally:
    """What the clients saw."""

    statuses: dict = field(default_factory=dict)  # (kind, status) -> count
    latencies: list = field(default_factory=list)  # seconds, valid 200 answers of /api/locate
    problems: list = field(default_factory=list)
    sent: int = 0

    def count(self, kind: str, status: int) -> None:
        self.statuses[(kind, status)] = self.statuses.get((kind, status), 0) + 1


class Connection:
    """One keep-alive HTTP/1.1 connection (minimal: the server is ours and known)."""

    def __init__(self, port: int):
        self.port = port
        self.reader = self.writer = None

    async def open(self) -> None:
        self.reader, self.writer = await asyncio.open_connection(HOST, self.port)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.reader = self.writer = None

    async def request(self, method: str, path: str, body: bytes = b"", ctype: str = "application/json",
                      pieces: int = 1, pause: float = 0.0, chunked: bool = False) -> tuple[int, bytes]:
        if self.writer is None:
            await self.open()
        head = f"{method} {path} HTTP/1.1\r\nHost: {HOST}:{self.port}\r\n"
        if method == "POST":
            head += f"Content-Type: {ctype}\r\n"
            head += "Transfer-Encoding: chunked\r\n" if chunked else f"Content-Length: {len(body)}\r\n"
        self.writer.write((head + "\r\n").encode())
        try:
            if chunked:
                step = 4096
                for k in range(0, len(body), step):
                    part = body[k : k + step]
                    self.writer.write(f"{len(part):x}\r\n".encode() + part + b"\r\n")
                    await self.writer.drain()
                self.writer.write(b"0\r\n\r\n")
            else:
                step = max(1, math.ceil(len(body) / pieces))
                for k in range(0, max(len(body), 1), step):
                    self.writer.write(body[k : k + step])
                    if pause and k + step < len(body):
                        await self.writer.drain()
                        await asyncio.sleep(pause)
            await self.writer.drain()
        except (ConnectionError, OSError):
            pass  # the server may answer (413) and close before the whole body is sent
        status_line = await self.reader.readline()
        if not status_line:
            raise ConnectionError("connection closed before a response")
        status = int(status_line.split()[1])
        length, close = 0, False
        while True:
            line = await self.reader.readline()
            if line in (b"\r\n", b"\n", b""):
                break
            name, _, value = line.decode("latin-1").partition(":")
            name = name.strip().lower()
            if name == "content-length":
                length = int(value.strip())
            elif name == "connection" and value.strip().lower() == "close":
                close = True
        data = await self.reader.readexactly(length) if length else b""
        if close:
            self.close()
        return status, data


def _is_answer(data: bytes) -> bool:
    """Whether ``data`` is a rangeloc-loci/1 document with at least one locus.

    (Parsed and dropped at once: 64 clients each holding a parsed answer of
    thousands of objects would keep the garbage collector busy for nothing.)
    """
    try:
        doc = loads(data)
        return doc.get("format") == "rangeloc-loci/1" and len(doc["loci"]) >= 1
    except (ValueError, KeyError, TypeError, AttributeError):
        return False


async def client(port: int, kinds: list[str], weights: list[float], queries: list[dict], bad: list, scale: float,
                 max_body: int, n_requests: int, deadline: float, tally: Tally, seed: int) -> None:
    rnd = random.Random(seed)
    conn = Connection(port)
    try:
        for _ in range(n_requests):
            if time.monotonic() >= deadline:
                break
            kind = rnd.choices(kinds, weights)[0]
            q = rnd.choice(queries)
            body = json.dumps({k: v for k, v in q.items() if not k.startswith("_")}).encode()
            path, ctype, opts = "/api/locate", "application/json", {}
            if kind == "invalid":
                body, ctype = rnd.choice(bad)
            elif kind == "slow":
                opts = {"pieces": 3, "pause": 0.2}
            elif kind == "oversize":
                body = b'{"d1": 1, "alpha": 45, "d2": 1, "pad": "' + b"x" * (max_body + 1024) + b'"}'
                opts = {"chunked": rnd.random() < 0.5}
            elif kind == "simulate":
                path = "/api/simulate"
                body = json.dumps({"alpha": q["alpha"], "pose": q["_pose"]}).encode()
            t0 = time.perf_counter()
            tally.sent += 1
            for attempt in range(2):
                try:
                    status, data = await asyncio.wait_for(conn.request("POST", path, body, ctype, **opts), 60.0)
                    break
                except (ConnectionError, OSError, asyncio.IncompleteReadError, asyncio.TimeoutError) as exc:
                    conn.close()
                    if attempt == 1:
                        tally.problems.append(f"{kind}: no response ({type(exc).__name__}: {exc})")
                        status, data = None, b""
            if status is None:
                continue
            elapsed = time.perf_counter() - t0
            tally.count(kind, status)
            if status not in DOCUMENTED:
                tally.problems.append(f"{kind}: undocumented status {status}: {data[:200]!r}")
            elif status not in EXPECTED[kind] | {503, 504}:
                tally.problems.append(f"{kind}: status {status}, expected {sorted(EXPECTED[kind])}: {data[:200]!r}")
            if status == 200 and path == "/api/locate":
                if not _is_answer(data):
                    tally.problems.append(f"{kind}: broken answer {data[:200]!r}")
                elif kind == "valid":
                    tally.latencies.append(elapsed)
            elif status != 200:
                try:
                    assert "error" in loads(data)
                except (ValueError, AssertionError, TypeError):
                    tally.problems.append(f"{kind}: status {status} without a JSON error: {data[:200]!r}")
    finally:
        conn.close()


async def drive(port: int, pid: int, queries: list[dict], scale: float, max_body: int, clients: int, requests: int,
                seconds: float, mix: dict, seed: int = 0) -> dict:
    """Run the clients against the server on ``port`` (process ``pid``); the figures as a dict."""
    tally = Tally()
    kinds = [k for k in mix if mix[k] > 0]
    weights = [mix[k] for k in kinds]
    bad = invalid_bodies(scale)
    memory = {"start": rss_mib(pid)}
    cpu0 = (cpu_seconds(pid), cpu_seconds(os.getpid()))
    t0 = time.monotonic()
    deadline = t0 + seconds
    per = max(1, requests // clients)

    async def sample():
        peak, half = memory["start"], None
        while time.monotonic() < deadline:
            await asyncio.sleep(0.25)
            m = rss_mib(pid)
            peak = max(peak, m)
            if half is None and time.monotonic() - t0 >= 0.5 * seconds:
                half = m
            memory["peak"], memory["half"] = peak, half if half is not None else m

    sampler = asyncio.ensure_future(sample())
    await asyncio.gather(*(client(port, kinds, weights, queries, bad, scale, max_body, per, deadline, tally, seed * 1000 + c)
                           for c in range(clients)))
    elapsed = time.monotonic() - t0
    cpu = (cpu_seconds(pid) - cpu0[0], cpu_seconds(os.getpid()) - cpu0[1])
    sampler.cancel()
    memory["end"] = rss_mib(pid)
    memory.setdefault("peak", max(memory["start"], memory["end"]))
    memory.setdefault("half", memory["end"])
    lat = np.array(tally.latencies) if tally.latencies else np.array([math.nan])
    return {
        "seconds": elapsed,
        "sent": tally.sent,
        "valid_answers": len(tally.latencies),
        "answers_per_s": len(tally.latencies) / elapsed,
        "p50_ms": 1000 * float(np.percentile(lat, 50)),
        "p99_ms": 1000 * float(np.percentile(lat, 99)),
        "max_ms": 1000 * float(np.max(lat)),
        "statuses": {f"{k} {s}": n for (k, s), n in sorted(tally.statuses.items())},
        "busy_503": sum(n for (k, s), n in tally.statuses.items() if s == 503),
        "problems": tally.problems,
        "memory_mib": memory,
        "cpu_s": {"server": cpu[0], "clients": cpu[1]},
        "load_average": os.getloadavg(),
    }


def warm_up(port: int, queries: list[dict], n: int = 8) -> None:
    """A few answers before measuring (the first query of a process loads what it needs)."""

    async def run():
        conn = Connection(port)
        try:
            for q in queries[:n]:
                body = json.dumps({k: v for k, v in q.items() if not k.startswith("_")}).encode()
                status, _ = await conn.request("POST", "/api/locate", body)
                if status != 200:
                    raise RuntimeError(f"warm-up query answered {status}")
        finally:
            conn.close()

    asyncio.run(run())


def map_limits(port: int) -> dict:
    async def run():
        conn = Connection(port)
        try:
            status, data = await conn.request("GET", "/api/map")
        finally:
            conn.close()
        return json.loads(data)

    return asyncio.run(run())


def parse_mix(text: str) -> dict:
    mix = {}
    for part in text.split(","):
        k, _, w = part.partition("=")
        if k.strip() not in EXPECTED:
            raise SystemExit(f"unknown kind {k!r}; kinds: {', '.join(EXPECTED)}")
        mix[k.strip()] = float(w or 1)
    return mix


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--map", default=str(DEFAULT_MAP), help="map to serve (default turtlebot3_world)")
    ap.add_argument("--clients", type=int, default=64, help="concurrent clients (default 64)")
    ap.add_argument("--requests", type=int, default=20000, help="requests in all, at most (default 20,000)")
    ap.add_argument("--seconds", type=float, default=20.0, help="time limit of the run (default 20 s)")
    ap.add_argument("--mix", type=parse_mix, default=dict(DEFAULT_MIX), help="kind=weight,... (see the module doc)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)

    queries = valid_queries(args.map, 256, args.seed)
    proc, port = start_server(args.map)
    try:
        info = map_limits(port)
        warm_up(port, queries)
        fig = asyncio.run(drive(port, proc.pid, queries, info["scale"], info["limits"]["max_body_bytes"], args.clients,
                                args.requests, args.seconds, args.mix, args.seed))
        alive = proc.poll() is None
        if alive:
            warm_up(port, queries, 1)  # still answering after the storm
    finally:
        stderr = stop_server(proc)
    fig["server_alive"] = alive
    fig["server_stderr"] = stderr.strip().splitlines()[-5:]
    if args.json:
        print(json.dumps(fig, indent=1))
    else:
        m = fig["memory_mib"]
        print(f"map {Path(args.map).name}: {args.clients} clients, {fig['sent']} requests in {fig['seconds']:.1f} s")
        print(f"valid answers   {fig['valid_answers']} ({fig['answers_per_s']:.0f} per s)")
        print(f"latency (valid) p50 {fig['p50_ms']:.0f} ms, p99 {fig['p99_ms']:.0f} ms, max {fig['max_ms']:.0f} ms")
        print(f"503 (busy)      {fig['busy_503']}")
        print(f"server memory   {m['start']:.0f} MiB after warm-up, {m['half']:.0f} at half time, "
              f"{m['end']:.0f} at the end, {m['peak']:.0f} peak")
        print(f"CPU             server {fig['cpu_s']['server']:.1f} s, clients {fig['cpu_s']['clients']:.1f} s "
              f"(load average at the end {fig['load_average'][0]:.1f})")
        print("statuses        " + ", ".join(f"{k}: {n}" for k, n in fig["statuses"].items()))
        print(f"server alive    {alive}")
        for p in fig["problems"][:10]:
            print(f"PROBLEM {p}")
    return 0 if alive and not fig["problems"] else 1


if __name__ == "__main__":
    sys.exit(main())
