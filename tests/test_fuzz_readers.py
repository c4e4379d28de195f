"""Every reader fuzzed: a valid workspace (or rig), or one clean line naming the file.

The property, for each mutated file (``tests/fuzz_inputs.py``):

* the loader returns a :class:`Workspace` / :class:`Rig`, or raises
  :class:`InputError` whose message is one line, starts with the file's name
  and stays short;
* through the CLI (``rangeloc.cli.main`` in this process, for maps):
  exit 0, or exit 2 with exactly one stderr line ``rangeloc: error: ...``
  naming the file; no exception escapes (that would be a traceback);
* no warning of any kind (warnings are errors here, numpy's floating-point
  ones included), and a valid map also survives a ``simulate`` and a
  ``locate`` without one.

Example counts are bounded for CI; ``python bench/fuzz_readers.py`` runs the
same tests with many more, non-derandomized examples
(``RANGELOC_FUZZ_EXAMPLES``).  A handful of known-hostile files are also run
through a real ``python -W error -m rangeloc`` process.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import subprocess
import sys
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, note, settings

import fuzz_inputs as F
from rangeloc import InputError, Rig, Workspace, load_rig, load_workspace, locate, simulate
from rangeloc.cli import main
from rangeloc.io import occupancy as occ

LONG_RUN = int(os.environ.get("RANGELOC_FUZZ_EXAMPLES", "0"))


def fuzz_settings(n: int):
    return settings(
        max_examples=LONG_RUN or n, deadline=None, derandomize=not LONG_RUN, database=None,
        suppress_health_check=list(HealthCheck), print_blob=True,
        # Long runs shrink what they find to a small file; CI runs report the example as drawn.
        phases=(Phase.explicit, Phase.generate) + ((Phase.shrink,) if LONG_RUN else ()),
    )


#: Wall-clock bound of one file's load (a generous one: the point is "no hang").
SECONDS = 30.0


@pytest.fixture(autouse=True)
def _no_disk_cache(monkeypatch):
    monkeypatch.setenv(occ.CACHE_ENV, "")
    occ.clear_memory_cache()


def _check_message(exc: InputError, path: Path) -> None:
    msg = str(exc)
    assert msg and "\n" not in msg and "\r" not in msg, repr(msg)
    assert msg.startswith(str(path)), f"the message does not name the file first: {msg!r}"
    assert len(msg) < 600, f"message of {len(msg)} characters: {msg[:200]!r}..."


def _exercise(ws: Workspace) -> None:
    """A valid map must also read and locate without warnings or unexpected errors."""
    pt = ws.geometry.representative_point()
    rig = Rig.rotating(math.radians(70))
    try:
        d = simulate(ws, rig, (pt.x, pt.y, 0.3))
        locate(ws, rig, d)
    except InputError:
        pass  # e.g. a sliver map whose representative point is on a wall


def check_load(path: Path, loader=load_workspace):
    """The reader's property on one file: the object, or None after a clean InputError."""
    t0 = time.monotonic()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            out = loader(path)
        except InputError as exc:
            _check_message(exc, path)
            out = None
        else:
            if isinstance(out, Workspace):
                _exercise(out)
    assert time.monotonic() - t0 < SECONDS
    return out


def check_cli(path: Path) -> None:
    """``rangeloc locate FILE ...`` in this process: exit 0, or 2 with one error line naming the file."""
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        warnings.simplefilter("error")
        rc = main(["locate", str(path), "--d1", "0.7", "--alpha", "70", "--d2", "0.9"])
    lines = err.getvalue().splitlines()
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith("rangeloc: error: "), err.getvalue()
        assert str(path) in lines[0], lines[0]
    else:
        assert rc == 0, (rc, err.getvalue())
        assert all(ln.startswith("rangeloc: warning: ") for ln in lines), err.getvalue()


def _write(directory: Path, name: str, data: bytes) -> Path:
    path = directory / name
    path.write_bytes(data)
    try:  # inside a hypothesis example: a failure then prints the file
        note(f"{name}: {data[:3000]!r}")
    except Exception:
        pass
    return path


