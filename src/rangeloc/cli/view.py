"""``rangeloc view MAP``: the interactive viewer in the browser.

Starts a local web server for one map and prints its URL.  It binds to
127.0.0.1 unless told otherwise; any other address needs ``--allow-remote``
(the API has no authentication).  Ctrl-C stops it.
"""

from __future__ import annotations

import argparse
import sys
import threading
import webbrowser

from ..errors import InputError


def register(subparsers) -> None:
    """Add the ``view`` sub-command."""
    p = subparsers.add_parser(
        "view",
        help="interactive viewer in the browser (local web server)",
        description="Serve an interactive viewer of the loci on MAP: sliders for the readings and angles, "
        "a draggable true robot, the local two-wall view, downloads as JSON, GeoJSON, SVG and PNG.",
    )
    p.add_argument("map", metavar="MAP", help="map file (GeoJSON, FDML JSON, paper .txt, .poly, ROS .yaml)")
    p.add_argument("--port", type=int, default=8765, help="TCP port (0: any free port; default 8765)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument(
        "--allow-remote",
        action="store_true",
        help="allow a non-loopback --host (anyone who can reach it can use the server)",
    )
    p.add_argument("--open", action="store_true", help="open the page in the default web browser")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Load the map, start the server, serve until Ctrl-C."""
    # Imported here so that other sub-commands do not pay for FastAPI/uvicorn.
    from ..viewer.app import LOOPBACK_HOSTS, create_app
    from ..viewer.server import ViewerServer, is_loopback, prepare
    from ..io import load_workspace

    if not 0 <= args.port <= 65535:
        raise InputError(f"--port must be between 0 and 65535, got {args.port}")
    loopback = is_loopback(args.host)
    if not loopback and not args.allow_remote:
        raise InputError(
            f"--host {args.host} is reachable from other machines; add --allow-remote to serve there anyway"
        )
    workspace = load_workspace(args.map)
    # On loopback, only requests naming a loopback host are served (DNS rebinding); the
    # bound name itself is added so that e.g. --host 127.0.0.2 still works.
    allowed = (*LOOPBACK_HOSTS, args.host.strip("[]")) if loopback else None
    app = create_app(workspace, map_path=args.map, allowed_hosts=allowed)
    try:
        server = ViewerServer(app, args.host, args.port)
    except OSError as exc:
        raise InputError(f"cannot listen on {args.host}:{args.port}: {exc.strerror or exc}") from None
    prepare(workspace)
    if not loopback:
        print(
            f"rangeloc view: warning: serving on {args.host}, reachable from other machines, without authentication",
            file=sys.stderr,
        )
    print(f"rangeloc view: {workspace.n_edges} edges from {args.map}")
    print(f"rangeloc view: serving at {server.url}  (Ctrl-C to stop)", flush=True)
    if args.open:
        # After a moment, so the server is listening when the browser asks.
        threading.Timer(0.5, webbrowser.open, args=(server.url,)).start()
    try:
        server.run()
    except KeyboardInterrupt:
        pass
    print("rangeloc view: stopped", flush=True)
    return 0
