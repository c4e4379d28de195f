"""Structure-aware mutations of the files rangeloc reads (hypothesis strategies).

Each strategy starts from valid documents of one format and damages them the
ways real files are damaged and hostile files are built: wrong types,
missing keys, NaN / infinite / huge / subnormal numbers, empty, one-point and
two-point rings, deep nesting, truncation, random bytes.  Every strategy
returns ``(file name, bytes)`` (plus the image for occupancy grids), ready to
be written and read.  Used by ``tests/test_fuzz_readers.py`` (bounded example
counts) and ``bench/fuzz_readers.py`` (long runs).
"""

from __future__ import annotations

import io
import json
import math

from hypothesis import strategies as st

# ----------------------------------------------------------------------
# leaves: the values a mutated field may take
NASTY_FLOATS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1.7976931348623157e308, 5e-324, -0.0, 1e-300,
                1e16, 1e7, 4e6, 1e6, 1e5, 123456.789, 0.1, 3]
NASTY_TEXT_NUMBERS = ["nan", "NaN", "inf", "-inf", "Infinity", "1e400", "-1e400", "1" + "0" * 400, "1" + "0" * 5000,
                      "1e-400", "0x10", "1_000", "١٢", "--1", "1e", ".", "", "0", "-0", "1e308", "5e-324", "1e6",
                      "2e6", "9" * 30]


def json_scalars():
    return st.one_of(
        st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.sampled_from(NASTY_FLOATS),
        st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    )


#: A deeply nested array stands in the document as this marker string until
#: serialization (walking or copying the real thing would recurse as deep).
DEEP = "\u0000deep:"


def deep_list(depth: int) -> str:
    return f"{DEEP}{depth}"


def dumps(doc, max_depth: int = 10**6) -> str:
    """JSON text of a document, deep-nesting markers expanded (to at most ``max_depth``)."""
    import re

    def deep(m):
        n = min(int(m.group(1)), max_depth)
        return "[" * n + "]" * n

    return re.sub(r'"\\u0000deep:(\d+)"', deep, json.dumps(doc))


def json_values():
    """Any JSON value, with occasional deep nesting."""
    return st.one_of(
        json_scalars(),
        st.integers(1, 60000).map(deep_list),
        st.recursive(json_scalars(), lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids, max_size=4), max_leaves=8),
    )


# ----------------------------------------------------------------------
# seeds: valid documents of every JSON map flavour
SQUARE = [[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0], [-2.0, -2.0]]
HOLE = [[-0.5, -0.5], [-0.5, 0.5], [0.5, 0.5], [0.5, -0.5], [-0.5, -0.5]]
FAR = [[x + 4.0e5, y - 4.0e5] for x, y in SQUARE]  # near MAX_COORDINATE (5e5 m)


def json_seeds() -> list:
    poly = {"type": "Polygon", "coordinates": [SQUARE, HOLE]}
    return [
        poly,
        {"type": "Feature", "properties": {"name": "x"}, "geometry": poly},
        {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}, "geometry": poly},
                                                    {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [0, 0]}}]},
        {"type": "MultiPolygon", "coordinates": [[SQUARE], [[[x + 10, y] for x, y in SQUARE]]]},
        {"scene_boundary": [[2.0, 8.0], [6.0, 6.0], [8.0, 6.0], [12.0, 8.0], [11.0, 1.0], [1.0, 1.0]],
         "holes": [[[4.0, 3.0], [5.0, 3.0], [5.0, 4.0], [4.0, 4.0]]]},
        {"type": "Polygon", "coordinates": [FAR]},
    ]


def _paths(doc, prefix=()):
    """Every (path, value) in a JSON document, root first."""
    yield prefix, doc
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, prefix + (i,))


def _copy(doc):
    return json.loads(json.dumps(doc))


def _set(doc, path, value):
    if not path:
        return value
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return doc


def _delete(doc, path):
    if not path:
        return None
    node = doc
    for p in path[:-1]:
        node = node[p]
    del node[path[-1]]
    return doc


