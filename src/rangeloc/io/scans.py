"""Laser scans (``sensor_msgs/LaserScan``) from YAML, JSON or a ROS 1 / ROS 2 bag.

* YAML: what ``ros2 topic echo --once /scan`` (or ``rostopic echo -n 1``)
  prints -- ``header``, ``angle_min``, ..., ``ranges`` with ``.inf`` and
  ``.nan``, ``intensities``, and a closing ``---`` line; the first document
  of the file is read.
* JSON: the same fields as an object; non-finite ranges as ``null`` (no
  return), or the strings ``"inf"``, ``"-inf"``, ``"nan"`` (also the bare
  ``Infinity``/``NaN`` that Python's json module writes).
* Bags: ROS 1 ``.bag`` files and ROS 2 bag directories (or their ``.db3`` /
  ``.mcap`` file), read with the ``rosbags`` package (no ROS install):
  message ``index`` (from 0) of ``topic``.

Fields other than the scan's (``header``, ``time_increment``, ``scan_time``)
are accepted and ignored.  Every problem is one :class:`InputError` line
naming the file.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..errors import InputError
from ..scan import LaserScan
from .limits import DEFAULT_LIMITS, ReadLimits, decode_text, parse_json, parse_yaml, read_bytes

__all__ = ["load_scan", "load_bag_scan", "scan_from_dict"]

FIELDS = ("angle_min", "angle_max", "angle_increment", "range_min", "range_max", "ranges")
_KNOWN = set(FIELDS) | {"intensities", "header", "time_increment", "scan_time"}
_WORDS = {"inf": math.inf, "+inf": math.inf, "-inf": -math.inf, "infinity": math.inf, "-infinity": -math.inf, "nan": math.nan,
          ".inf": math.inf, "-.inf": -math.inf, ".nan": math.nan}


def _number(v, name: str, where: str) -> float:
    if isinstance(v, bool):
        raise InputError(f"{where}: {name} must be a number, got {v!r}")
    if isinstance(v, (int, float)):
        return float(v)
    if v is None:
        return math.nan
    if isinstance(v, str) and v.strip().lower() in _WORDS:
        return _WORDS[v.strip().lower()]
    raise InputError(f"{where}: {name} must be a number, got {v!r}")


def scan_from_dict(data, name: str = "scan") -> LaserScan:
    """A :class:`LaserScan` from the message's fields (already parsed)."""
    if not isinstance(data, dict):
        raise InputError(f"{name}: expected a LaserScan message (an object with {', '.join(FIELDS)})")
    missing = [f for f in FIELDS if f not in data]
    if missing:
        raise InputError(f"{name}: missing field(s) {', '.join(missing)} of a LaserScan message")
    unknown = sorted(str(k) for k in set(data) - _KNOWN)
    if unknown:
        raise InputError(f"{name}: unknown field(s) {', '.join(unknown[:4])} (a LaserScan message has {', '.join(FIELDS)}, intensities)")
    values = {f: _number(data[f], f, name) for f in FIELDS[:5]}
    arrays = {}
    for f in ("ranges", "intensities"):
        seq = data.get(f, [])
        if seq is None:
            seq = []
        if isinstance(seq, str):
            raise InputError(f"{name}: {f} is not a list ({seq[:40]!r}); echo the full message (ros2 topic echo --full-length)")
        if not isinstance(seq, (list, tuple)):
            raise InputError(f"{name}: {f} must be a list of numbers")
        out = []
        for k, v in enumerate(seq):
            out.append(_number(v, f"{f}[{k}]", name))
        arrays[f] = out
    return LaserScan(**values, ranges=arrays["ranges"], intensities=arrays["intensities"], source=name)


def _first_document(text: str) -> str:
    """The first YAML document: ``ros2 topic echo`` ends each message with a ``---`` line."""
    lines = text.splitlines()
    out: list[str] = []
    started = False
    for line in lines:
        if line.strip() == "---":
            if started:
                break
            continue
        if line.strip() and not line.lstrip().startswith("#"):
            started = True
        out.append(line)
    return "\n".join(out) + "\n"


def load_scan(path: str | Path, *, limits: ReadLimits = DEFAULT_LIMITS) -> LaserScan:
    """Read a scan file: YAML (``.yaml``/``.yml``/``.txt``, or anything not JSON) or JSON (``.json``).

    Raises
    ------
    InputError
        One line naming the file and the problem.
    """
    path = Path(path)
    name = str(path)
    if not path.exists():
        raise InputError(f"{name}: no such scan file")
    if not path.is_file():
        raise InputError(f"{name}: not a regular file")
    text = decode_text(read_bytes(path, name, "", limits), name, "scan file")
    if path.suffix.lower() == ".json":
        data = parse_json(text, name)
    else:
        data = parse_yaml(_first_document(text), name, limits=limits)
    return scan_from_dict(data, name)


def _bag_paths(path: Path) -> Path:
    # A ROS 2 bag is a directory with metadata.yaml; its storage file alone names the directory.
    if path.is_file() and path.suffix.lower() in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        return path.parent
    return path


def load_bag_scan(path: str | Path, topic: str = "/scan", index: int = 0) -> LaserScan:
    """Message ``index`` (from 0) on ``topic`` of a ROS 1 or ROS 2 bag, as a :class:`LaserScan`.

    Raises
    ------
    InputError
        No such bag, a bag rosbags cannot read, no such topic (the topics are
        listed), a topic that is not ``sensor_msgs/LaserScan``, or an index
        past the end.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    name = str(path)
    if not path.exists():
        raise InputError(f"{name}: no such bag")
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise InputError(f"{name}: the message index must be an integer >= 0, got {index!r}")
    try:
        reader = AnyReader([_bag_paths(path)], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except Exception as exc:  # rosbags raises its own error classes per format
        first = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise InputError(f"{name}: not a readable ROS bag ({first})") from None
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            topics = sorted({c.topic for c in reader.connections})
            listed = ", ".join(topics[:8]) + (", ..." if len(topics) > 8 else "")
            raise InputError(f"{name}: no topic {topic!r} in the bag (topics: {listed or 'none'})")
        types = {c.msgtype for c in conns}
        if not types <= {"sensor_msgs/msg/LaserScan", "sensor_msgs/LaserScan"}:
            raise InputError(f"{name}: topic {topic!r} carries {', '.join(sorted(types))}, not sensor_msgs/LaserScan")
        count = sum(c.msgcount for c in conns)
        if index >= count:
            raise InputError(f"{name}: topic {topic!r} has {count} message(s); index {index} is past the end")
        for k, (conn, _, raw) in enumerate(reader.messages(connections=conns)):
            if k == index:
                try:
                    msg = reader.deserialize(raw, conn.msgtype)
                except Exception as exc:
                    first = (str(exc).splitlines() or [type(exc).__name__])[0]
                    raise InputError(f"{name}: message {index} on {topic!r} cannot be decoded ({first})") from None
                return LaserScan(
                    float(msg.angle_min), float(msg.angle_max), float(msg.angle_increment), float(msg.range_min),
                    float(msg.range_max), [float(v) for v in msg.ranges], [float(v) for v in msg.intensities],
                    source=f"{name} {topic}[{index}]",
                )
        raise InputError(f"{name}: topic {topic!r} ended before message {index}")
    finally:
        reader.close()