# ----------------------------------------------------------------------
# maps
@fuzz_settings(150)
@given(F.mutated_json())
def test_json_maps(tmp_path_factory, case):
    d = tmp_path_factory.mktemp("json", numbered=False) if not hasattr(test_json_maps, "dir") else test_json_maps.dir
    test_json_maps.dir = d
    path = _write(d, *case)
    check_load(path)
    check_cli(path)


@fuzz_settings(120)
@given(F.mutated_text())
def test_text_maps(tmp_path_factory, case):
    d = getattr(test_text_maps, "dir", None) or tmp_path_factory.mktemp("text", numbered=False)
    test_text_maps.dir = d
    path = _write(d, *case)
    check_load(path)
    check_cli(path)


@fuzz_settings(80)
@given(F.random_bytes_file())
def test_random_bytes(tmp_path_factory, case):
    d = getattr(test_random_bytes, "dir", None) or tmp_path_factory.mktemp("bytes", numbered=False)
    test_random_bytes.dir = d
    path = _write(d, *case)
    check_load(path)


@fuzz_settings(100)
@given(F.mutated_occupancy())
def test_occupancy_grids(tmp_path_factory, case):
    d = getattr(test_occupancy_grids, "dir", None) or tmp_path_factory.mktemp("grid", numbered=False)
    test_occupancy_grids.dir = d
    ydata, image_name, image = case
    for stale in ("m.png", "m.pgm"):
        (d / stale).unlink(missing_ok=True)
    _write(d, image_name, image)
    path = _write(d, "m.yaml", ydata)
    occ.clear_memory_cache()
    check_load(path)


# ----------------------------------------------------------------------
# rigs
def _load_rig_checked(path: Path):
    rig = load_rig(path)
    assert isinstance(rig, Rig) and len(rig) >= 2
    return rig


@fuzz_settings(100)
@given(F.mutated_rig())
def test_rig_files(tmp_path_factory, case):
    d = getattr(test_rig_files, "dir", None) or tmp_path_factory.mktemp("rig", numbered=False)
    test_rig_files.dir = d
    path = _write(d, *case)
    check_load(path, _load_rig_checked)


# ----------------------------------------------------------------------
# the seeds themselves are valid (the mutations start from real files)
def test_seeds_are_valid(tmp_path):
    import json

    for k, doc in enumerate(F.json_seeds()):
        assert isinstance(check_load(_write(tmp_path, f"s{k}.geojson", json.dumps(doc).encode())), Workspace)
    assert isinstance(check_load(_write(tmp_path, "s.txt", F.PAPER_SEED.encode())), Workspace)
    assert isinstance(check_load(_write(tmp_path, "s.poly", F.POLY_SEED.encode())), Workspace)
    _write(tmp_path, "m.png", F.room_png())
    ymap = "".join(f"{k}: {json.dumps(v) if not isinstance(v, str) else v}\n" for k, v in F.YAML_FIELDS.items())
    assert isinstance(check_load(_write(tmp_path, "m.yaml", ymap.encode())), Workspace)
    assert len(check_load(_write(tmp_path, "r.json", json.dumps(F.RIG_SEED).encode()), _load_rig_checked)) == 3


# ----------------------------------------------------------------------
# limits, each with its own message
def _error_of(path: Path, loader=load_workspace) -> str:
    with pytest.raises(InputError) as info:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            loader(path)
    _check_message(info.value, path)
    return str(info.value)


