"""Rig files: ``{"beams": [{"origin": [x, y], "angle_deg": a}, ...]}`` in JSON or YAML.

Each beam has an ``origin`` (metres, in beam 1's frame: x along beam 1's ray,
y to its left; default [0, 0]) and a direction, ``angle_deg`` (degrees) or
``angle`` (radians), counter-clockwise from beam 1's ray.  Beam 1 must have
origin [0, 0] and angle 0.
"""

from __future__ import annotations

import math
from pathlib import Path

from .. import tolerance as tol
from ..errors import InputError
from ..rig import Beam, Rig
from .limits import DEFAULT_LIMITS, ReadLimits, decode_text, describe, parse_json, parse_yaml, read_bytes


def load_rig(path: str | Path, *, limits: ReadLimits = DEFAULT_LIMITS) -> Rig:
    """Read a rig file (JSON, or YAML for ``.yaml``/``.yml``) into a :class:`~rangeloc.rig.Rig`.

    Raises
    ------
    InputError
        One line naming the file and the problem (unreadable, malformed, over
        ``limits``, or a beam that is not a valid beam).
    """
    path = Path(path)
    name = str(path)
    if not path.is_file():
        raise InputError(f"{name}: no such rig file" if not path.exists() else f"{name}: not a regular file")
    text = decode_text(read_bytes(path, name, "", limits), name, "rig file")
    if path.suffix.lower() in (".yaml", ".yml"):
        data = parse_yaml(text, name, limits=limits)
    else:
        data = parse_json(text, name)
    return rig_from_dict(data, name, limits)


def rig_from_dict(data, name: str = "rig", limits: ReadLimits = DEFAULT_LIMITS) -> Rig:
    """A :class:`Rig` from the rig-file structure (already parsed)."""
    if not isinstance(data, dict) or not isinstance(data.get("beams"), list):
        raise InputError(f"{name}: expected an object with a 'beams' list")
    if len(data["beams"]) > limits.max_beams:
        raise InputError(f"{name}: {len(data['beams']):,} beams, over the limit of {limits.max_beams} beams in a rig file")
    beams = []
    for k, b in enumerate(data["beams"]):
        where = f"{name}: beam {k + 1}"
        if not isinstance(b, dict):
            raise InputError(f"{where}: expected an object with 'origin' and 'angle_deg'")
        unknown = set(b) - {"origin", "angle_deg", "angle"}
        if unknown:
            raise InputError(f"{where}: unknown field(s) {', '.join(sorted(describe(k) for k in unknown))}")
        origin = b.get("origin", [0.0, 0.0])
        if (
            not isinstance(origin, (list, tuple))
            or len(origin) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in origin)
        ):
            raise InputError(f"{where}: 'origin' must be [x, y] in metres")
        if "angle_deg" in b and "angle" in b:
            raise InputError(f"{where}: give 'angle_deg' or 'angle', not both")
        raw = b.get("angle_deg", b.get("angle", 0.0 if k == 0 else None))
        if raw is None:
            raise InputError(f"{where}: missing 'angle_deg'")
        if not isinstance(raw, (int, float)) or isinstance(raw, bool):
            raise InputError(f"{where}: the angle must be a number")
        angle = math.radians(raw) if "angle_deg" in b else float(raw)
        if not all(math.isfinite(v) for v in (*origin, angle)):
            raise InputError(f"{where}: origin and angle must be finite numbers")
        if max(abs(origin[0]), abs(origin[1])) > tol.MAX_COORDINATE:
            raise InputError(f"{where}: origin {describe(origin)} is beyond the {tol.MAX_COORDINATE:g} m the solver's tolerances hold for")
        beams.append(Beam((float(origin[0]), float(origin[1])), angle))
    try:
        return Rig(tuple(beams))
    except InputError as exc:
        raise InputError(f"{name}: {exc}") from None
