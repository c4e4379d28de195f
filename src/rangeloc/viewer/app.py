"""The viewer's web application: one page and a small JSON API over one map.

Routes
------
``GET /``
    The page (``static/index.html``); its script and style sheet under
    ``/static/``, served from the package directory only.
``GET /api/map``
    The workspace: GeoJSON, bounds, edge count and end points, name, limits.
``GET /api/style``
    The colour scheme shared with the figures (:data:`rangeloc.style.COLORS`).
``POST /api/locate``
    ``{"d1", "alpha", "d2"[, "t"][, "alpha2", "d3"]}`` (metres, degrees) or
    ``{"beams": [{"origin", "angle_deg"}], "readings"}`` -> ``rangeloc-loci/1``;
    with ``"noise": {"abs", "rel", "angle_deg"}`` (metres, fraction, degrees)
    the loci are bounded-noise regions.
``POST /api/simulate``
    The same rig fields and ``"pose": [x, y, theta_deg]`` -> readings, rays.
``POST /api/headings``
    ``{"position": [x, y], "d1"[, "noise": {"abs", "rel"}]}`` -> the headings
    whose first hit reads d1 there, within the bounds (``rangeloc-headings/1``:
    intervals in radians and degrees, and the hit of each one's middle ray).
``POST /api/local``
    ``{"d1", "alpha", "d2"[, "t"], "m2" | "wall_angle_deg"}`` -> both ellipses
    of the two-wall quartic (``rangeloc-local/1``).
``POST /api/geojson``
    Same body as ``/api/locate``; the loci as GeoJSON (only when
    :mod:`rangeloc.io.export` is installed; the page converts by itself
    otherwise).

Every error is JSON ``{"error": "..."}`` with a 4xx status (422 for invalid
input, malformed JSON included, 413 for a body over the limit, 415 for a body
that is not JSON, 405 with ``Allow`` for a method a route does not take, 400
for a Host header not allowed), or 503 when more than
``Limits.max_pending`` (64) solver calls are pending, or 504 when a query
exceeds the time limit; an unexpected failure is a 500 with a generic
message and no traceback.  The POST routes document these statuses and
example bodies in the OpenAPI schema (``app.openapi()``).  No request names
a file: the map is fixed when the app is created.

Answers are solved, built and serialized (orjson) on a solver thread and
sent as bytes: the event loop only parses requests and writes responses.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence
from urllib.parse import urlsplit

import numpy as np
import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel
from starlette.datastructures import Headers
from starlette.exceptions import HTTPException as StarletteHTTPException

from ..areas import headings
from ..hazmat.raycast import first_hits
from ..errors import InputError
from ..rig import Rig
from ..solver import beam_rays, locate, simulate
from ..style import COLORS
from ..workspace import Workspace
from . import schemas
from .twowall import local_json

log = logging.getLogger("rangeloc.viewer")

#: The page's files, shipped inside the package (``package-data``).
STATIC_DIR = Path(__file__).resolve().parent / "static"

#: Host names that reach a server bound to the loopback interface.
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")


@dataclass(frozen=True)
class Limits:
    """Bounds on what one request may ask of the server.

    Attributes
    ----------
    max_body_bytes : int
        Largest request body accepted (413 beyond).
    max_beams : int
        Most beams in a rig.
    reading_factor : float
        Readings and beam offsets may be at most this multiple of the map's
        size (the diagonal of its bounding box); no ray in the map is longer
        than one such diagonal, so larger values can only be mistakes.
    timeout_s : float
        Wall-clock limit of one solver call (504 beyond).
    workers : int
        Solver threads.
    max_pending : int
        Solver calls running or queued at once, counting ones that timed out
        but are still running (a thread cannot be killed); 503 beyond.
    """

    max_body_bytes: int = 16 * 1024
    max_beams: int = 16
    reading_factor: float = 4.0
    timeout_s: float = 10.0
    workers: int = 2
    max_pending: int = 64

    def __post_init__(self) -> None:
        if self.max_body_bytes < 256 or self.max_beams < 2 or self.workers < 1 or self.max_pending < 1:
            raise ValueError(f"unusable limits: {self}")
        if not (self.reading_factor > 0 and self.timeout_s > 0):
            raise ValueError(f"unusable limits: {self}")


def _error(status: int, message: str, **extra) -> JSONResponse:
    return JSONResponse({"error": message, **extra}, status_code=status, headers={"Cache-Control": "no-store"})


def dump_json(obj) -> bytes:
    """Compact JSON bytes of ``obj`` (orjson: about ten times faster than ``json.dumps``
    on answers of thousands of loci; non-finite numbers never occur in answers)."""
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY)


def _json_bytes(data: bytes) -> Response:
    """Pre-serialized JSON as a response (no re-encoding, no validation pass over it)."""
    return Response(data, media_type="application/json", headers={"Cache-Control": "no-store"})


def _result_json(result) -> bytes:
    """The ``rangeloc-loci/1`` document, written from the answer's columns (no dict per locus)."""
    return result.dumps()


