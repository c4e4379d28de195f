"""Rig files: ``{"beams": [{"origin": [x, y], "angle_deg": a}, ...]}`` in JSON or YAML.

Each beam has an ``origin`` (metres, in beam 1's frame: x along beam 1's ray,
y to its left; default [0, 0]) and a direction, ``angle_deg`` (degrees) or
``angle`` (radians), counter-clockwise from beam 1's ray.  Beam 1 must have
origin [0, 0] and angle 0.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..errors import InputError
from ..rig import Beam, Rig


def load_rig(path: str | Path) -> Rig:
    path = Path(path)
    name = str(path)
    if not path.is_file():
        raise InputError(f"{name}: no such rig file")
    text = path.read_text(encoding="utf-8")
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except Exception as exc:  # both parsers raise their own error types
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{name}: not valid {'YAML' if path.suffix.lower() in ('.yaml', '.yml') else 'JSON'}: {first}") from None
    return rig_from_dict(data, name)


def rig_from_dict(data, name: str = "rig") -> Rig:
    """A :class:`Rig` from the rig-file structure (already parsed)."""
    if not isinstance(data, dict) or not isinstance(data.get("beams"), list):
        raise InputError(f"{name}: expected an object with a 'beams' list")
    beams = []
    for k, b in enumerate(data["beams"]):
        where = f"{name}: beam {k + 1}"
        if not isinstance(b, dict):
            raise InputError(f"{where}: expected an object with 'origin' and 'angle_deg'")
        unknown = set(b) - {"origin", "angle_deg", "angle"}
        if unknown:
            raise InputError(f"{where}: unknown field(s) {', '.join(sorted(unknown))}")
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
        beams.append(Beam((float(origin[0]), float(origin[1])), angle))
    try:
        return Rig(tuple(beams))
    except InputError as exc:
        raise InputError(f"{name}: {exc}") from None
