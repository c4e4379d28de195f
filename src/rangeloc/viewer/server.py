"""Serving the viewer app with uvicorn on a socket we bind ourselves.

Binding first lets ``--port 0`` report the port the system picked, and lets
tests run a server in a background thread on a free port.
"""

from __future__ import annotations

import ipaddress
import socket
import threading
import time

import uvicorn


def prepare(workspace) -> None:
    """Ready a serving process: one query first, then the garbage collector told to leave
    everything alive so far alone.

    The query loads the solver's kernels now rather than on the page's first
    request.  ``gc.freeze`` then moves every object of the imported stack (numpy,
    FastAPI, pydantic, the kernels: about a million) out of the collector's
    reach: otherwise each full collection walks them all with the GIL held
    (measured under 64 clients: 0.3 s each, 15% of the server's time; 0.05 s
    each once frozen).  They would live as long as the process anyway.
    """
    import gc
    import math

    from ..errors import InputError
    from ..rig import Rig
    from ..solver import locate

    try:
        d = 0.25 * max(workspace.scale, 1e-3)
        locate(workspace, Rig.rotating(math.radians(60.0)), [d, 1.2 * d]).to_json()
    except InputError:  # pragma: no cover - any answer, or none, will do
        pass
    gc.collect()
    gc.freeze()


def is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or address) is reachable only from this machine."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def bind(host: str, port: int) -> socket.socket:
    """A TCP socket bound to ``host:port`` (port 0: a free one), not yet listening."""
    host = host.strip("[]")
    infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    family, _, _, _, addr = infos[0]
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(addr)
    except OSError:
        sock.close()
        raise
    sock.set_inheritable(True)
    return sock


def url_of(sock: socket.socket) -> str:
    """``http://host:port/`` of a bound socket."""
    host, port = sock.getsockname()[:2]
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{port}/"


class ViewerServer:
    """A uvicorn server on a bound socket: :meth:`run` in the foreground, or :meth:`start`/:meth:`stop`."""

    def __init__(self, app, host: str = "127.0.0.1", port: int = 0, log_level: str = "warning"):
        self.sock = bind(host, port)
        # Listening at once: a client told the URL may connect before uvicorn has started
        # (the connection waits in the backlog instead of being refused).
        self.sock.listen(2048)
        self.url = url_of(self.sock)
        self.port = self.sock.getsockname()[1]
        config = uvicorn.Config(app, log_level=log_level, access_log=False, lifespan="on", timeout_graceful_shutdown=2)
        self.server = uvicorn.Server(config)
        self._thread: threading.Thread | None = None

    def run(self) -> None:
        """Serve until Ctrl-C (uvicorn turns SIGINT/SIGTERM into a graceful shutdown)."""
        try:
            self.server.run(sockets=[self.sock])
        finally:
            self.sock.close()

    def start(self, timeout: float = 10.0) -> "ViewerServer":
        """Serve in a daemon thread; return once it accepts connections."""
        self._thread = threading.Thread(target=self.run, name="rangeloc-viewer-server", daemon=True)
        self._thread.start()
        deadline = time.monotonic() + timeout
        while not self.server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("the viewer server did not start")
            time.sleep(0.02)
        return self

    def stop(self, timeout: float = 5.0) -> None:
        self.server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout)
