"""Rig-set files: the named designs a localizability study compares (YAML or JSON).

Format::

    rigs:
      - name: alpha 45            # optional; names must be distinct
        alpha_deg: 45             # shorthand: a rotating sensor turned by 45 degrees
      - name: offset sensor
        alpha_deg: 90
        t: [0.10, 0.0]            # beam 2's origin in beam 1's frame, metres
      - name: three readings
        alpha_deg: 90
        alpha2_deg: 90            # a third beam turned a further 90 degrees (origin t)
      - rig: side-sensor.yaml     # a rig file, relative to this file
      - name: inline
        beams:                    # the rig-file form
          - {origin: [0, 0], angle_deg: 0}
          - {origin: [0.1, 0], angle_deg: 120}

The top level is that mapping or the list alone.  Each entry holds exactly
one of: the shorthand (``alpha_deg``, or ``alpha`` in radians, with optional
``t`` and ``alpha2_deg``/``alpha2``: the same rigs as ``--alpha``, ``--t``
and ``--alpha2`` on the command line), ``beams`` (the rig-file form, see
:mod:`rangeloc.io.rigs`) or ``rig`` (a rig file's path).  Without a name a
rig is named after its shorthand (``alpha 45``), its file's stem or its
place in the list (``rig 3``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Sequence

from ..errors import InputError
from ..rig import Beam, Rig
from .rigs import load_rig, rig_from_dict

SHORTHAND = {"alpha_deg", "alpha", "t", "alpha2_deg", "alpha2"}


def rig_from_shorthand(alpha: float, t: Sequence[float] = (0.0, 0.0), alpha2: float | None = None) -> Rig:
    """The rig of ``--alpha``, ``--t`` and ``--alpha2`` (radians and metres).

    Beam 2 at origin ``t`` (body frame) turned by ``alpha``; with ``alpha2``
    a beam 3 at the same origin turned by ``alpha + alpha2``.

    Raises
    ------
    InputError
        ``alpha`` a whole turn without an offset (both beams the same ray).
    """
    tx, ty = (float(v) for v in t)
    if abs(math.remainder(alpha, 2 * math.pi)) < 1e-12 and (tx, ty) == (0.0, 0.0):
        raise InputError(f"alpha {math.degrees(alpha):g} degrees is a whole turn: without an offset t both readings are the same ray")
    beams = [Beam(), Beam((tx, ty), alpha)]
    if alpha2 is not None:
        beams.append(Beam((tx, ty), alpha + alpha2))
    return Rig(tuple(beams))


def load_rig_set(path: str | Path) -> list[tuple[str, Rig]]:
    """The named rigs of a rig-set file, in file order (see the module docstring)."""
    path = Path(path)
    name = str(path)
    if not path.is_file():
        raise InputError(f"{name}: no such rig-set file")
    yaml_file = path.suffix.lower() in (".yaml", ".yml")
    text = path.read_text(encoding="utf-8")
    try:
        if yaml_file:
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except Exception as exc:  # both parsers raise their own error types
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"{name}: not valid {'YAML' if yaml_file else 'JSON'}: {first}") from None
    return rig_set_from_data(data, name, path.parent)


def rig_set_from_data(data, name: str = "rigs", base: Path | None = None) -> list[tuple[str, Rig]]:
    """Named rigs from the parsed rig-set structure; rig files relative to ``base``."""
    if isinstance(data, dict):
        unknown = set(data) - {"rigs"}
        if unknown:
            raise InputError(f"{name}: unknown field(s) {', '.join(sorted(map(str, unknown)))} (expected 'rigs')")
        data = data.get("rigs")
    if not isinstance(data, list) or not data:
        raise InputError(f"{name}: expected a non-empty list of rigs (or an object with a 'rigs' list)")
    out: list[tuple[str, Rig]] = []
    seen: dict[str, int] = {}
    for k, entry in enumerate(data):
        where = f"{name}: rig {k + 1}"
        if not isinstance(entry, dict):
            raise InputError(f"{where}: expected an object with a name and alpha_deg, beams or rig")
        rig_name, rig = _entry(entry, where, k, base)
        if rig_name in seen:
            raise InputError(f"{where}: the name {rig_name!r} is taken by rig {seen[rig_name] + 1}: names must be distinct")
        seen[rig_name] = k
        out.append((rig_name, rig))
    return out


def _entry(entry: dict, where: str, k: int, base: Path | None) -> tuple[str, Rig]:
    unknown = set(entry) - SHORTHAND - {"name", "beams", "rig"}
    if unknown:
        raise InputError(f"{where}: unknown field(s) {', '.join(sorted(map(str, unknown)))}")
    forms = [f for f, present in (("shorthand", bool(SHORTHAND & set(entry))), ("beams", "beams" in entry), ("rig", "rig" in entry)) if present]
    if len(forms) != 1:
        raise InputError(f"{where}: give exactly one of alpha_deg (with t, alpha2_deg), beams or rig, got {', '.join(forms) or 'none'}")
    name = entry.get("name")
    if name is not None and (not isinstance(name, str) or not name.strip()):
        raise InputError(f"{where}: 'name' must be a non-empty string")
    form = forms[0]
    try:
        if form == "beams":
            rig = rig_from_dict({"beams": entry["beams"]}, where)
            default = f"rig {k + 1}"
        elif form == "rig":
            ref = entry["rig"]
            if not isinstance(ref, str):
                raise InputError(f"{where}: 'rig' must be the path of a rig file")
            path = Path(ref) if base is None or Path(ref).is_absolute() else base / ref
            rig = load_rig(path)
            default = path.stem
        else:
            rig, default = _shorthand(entry, where)
    except InputError as exc:
        message = str(exc)
        raise InputError(message if message.startswith(where) else f"{where}: {message}") from None
    return (name.strip() if name else default), rig


def _angle(entry: dict, key: str, where: str) -> float | None:
    """An angle given in degrees (``key_deg``) or radians (``key``), in radians."""
    if f"{key}_deg" in entry and key in entry:
        raise InputError(f"{where}: give '{key}_deg' or '{key}', not both")
    raw = entry.get(f"{key}_deg", entry.get(key))
    if raw is None:
        return None
    if not isinstance(raw, (int, float)) or isinstance(raw, bool) or not math.isfinite(raw):
        raise InputError(f"{where}: '{key}_deg' (or '{key}', radians) must be a finite number")
    return math.radians(raw) if f"{key}_deg" in entry else float(raw)


def _shorthand(entry: dict, where: str) -> tuple[Rig, str]:
    alpha = _angle(entry, "alpha", where)
    if alpha is None:
        raise InputError(f"{where}: the shorthand needs 'alpha_deg'")
    alpha2 = _angle(entry, "alpha2", where)
    t = entry.get("t", [0.0, 0.0])
    if (
        not isinstance(t, (list, tuple))
        or len(t) != 2
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in t)
    ):
        raise InputError(f"{where}: 't' must be [tx, ty] in metres")
    rig = rig_from_shorthand(alpha, t, alpha2)
    label = f"alpha {math.degrees(alpha):g}"
    if tuple(t) != (0, 0):
        label += f" t {t[0]:g},{t[1]:g}"
    if alpha2 is not None:
        label += f" alpha2 {math.degrees(alpha2):g}"
    return rig, label