@st.composite
def mutated_json(draw):
    """A JSON map document with a few structure-aware mutations applied."""
    doc = _copy(draw(st.sampled_from(json_seeds())))
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in _paths(doc)]
        path = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["replace", "replace", "delete", "ring", "scale", "truncate_list"]))
        try:
            if op == "replace":
                doc = _set(doc, path, draw(json_values()))
            elif op == "delete":
                doc = _delete(doc, path)
            elif op == "ring":  # empty, one-point, two-point, repeated-point, collinear rings
                ring = draw(st.sampled_from([[], [[0, 0]], [[0, 0], [1, 1]], [[0, 0], [0, 0], [0, 0]],
                                             [[0, 0], [1, 0], [2, 0]], [[0, 0], [1, 0], [1, 1], [0, 0], [0, 0]],
                                             [[0, 0], [1, 1], [1, 0], [0, 1]]]))
                doc = _set(doc, path, ring)
            elif op == "scale":  # every number below the path times a factor (huge, tiny, negative)
                f = draw(st.sampled_from([1e300, 1e200, 1e7, 2e6, 1e-300, -1.0, 0.0, 1e-9]))
                node = _copy(dict(_paths(doc))[path])
                for sub, v in list(_paths(node)):
                    if isinstance(v, (int, float)) and not isinstance(v, bool):
                        node = _set(node, sub, v * f)
                doc = _set(doc, path, node)
            elif op == "truncate_list":
                node = dict(_paths(doc))[path]
                if isinstance(node, list) and node:
                    del node[draw(st.integers(0, len(node) - 1)):]
        except (KeyError, IndexError, TypeError):
            pass  # the path moved under an earlier mutation
    text = dumps(doc)  # NaN / Infinity as JavaScript literals, as other tools write them
    data = text.encode()
    tail = draw(st.sampled_from(["none", "none", "truncate", "flip", "prefix"]))
    if tail == "truncate" and data:
        data = data[: draw(st.integers(0, len(data) - 1))]
    elif tail == "flip" and data:
        k = draw(st.integers(0, len(data) - 1))
        data = data[:k] + bytes([draw(st.integers(0, 255))]) + data[k + 1:]
    elif tail == "prefix":
        data = draw(st.sampled_from([b"\xef\xbb\xbf", b"\xff\xfe", b"  \n", b"\x00"])) + data
    name = draw(st.sampled_from(["map.geojson", "map.json", "scene.json"]))
    return name, data


@st.composite
def random_bytes_file(draw):
    """Bytes of no format at all, under any of the map file names."""
    data = draw(st.one_of(st.binary(max_size=300), st.text(max_size=200).map(str.encode),
                          st.sampled_from([b"[" * 100000, b"{" * 50000, b'{"a":' * 20000, b"\n" * 1000, b""])))
    name = draw(st.sampled_from(["map.geojson", "map.json", "map.txt", "map.poly", "map"]))
    return name, data


# ----------------------------------------------------------------------
# the text formats
PAPER_SEED = "5\n0 0\n4 0\n4 3\n2 4\n0 3\n1\n4\n1 1\n2 1\n2 2\n1 2\n"
POLY_SEED = "m 0 0\nl 4 0\n4 3\n2 4\n0,3\nz\n"


@st.composite
def mutated_text(draw):
    """The paper's text format or a .poly list, with token and line mutations."""
    kind = draw(st.sampled_from(["txt", "poly"]))
    lines = [ln.split() for ln in (PAPER_SEED if kind == "txt" else POLY_SEED).splitlines()]
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["token", "token", "delete", "duplicate", "insert", "count"]))
        i = draw(st.integers(0, len(lines) - 1)) if lines else 0
        if op == "token" and lines and lines[i]:
            j = draw(st.integers(0, len(lines[i]) - 1))
            lines[i][j] = draw(st.one_of(st.sampled_from(NASTY_TEXT_NUMBERS), st.text(max_size=6).filter(lambda t: "\n" not in t and "\r" not in t)))
        elif op == "delete" and lines:
            del lines[i]
        elif op == "duplicate" and lines:
            lines.insert(i, list(lines[i]))
        elif op == "insert":
            lines.insert(i, draw(st.lists(st.sampled_from(NASTY_TEXT_NUMBERS + ["1", "2", "x"]), max_size=3)))
        elif op == "count":  # a vertex count claiming far more (or fewer) vertices than follow
            lines.insert(0 if not lines else i, [draw(st.sampled_from(["0", "1", "2", "3", "-1", "1000000000000", "99999999999999999999999"]))])
    text = "\n".join(" ".join(t) for t in lines) + "\n"
    data = text.encode("utf-8", "surrogatepass")
    if draw(st.booleans()) and data:
        data = data[: draw(st.integers(0, len(data)))]
    return (f"map.{kind}", data)


# ----------------------------------------------------------------------
# occupancy grids: YAML + image
def pgm(width: int, height: int, pixels: bytes | None = None, maxval: int = 255) -> bytes:
    """A binary PGM (P5); ``pixels`` may be short of what the header declares."""
    if pixels is None:
        pixels = bytes([254]) * (width * height)
    return f"P5\n{width} {height}\n{maxval}\n".encode() + pixels