class _ErrorBody(BaseModel):
    error: str


#: The documented error statuses of the POST routes (for the OpenAPI schema).
_ERRORS = {
    413: {"model": _ErrorBody, "description": "request body over the size limit"},
    415: {"model": _ErrorBody, "description": "request body is not JSON"},
    422: {"model": _ErrorBody, "description": "invalid input (the message says what and where)"},
    503: {"model": _ErrorBody, "description": "the solver's queue is full (Limits.max_pending)"},
    504: {"model": _ErrorBody, "description": "the query took longer than Limits.timeout_s"},
}


class _Runner:
    """Runs solver calls in worker threads with a time limit and a bound on pending work."""

    def __init__(self, limits: Limits):
        self.limits = limits
        self.pool = ThreadPoolExecutor(limits.workers, thread_name_prefix="rangeloc-viewer")
        self._pending = 0
        self._lock = threading.Lock()
        self._closed = False

    def open(self) -> None:
        """Start serving (again): an app may be served, stopped and served again (tests do)."""
        with self._lock:
            if self._closed:
                self.pool = ThreadPoolExecutor(self.limits.workers, thread_name_prefix="rangeloc-viewer")
                self._closed = False

    def _release(self, _future) -> None:
        with self._lock:
            self._pending -= 1

    async def run(self, fn: Callable, *args):
        with self._lock:
            if self._pending >= self.limits.max_pending:
                raise StarletteHTTPException(503, "the solver is busy with earlier queries; try again")
            self._pending += 1
        try:
            future = self.pool.submit(fn, *args)
        except RuntimeError:  # pool shut down: the server is stopping
            self._release(None)
            raise StarletteHTTPException(503, "the server is shutting down") from None
        future.add_done_callback(self._release)
        try:
            return await asyncio.wait_for(asyncio.wrap_future(future), self.limits.timeout_s)
        except asyncio.TimeoutError:
            raise StarletteHTTPException(
                504, f"the query took longer than the {self.limits.timeout_s:g} s limit"
            ) from None

    def close(self) -> None:
        with self._lock:
            self._closed = True
        self.pool.shutdown(wait=False, cancel_futures=True)