def test_pgm_header_claiming_1e10_pixels_is_refused_before_allocation(tmp_path):
    _write(tmp_path, "m.pgm", F.pgm(100000, 100000, b"\x00" * 64))
    path = _write(tmp_path, "m.yaml", b"image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                  b"occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    tracemalloc.start()
    try:
        msg = _error_of(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert "pixels" in msg and "limit" in msg, msg
    assert peak < 8 * 2**20, f"{peak / 2**20:.1f} MiB allocated before refusing"


def test_pixel_limit_below_pillows(tmp_path):
    # 6000 x 6000: under Pillow's own bomb limit (89 M), over ours (25 M): our message, no Pillow warning.
    _write(tmp_path, "m.pgm", F.pgm(6000, 6000, b"\x00" * 64))
    path = _write(tmp_path, "m.yaml", b"image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                  b"occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    assert "6000 x 6000 = 36,000,000 pixels, over the limit of 25,000,000" in _error_of(path)


def test_billion_laughs_is_refused(tmp_path):
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    lines += [f"{c}: &{c} [" + ",".join([f"*{p}"] * 9) + "]" for p, c in zip("abcdefgh", "bcdefghi")]
    lines += ["image: m.png", "resolution: 0.05", "origin: *i", "negate: 0", "occupied_thresh: 0.65", "free_thresh: 0.196"]
    path = _write(tmp_path, "m.yaml", "\n".join(lines).encode())
    assert "aliases" in _error_of(path)
    rig = _write(tmp_path, "rig.yaml", b'x: &x [0, 0]\nbeams: [{"origin": *x, "angle_deg": 0}, {"angle_deg": 45}]\n')
    assert "aliases" in _error_of(rig, load_rig)


def test_file_size_limit(tmp_path):
    from rangeloc.io.limits import ReadLimits

    path = _write(tmp_path, "m.geojson", b" " * 5000 + b'{"type": "Polygon", "coordinates": [[[0,0],[1,0],[1,1]]]}')
    assert "limit" in str(pytest.raises(InputError, load_workspace, path, limits=ReadLimits(max_file_bytes=4096)).value)
    assert load_workspace(path).n_edges == 3
    assert "not a regular file" in _error_of(Path("/dev/zero"))
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)  # opening it would block until a writer comes: refused first
    assert _error_of(fifo) == f"{fifo}: not a regular file"
    with pytest.raises(InputError, match="not a regular file"):
        occ.convert_occupancy(fifo)


def test_yaml_size_limit(tmp_path):
    rig = _write(tmp_path, "rig.yaml", b"beams: [" + b"{angle_deg: 1}, " * 20000 + b"{angle_deg: 2}]\n")
    assert "over the 256 KiB limit of a YAML file" in _error_of(rig, load_rig)
    grid = _write(tmp_path, "m.yaml", b"# padding\n" * 30000 + b"image: m.png\n")
    assert "over the 256 KiB limit of a YAML file" in _error_of(grid)


def test_vertex_limit(tmp_path):
    from rangeloc.io.limits import ReadLimits

    ring = [[math.cos(t), math.sin(t)] for t in np.linspace(0, 2 * math.pi, 200, endpoint=False)]
    import json

    path = _write(tmp_path, "m.geojson", json.dumps({"type": "Polygon", "coordinates": [ring]}).encode())
    small = ReadLimits(max_vertices=100)
    assert "more than 100 vertices" in str(pytest.raises(InputError, load_workspace, path, limits=small).value)
    txt = _write(tmp_path, "m.txt", b"1000000000000\n0 0\n1 0\n")
    assert "more than 1,000,000 vertices" in _error_of(txt)


def test_coordinate_limit_names_the_vertex(tmp_path):
    from rangeloc import tolerance as tol

    far = 2 * tol.MAX_COORDINATE
    path = _write(tmp_path, "m.txt", f"3\n0 0\n{far} 0\n0 1\n".encode())
    msg = _error_of(path)
    assert "vertex 1" in msg and "exterior ring" in msg and f"{tol.MAX_COORDINATE:g} m" in msg, msg
    near = tol.MAX_COORDINATE - 10
    ok = _write(tmp_path, "ok.txt", f"3\n{near} {near}\n{near + 1} {near}\n{near} {near + 1}\n".encode())
    assert load_workspace(ok).n_edges == 3
    # A small map reaches less far: 1 mm across, at most MAX_COORDINATE_RATIO mm from the origin.
    mm = 1e-3
    bound = tol.max_coordinate(mm * 2**0.5)
    assert bound < tol.MAX_COORDINATE
    far_mm = _write(tmp_path, "mm.txt", f"3\n{2 * bound} 0\n{2 * bound + mm} 0\n{2 * bound} {mm}\n".encode())
    assert "vertex 0" in _error_of(far_mm) and "times its size" in _error_of(far_mm)
    near_mm = _write(tmp_path, "mm2.txt", f"3\n{bound / 2} 0\n{bound / 2 + mm} 0\n{bound / 2} {mm}\n".encode())
    assert load_workspace(near_mm).n_edges == 3


def test_tiny_maps_and_subnormal_edges(tmp_path):
    from rangeloc import tolerance as tol

    sub = _write(tmp_path, "sub.poly", b"m 0 0\nl 5e-324 0\n4 3\n2 4\n0,3\nz\n")  # found by the fuzzer
    assert "edge 0 (from vertex 0 at (0, 0)) is 4.94e-324 m long" in _error_of(sub)
    tiny = _write(tmp_path, "tiny.txt", b"3\n0 0\n1e-9 0\n0 1e-9\n")
    assert f"below the {tol.MIN_MAP_SIZE:g} m" in _error_of(tiny)
    _write(tmp_path, "m.png", F.room_png())
    grid = _write(tmp_path, "m.yaml", b"image: m.png\nresolution: 1e-300\norigin: [0, 0, 0]\nnegate: 0\n"
                  b"occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    assert "cells of 1e-300 m" in _error_of(grid)  # YAML 1.2's 1e-300 is a number, as for ROS


def test_deep_nesting_and_long_integers(tmp_path):
    deep = _write(tmp_path, "deep.geojson", b'{"type": "Polygon", "coordinates": ' + b"[" * 100000 + b"]" * 100000 + b"}")
    assert "nested too deeply" in _error_of(deep)
    digits = b"1" + b"0" * 5000
    big = _write(tmp_path, "big.geojson", b'{"type": "Polygon", "coordinates": [[[0, 0], [' + digits + b", 0], [1, 1]]]}")
    assert "vertex 1" in _error_of(big)


# ----------------------------------------------------------------------
# a real interpreter, warnings as errors: the known failures stay fixed
HOSTILE = {
    "deep.geojson": b'{"type": "Polygon", "coordinates": ' + b"[" * 100000 + b"]" * 100000 + b"}",
    "huge.geojson": b'{"type": "Polygon", "coordinates": [[[0, 0], [1e308, 0], [1e308, 1e308], [0, 1e308], [0, 0]]]}',
    "near.geojson": b'{"type": "Polygon", "coordinates": [[[1.7e308, 0], [1.79e308, 0], [1.79e308, 1], [1.7e308, 0]]]}',
    "digits.geojson": b'{"type": "Polygon", "coordinates": [[[0, 0], [1' + b"0" * 5000 + b', 0], [1, 1]]]}',
    "binary.txt": bytes(range(256)),
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_cli_process_on_hostile_map(tmp_path, name):
    path = _write(tmp_path, name, HOSTILE[name])
    proc = subprocess.run(
        [sys.executable, "-W", "error", "-m", "rangeloc", "locate", str(path), "--d1", "1", "--alpha", "45", "--d2", "1"],
        capture_output=True, text=True, timeout=120,
    )
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith(f"rangeloc: error: {path}"), proc.stderr
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr


def test_cli_process_on_hostile_rig(tmp_path):
    rig = _write(tmp_path, "rig.json", b"\xff\xfe\x00garbage")
    square = Path(__file__).resolve().parents[1] / "src" / "rangeloc" / "data" / "square1.geojson"
    proc = subprocess.run(
        [sys.executable, "-W", "error", "-m", "rangeloc", "locate", str(square), "--rig", str(rig), "--readings", "1,1"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 2 and proc.stderr.splitlines() == [f"rangeloc: error: {rig}: not a text rig file (not UTF-8: byte 0)"], proc.stderr