def room_png(h: int = 12, w: int = 16, mode: str = "L") -> bytes:
    import numpy as np
    from PIL import Image

    a = np.full((h, w), 254, np.uint8)
    a[0, :] = a[-1, :] = a[:, 0] = a[:, -1] = 0
    a[h // 2, w // 2] = 0
    im = Image.fromarray(a)
    if mode != "L":
        im = im.convert(mode)
    buf = io.BytesIO()
    im.save(buf, format="PNG")
    return buf.getvalue()


YAML_FIELDS = {
    "image": "m.png",
    "resolution": 0.05,
    "origin": [-0.5, -0.4, 0.0],
    "negate": 0,
    "occupied_thresh": 0.65,
    "free_thresh": 0.196,
}
YAML_VALUES = ["nan", ".nan", ".inf", "-.inf", "1e400", "1.0e+400", "1" + "0" * 5000, "0", "-1", "[]", "{}", "[1, 2]",
               "[1, 2, 3, 4]", "[.nan, 0, 0]", "[1.0e+300, 0, 0]", "[2.0e+6, 0, 0]", "''", "~", "yes", "2001-01-01",
               "2001-13-45", "!!binary aGVsbG8=", "!!python/object:os.system ls", "&a [1, 2]", "*a", "{a: *b}",
               "/dev/zero", "/etc", "m.pgm", "nonexistent.png", "../m.png", "\"m.png\"", "1.0e-300", "5e-324",
               "[" * 5000 + "]" * 5000, "trinary", "raw", "scale", "Raw", '"\\xff"']


@st.composite
def mutated_occupancy(draw):
    """(yaml bytes, image file name, image bytes): a map_server map with mutations."""
    fields = {k: json.dumps(v) if not isinstance(v, str) else v for k, v in YAML_FIELDS.items()}
    image_name = "m.png"
    image = draw(st.sampled_from(["png", "png_rgba", "png_p", "pgm", "pgm_bomb", "pgm_big", "pgm_short", "pgm_16",
                                  "random", "truncated_png", "empty"]))
    if image == "png":
        data = room_png()
    elif image == "png_rgba":
        data = room_png(mode="RGBA")
    elif image == "png_p":
        data = room_png(mode="P")
    elif image == "truncated_png":
        full = room_png(40, 50)
        data = full[: draw(st.integers(0, len(full) - 1))]
    else:
        image_name = "m.pgm"
        fields["image"] = "m.pgm"
        if image == "pgm":
            data = pgm(16, 12, bytes([254] * 16 + ([0] + [254] * 14 + [0]) * 10 + [254] * 16))
        elif image == "pgm_bomb":  # the header claims 10^5 x 10^5 pixels
            data = pgm(100000, 100000, b"\x00" * 64)
        elif image == "pgm_big":
            data = pgm(draw(st.sampled_from([5001, 20000, 2**31 - 1])), draw(st.sampled_from([5001, 30000, 1])), b"\xfe" * 64)
        elif image == "pgm_short":
            data = pgm(40, 30, b"\xfe" * draw(st.integers(0, 1199)))
        elif image == "pgm_16":
            data = pgm(8, 8, b"\x00\x01" * 64, maxval=65535)
        elif image == "random":
            data = draw(st.binary(max_size=200))
        else:
            data = b""
    for _ in range(draw(st.integers(0, 3))):
        key = draw(st.sampled_from(sorted(YAML_FIELDS) + ["mode", "extra"]))
        op = draw(st.sampled_from(["replace", "replace", "delete"]))
        if op == "delete":
            fields.pop(key, None)
        else:
            fields[key] = draw(st.sampled_from(YAML_VALUES))
    lines = [f"{k}: {v}" for k, v in fields.items()]
    if draw(st.integers(0, 5)) == 0:  # billion laughs
        lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]'] + [
            f"{c}: &{c} [" + ",".join([f"*{p}"] * 9) + "]" for p, c in zip("abcdefgh", "bcdefghi")
        ] + [ln for ln in lines if not ln.startswith("origin")] + ["origin: *i"]
    text = "\n".join(lines) + "\n"
    ydata = text.encode()
    if draw(st.integers(0, 6)) == 0 and ydata:
        ydata = ydata[: draw(st.integers(0, len(ydata)))]
    return ydata, image_name, data


# ----------------------------------------------------------------------
# rig files
RIG_SEED = {"beams": [{"origin": [0, 0], "angle_deg": 0}, {"origin": [0.1, -0.05], "angle_deg": 60},
                      {"angle": 2.0}]}


@st.composite
def mutated_rig(draw):
    """(file name, bytes) of a rig file, JSON or YAML, mutated."""
    doc = _copy(RIG_SEED)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in _paths(doc)]
        path = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["replace", "replace", "delete", "many"]))
        try:
            if op == "replace":
                doc = _set(doc, path, draw(json_values()))
            elif op == "delete":
                doc = _delete(doc, path)
            else:  # many beams (5,000 in JSON only: PyYAML takes seconds over them)
                doc = {"beams": [{"origin": [0, 0], "angle_deg": k * 0.5} for k in range(draw(st.sampled_from([3, 300, 5000])))]}
        except (KeyError, IndexError, TypeError):
            pass
    yaml_file = draw(st.booleans()) and len(doc.get("beams", ()) if isinstance(doc, dict) and isinstance(doc.get("beams"), list) else ()) < 1000
    # JSON is YAML too (almost: NaN and Infinity are strings there).  PyYAML is pure Python:
    # 3,000 levels are as refused as 60,000 (its limit is the interpreter's, ~1,000) and much faster.
    text = dumps(doc, 3000 if yaml_file else 10**6)
    if yaml_file and draw(st.integers(0, 4)) == 0:
        text = 'x: &x [1, 2]\nbeams: [{"origin": *x, "angle_deg": 0}, {"angle_deg": 45}]\n'
    data = text.encode()
    if draw(st.integers(0, 5)) == 0 and data:
        data = data[: draw(st.integers(0, len(data)))]
    return ("rig.yaml" if yaml_file else "rig.json"), data