class _Guard:
    """ASGI middleware: host check, body size limit, JSON-only bodies, security headers.

    The body is read here, up to the limit, whatever Content-Length claims
    (it may be absent with chunked encoding), and replayed to the app.
    """

    def __init__(self, app, max_body: int, allowed_hosts: Sequence[str] | None, post_paths: Sequence[str] = ()):
        self.app = app
        self.max_body = max_body
        #: Routes that take a POST body; a POST elsewhere goes to the router (405, with Allow).
        self.post_paths = frozenset(post_paths)
        self.allowed = None if allowed_hosts is None else {h.lower().strip("[]") for h in allowed_hosts}

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = Headers(scope=scope)
        if self.allowed is not None:
            host = (urlsplit("//" + headers.get("host", "")).hostname or "").lower()
            if host not in self.allowed:
                # A page on another site that re-points its own name at 127.0.0.1
                # (DNS rebinding) sends its own name here.
                return await _error(400, "unexpected Host header")(scope, receive, send)
        # The API's only method with a body; others reach the router, which answers 405 (with Allow).
        if scope["method"] == "POST" and scope["path"] in self.post_paths:
            ctype = headers.get("content-type", "").split(";")[0].strip().lower()
            if ctype != "application/json":
                # Also keeps other sites' pages from posting "simple" cross-origin requests.
                return await _error(415, "request bodies must be JSON (Content-Type: application/json)")(
                    scope, receive, send
                )
            declared = headers.get("content-length")
            if declared is not None and (not declared.isdigit() or int(declared) > self.max_body):
                return await _error(413, f"request body over the {self.max_body} byte limit")(scope, receive, send)
            chunks, size = [], 0
            while True:
                message = await receive()
                if message["type"] == "http.disconnect":
                    return
                chunk = message.get("body", b"")
                size += len(chunk)
                if size > self.max_body:
                    return await _error(413, f"request body over the {self.max_body} byte limit")(
                        scope, receive, send
                    )
                chunks.append(chunk)
                if not message.get("more_body", False):
                    break
            body = b"".join(chunks)
            problem = _json_problem(body)
            if problem is not None:
                return await _error(422, problem)(scope, receive, send)
            replayed = False

            async def replay():
                nonlocal replayed
                if not replayed:
                    replayed = True
                    return {"type": "http.request", "body": body, "more_body": False}
                return await receive()

            receive_next = replay
        else:
            receive_next = receive

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                extra = [
                    (b"x-content-type-options", b"nosniff"),
                    (b"referrer-policy", b"no-referrer"),
                    # Everything the page needs is on this server: the browser itself
                    # then refuses any other origin (no CDN, no fonts, no beacons).
                    (
                        b"content-security-policy",
                        b"default-src 'self'; img-src 'self' data: blob:; style-src 'self'; "
                        b"script-src 'self'; connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; "
                        b"form-action 'none'",
                    ),
                ]
                message = dict(message)
                message["headers"] = list(message.get("headers", [])) + extra
            await send(message)

        return await self.app(scope, receive_next, send_with_headers)


def _json_problem(body: bytes) -> str | None:
    """Why ``body`` is not a JSON document (None if it is, or if it is empty).

    Checked before the app sees the body, so that every malformed body gets a
    422 that says what is wrong: the framework's own parser answers 400
    without a reason for bodies nested too deeply or not in UTF-8.
    """
    if not body.strip():
        return None  # the route's validation says "missing JSON request body"
    try:
        json.loads(body)
    except RecursionError:
        return "invalid JSON: nested too deeply"
    except json.JSONDecodeError as exc:
        return f"invalid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}"
    except ValueError:  # UnicodeDecodeError: bytes that are not UTF-8 (or UTF-16/32) text
        return "invalid JSON: the body is not UTF-8 text"
    return None


def _validation_message(exc: RequestValidationError) -> str:
    parts = []
    for err in exc.errors()[:4]:
        loc = [str(x) for x in err.get("loc", ()) if x != "body"]
        msg = str(err.get("msg", "invalid value"))
        if err.get("type") == "json_invalid":
            msg = f"invalid JSON: {err.get('ctx', {}).get('error', msg)}"
            loc = []
        elif err.get("type") == "missing" and not loc:
            msg = "missing JSON request body"
        msg = msg.removeprefix("Value error, ")
        parts.append(f"{'.'.join(loc)}: {msg}" if loc else msg)
    return "; ".join(parts) or "invalid request"


def _geojson_exporter():
    """``rangeloc.io.export.result_to_geojson`` if that module is installed, else None."""
    try:
        from ..io.export import result_to_geojson
    except ImportError:
        return None
    return result_to_geojson


def _start_pose(workspace: Workspace) -> list[float]:
    """A pose well inside free space: the pole of inaccessibility of the largest polygon."""
    from shapely.geometry import MultiPolygon
    from shapely.ops import polylabel

    geom = workspace.geometry
    if isinstance(geom, MultiPolygon):
        geom = max(geom.geoms, key=lambda g: g.area)
    try:
        pt = polylabel(geom, tolerance=1e-3 * max(workspace.scale, 1e-9))
    except Exception:  # polylabel is a convenience; any interior point will do
        pt = geom.representative_point()
    if not workspace.contains([pt.x, pt.y]):
        pt = geom.representative_point()
    return [float(pt.x), float(pt.y), 30.0]


def _local_view(req: schemas.LocalRequest) -> dict:
    t = (0.0, 0.0) if req.t is None else (float(req.t[0]), float(req.t[1]))
    return local_json(req.d1, math.radians(req.alpha), req.d2, t, req.wall_angle())


