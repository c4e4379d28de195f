"""Long fuzzing runs of every reader and of the viewer's API.

Usage::

    python bench/fuzz_readers.py                       # 5,000 examples per fuzz test, random seeds
    python bench/fuzz_readers.py --examples 100000     # a night's run
    python bench/fuzz_readers.py --only rig            # tests whose name contains "rig"
    python bench/fuzz_readers.py --no-viewer           # the file readers only

It runs the suite's own fuzz tests (``tests/test_fuzz_readers.py``: GeoJSON,
FDML JSON, the paper's text format, ``.poly``, random bytes, ROS YAML + PGM /
PNG, rig files; ``tests/test_viewer_schema.py``: the viewer's API from its
OpenAPI schema) with ``RANGELOC_FUZZ_EXAMPLES`` examples each instead of the
bounded CI counts, and without derandomization, so that every run explores
new inputs.  A failure prints hypothesis's reproduction blob
(``@reproduce_failure``) and the falsifying file content.  The property is the
suite's: a valid workspace, or one line ``rangeloc: error: ...`` naming the
file; never a traceback, a warning, a hang or unbounded memory.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--examples", type=int, default=5000, help="examples per fuzz test (default 5,000)")
    ap.add_argument("--only", metavar="WORD", help="only the tests whose name contains WORD (pytest -k)")
    ap.add_argument("--no-viewer", action="store_true", help="skip the viewer's API")
    args = ap.parse_args(argv)
    files = [str(ROOT / "tests" / "test_fuzz_readers.py")]
    if not args.no_viewer:
        files.append(str(ROOT / "tests" / "test_viewer_schema.py"))
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-x", *files]
    if args.only:
        cmd += ["-k", args.only]
    env = dict(os.environ, RANGELOC_FUZZ_EXAMPLES=str(args.examples))
    print(" ".join(cmd), f"(RANGELOC_FUZZ_EXAMPLES={args.examples})", flush=True)
    return subprocess.call(cmd, env=env, cwd=ROOT)


if __name__ == "__main__":
    sys.exit(main())