def create_app(
    workspace: Workspace,
    map_path: str | Path | None = None,
    limits: Limits = Limits(),
    allowed_hosts: Sequence[str] | None = None,
) -> FastAPI:
    """The viewer's FastAPI application for one workspace.

    Parameters
    ----------
    workspace : Workspace
        The only map the app serves.
    map_path : path, optional
        Where it was loaded from; only its file name is shown.
    limits : Limits
        Request size, beam count, reading length, time and concurrency bounds.
    allowed_hosts : sequence of str, optional
        Host names accepted in the Host header (None accepts any).  ``rangeloc
        view`` passes the loopback names when it binds to loopback.
    """
    runner = _Runner(limits)
    exporter = _geojson_exporter()
    name = Path(map_path or workspace.source).name

    @asynccontextmanager
    async def lifespan(_app):
        runner.open()
        yield
        runner.close()

    app = FastAPI(title="rangeloc viewer", docs_url=None, redoc_url=None, openapi_url=None, lifespan=lifespan)
    app.state.workspace = workspace
    app.state.limits = limits

    # -- errors: always JSON, never a traceback ---------------------------
    @app.exception_handler(RequestValidationError)
    async def _on_validation(_request: Request, exc: RequestValidationError):
        return _error(422, _validation_message(exc))

    @app.exception_handler(InputError)
    async def _on_input(_request: Request, exc: InputError):
        return _error(422, str(exc))

    @app.exception_handler(StarletteHTTPException)
    async def _on_http(_request: Request, exc: StarletteHTTPException):
        message = exc.detail if isinstance(exc.detail, str) else "request failed"
        if exc.status_code == 404 and message == "Not Found":
            message = "not found"
        response = _error(exc.status_code, message)
        response.headers.update(exc.headers or {})  # e.g. Allow on a 405, as RFC 9110 requires
        return response

    @app.exception_handler(Exception)
    async def _on_crash(request: Request, exc: Exception):
        log.exception("internal error on %s %s", request.method, request.url.path)
        return _error(500, "internal server error")

    # -- page ---------------------------------------------------------------
    @app.get("/", include_in_schema=False)
    async def index():
        return FileResponse(STATIC_DIR / "index.html", media_type="text/html", headers={"Cache-Control": "no-cache"})

    app.mount("/static", StaticFiles(directory=STATIC_DIR, follow_symlink=False), name="static")

    # -- API ------------------------------------------------------------------
    map_info = {
        "name": name,
        "geojson": workspace.to_geojson(),
        "bounds": list(workspace.bounds),
        "scale": workspace.scale,
        "edges": workspace.n_edges,
        # Edge k joins segments[k][:2] to segments[k][2:] (the solver's numbering).
        "segments": np.hstack([workspace.a, workspace.b]).tolist(),
        "limits": {
            "max_beams": limits.max_beams,
            "max_reading": limits.reading_factor * workspace.scale,
            "max_body_bytes": limits.max_body_bytes,
            "timeout_s": limits.timeout_s,
        },
        "features": {"geojson_export": exporter is not None},
        # Where the page puts the true robot first: x, y (m), heading (degrees).
        "start": _start_pose(workspace),
    }

    # Serialized once: on a map of 30,000 edges the framework's encoder would walk the
    # segment list on every request.
    map_bytes = dump_json(map_info)
    style_bytes = dump_json({"colors": dict(COLORS)})

    @app.get("/api/map", response_class=JSONResponse)
    async def get_map():
        return Response(map_bytes, media_type="application/json")

    @app.get("/api/style", response_class=JSONResponse)
    async def get_style():
        return Response(style_bytes, media_type="application/json")

    def _checked(req: schemas.RigIn, readings: list[float] | None) -> Rig:
        rig = req.rig()
        schemas.check_sizes(rig, readings, workspace.scale, limits.reading_factor, limits.max_beams)
        return rig

    def _locate_json(rig: Rig, readings: list[float], render: Callable, noise=None) -> bytes:
        # Solving, building the answer and serializing it all happen here, on a
        # solver thread: the event loop only parses requests and sends bytes.
        # render gives a document (dict) or, for the loci themselves, their bytes;
        # server_seconds is the solve's.
        t0 = time.perf_counter()
        result = locate(workspace, rig, readings, noise=noise)
        result.stats["server_seconds"] = time.perf_counter() - t0
        out = render(result)
        return out if isinstance(out, bytes) else dump_json(out)

    async def _locate(req: schemas.LocateRequest, render: Callable) -> Response:
        readings = req.values()
        rig = _checked(req, readings)
        noise = None if req.noise is None else req.noise.noise()
        return _json_bytes(await runner.run(_locate_json, rig, readings, render, noise))

    @app.post("/api/locate", response_class=JSONResponse, responses=_ERRORS)
    async def post_locate(req: schemas.LocateRequest):
        return await _locate(req, _result_json)

    @app.post("/api/geojson", response_class=JSONResponse, responses=_ERRORS)
    async def post_geojson(req: schemas.LocateRequest):
        if exporter is None:
            raise StarletteHTTPException(404, "GeoJSON export is not installed (rangeloc.io.export)")
        return await _locate(req, exporter)

    def _simulate(rig: Rig, pose: tuple[float, float, float]) -> dict:
        readings = simulate(workspace, rig, pose)
        origins, dirs = beam_rays(rig, pose)
        hits = origins + np.asarray(readings)[:, None] * dirs
        return {
            "format": "rangeloc-simulate/1",
            "pose": [pose[0], pose[1], math.degrees(pose[2])],
            "readings": [float(r) for r in readings],
            "rays": [{"origin": o.tolist(), "hit": h.tolist()} for o, h in zip(origins, hits)],
        }

    @app.post("/api/simulate", response_class=JSONResponse, responses=_ERRORS)
    async def post_simulate(req: schemas.SimulateRequest):
        rig = _checked(req, None)
        x, y, th = req.pose
        return _json_bytes(await runner.run(lambda *a: dump_json(_simulate(*a)), rig, (x, y, math.radians(th))))

    def _headings(req: schemas.HeadingsRequest) -> dict:
        x, y = (float(v) for v in req.position)
        noise = None if req.noise is None else req.noise.noise()
        iv = headings(workspace, (x, y), req.d1, noise)
        if noise is None:  # each interval is one heading, reading d1 exactly
            th = iv[:, 0]
            dist = np.full(len(th), float(req.d1))
        else:  # the middle of each interval, and the distance it reads (within the bounds)
            th = 0.5 * (iv[:, 0] + iv[:, 1])
            dirs = np.column_stack([np.cos(th), np.sin(th)])
            dist, _ = first_hits(np.tile([x, y], (len(th), 1)), dirs, workspace.a, workspace.b)
        hits = np.column_stack([x + dist * np.cos(th), y + dist * np.sin(th)])
        return {
            "format": "rangeloc-headings/1",
            "position": [x, y],
            "reading": req.d1,
            "noise": None if noise is None else noise.to_json(),
            "headings": iv.tolist(),
            "headings_deg": np.degrees(iv).tolist(),
            "hits": hits.tolist(),
        }

    @app.post("/api/headings", response_class=JSONResponse, responses=_ERRORS)
    async def post_headings(req: schemas.HeadingsRequest):
        if req.d1 > limits.reading_factor * workspace.scale:
            raise InputError(f"reading d1 = {req.d1:.6g} m is longer than the map allows")
        return _json_bytes(await runner.run(lambda r: dump_json(_headings(r)), req))

    @app.post("/api/local", response_class=JSONResponse, responses=_ERRORS)
    async def post_local(req: schemas.LocalRequest):
        if req.t is not None and math.hypot(*req.t) > limits.reading_factor * workspace.scale:
            raise InputError("the sensor offset t is longer than the map allows")
        for k, d in (("d1", req.d1), ("d2", req.d2)):
            if d > limits.reading_factor * workspace.scale:
                raise InputError(f"reading {k} = {d:.6g} m is longer than the map allows")
        return _json_bytes(await runner.run(lambda r: dump_json(_local_view(r)), req))

    post_paths = [r.path for r in app.routes if "POST" in (getattr(r, "methods", None) or ())]
    app.add_middleware(_Guard, max_body=limits.max_body_bytes, allowed_hosts=allowed_hosts, post_paths=post_paths)
    return app


__all__ = ["LOOPBACK_HOSTS", "Limits", "STATIC_DIR", "create_app"]
