"""What the readers accept, and the guarded primitives that enforce it.

Every reader (maps, occupancy grids, rigs) reads its files through these
functions, so that hostile or broken input ends in one
:class:`~rangeloc.errors.InputError` line naming the file and the problem:
never a traceback, a warning, a hang or unbounded memory.  (The scan-file
reader of the scan issue belongs here too, with a ``mutated_scan`` strategy
in ``tests/fuzz_inputs.py`` and a fuzz test beside ``test_rig_files`` in
``tests/test_fuzz_readers.py``.)

* :func:`read_bytes`: at most ``max_file_bytes`` (checked on the size the
  file claims *and* while reading, so that ``/dev/zero`` or a growing file
  cannot fill memory);
* :func:`decode_text`: UTF-8 or a clear refusal;
* :func:`parse_json`: the standard library's parser, with nesting too deep
  for it, integers too long to convert and other parser failures turned
  into one-line errors (long integers become floats: ``1e400`` written out
  in digits is then refused as non-finite, with its vertex named);
* :func:`parse_yaml`: PyYAML's safe loader without aliases (a handful of
  anchors can otherwise expand into billions of nodes, "billion laughs"),
  with the same guards;
* :func:`describe`: a bounded ``repr`` for error messages (the offending
  value may be a list nested ten thousand deep).

The limits themselves are a :class:`ReadLimits`; :data:`DEFAULT_LIMITS` is
what the CLI and :func:`rangeloc.load_workspace` use.
"""

from __future__ import annotations

import json
import os
import re
import reprlib
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError


@dataclass(frozen=True)
class ReadLimits:
    """Bounds on what a reader accepts (beyond them: a one-line error).

    Attributes
    ----------
    max_file_bytes : int
        Largest file read (map, YAML, image, rig): 64 MiB.  A GeoJSON map of
        a million vertices is about 40 MB.
    max_vertices : int
        Most vertices in one map (all rings together): 1,000,000.
    max_pixels : int
        Most pixels (width x height) of an occupancy-grid image: 25 million
        (5,000 x 5,000 cells; a 250 m x 250 m floor at 5 cm).  Checked on the
        image header, before any pixel is decoded.
    max_beams : int
        Most beams in a rig file: 256.
    max_yaml_bytes : int
        Largest YAML file (map_server metadata, rigs): 256 KiB.  They are a
        few hundred bytes in practice, and YAML is parsed in pure Python
        (about 25 KB per second's work on this machine: libyaml's faster
        parser crashes the interpreter on deeply nested input).
    """

    max_file_bytes: int = 64 * 1024 * 1024
    max_vertices: int = 1_000_000
    max_pixels: int = 25_000_000
    max_beams: int = 256
    max_yaml_bytes: int = 256 * 1024


DEFAULT_LIMITS = ReadLimits()

#: Decimal digits an integer may have before it is read as a float instead
#: (Python refuses to convert integers of more than 4,300 digits, and floats
#: beyond 1e308 are infinite anyway).
_INT_DIGITS = 18

_repr = reprlib.Repr()
_repr.maxlevel = 3
_repr.maxlist = _repr.maxtuple = _repr.maxdict = 4
_repr.maxstring = _repr.maxother = 40


def describe(value) -> str:
    """A short, bounded ``repr`` of a value for an error message."""
    try:
        return _repr.repr(value)
    except RecursionError:  # pragma: no cover - reprlib bounds the depth
        return f"<{type(value).__name__}>"


def _size(n: int) -> str:
    if n >= 2**20:
        return f"{n / 2**20:.0f} MiB"
    return f"{n / 2**10:.0f} KiB" if n >= 2**10 else f"{n} bytes"


def read_bytes(path: Path, src: str, what: str = "", limits: ReadLimits = DEFAULT_LIMITS,
               error: type[InputError] = InputError) -> bytes:
    """The bytes of a file, at most ``limits.max_file_bytes`` of them.

    ``src`` names the file the user gave (for messages), ``what`` what this
    file is to it (e.g. ``"image: "``).
    """
    cap = limits.max_file_bytes
    path = Path(path)
    if path.exists() and not path.is_file() and not path.is_dir():
        # A FIFO would block the open() until someone writes to it; a device may never end.
        raise error(f"{src}: {what}{path} is not a regular file" if what else f"{src}: not a regular file")
    try:
        with open(path, "rb") as fh:
            if os.fstat(fh.fileno()).st_size > cap:
                data = None  # refused below, without reading it
            else:
                # In pieces: a file may grow while it is read, or claim no size at all.
                chunks, total = [], 0
                while total <= cap:
                    chunk = fh.read(min(1 << 20, cap + 1 - total))
                    if not chunk:
                        break
                    chunks.append(chunk)
                    total += len(chunk)
                data = b"".join(chunks)
    except FileNotFoundError:
        raise error(f"{src}: {what}no such file" + (f" {path}" if what else "")) from None
    except IsADirectoryError:
        raise error(f"{src}: {what}{path} is a directory, not a file") from None
    except OSError as exc:
        raise error(f"{src}: {what}cannot read {path}: {exc.strerror or exc}") from None
    if data is None or len(data) > cap:
        raise error(f"{src}: {what}{path.name} is larger than the {_size(cap)} limit of a file rangeloc reads")
    return data


def decode_text(data: bytes, src: str, kind: str, error: type[InputError] = InputError) -> str:
    """UTF-8 text (a leading byte-order mark is dropped), or a one-line error."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{src}: not a text {kind} (not UTF-8: byte {exc.start})") from None


def _json_int(text: str):
    return int(text) if len(text.lstrip("-")) <= _INT_DIGITS else float(text)


def parse_json(text: str, src: str, error: type[InputError] = InputError):
    """``json.loads`` with every parser failure as a one-line ``error``."""
    try:
        return json.loads(text, parse_int=_json_int)
    except json.JSONDecodeError as exc:
        raise error(f"{src}: invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}") from None
    except RecursionError:
        raise error(f"{src}: invalid JSON: nested too deeply") from None
    except (ValueError, OverflowError) as exc:  # pragma: no cover - parse_int covers the known cases
        raise error(f"{src}: invalid JSON: {str(exc).splitlines()[0]}") from None


def _safe_loader():
    import yaml

    class Loader(yaml.SafeLoader):
        """The safe loader without aliases, reading long integers as floats."""

        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()
                raise yaml.composer.ComposerError(
                    None, None, "YAML aliases (*name) are not accepted in rangeloc files", event.start_mark
                )
            return super().compose_node(parent, index)

        def construct_yaml_int(self, node):
            digits = str(node.value).replace("_", "").lstrip("+-")
            if len(digits) > _INT_DIGITS and digits.isdigit():
                return float(str(node.value).replace("_", ""))
            return super().construct_yaml_int(node)

    Loader.add_constructor("tag:yaml.org,2002:int", Loader.construct_yaml_int)
    # YAML 1.1 (PyYAML) reads 1e-6 as a string; YAML 1.2 and ROS's yaml-cpp read a number.
    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float", re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"), list("-+0123456789")
    )
    return Loader


_LOADER = None


def parse_yaml(text: str, src: str, error: type[InputError] = InputError, limits: ReadLimits = DEFAULT_LIMITS):
    """``yaml.load`` with the safe loader, no aliases, every failure as a one-line ``error``."""
    import yaml

    if len(text) > limits.max_yaml_bytes:
        raise error(f"{src}: a YAML file of {_size(len(text.encode()))}, over the {_size(limits.max_yaml_bytes)} limit of a YAML file rangeloc reads")

    global _LOADER
    if _LOADER is None:
        _LOADER = _safe_loader()
    try:
        return yaml.load(text, Loader=_LOADER)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1} column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or (str(exc).splitlines() or [type(exc).__name__])[0]
        raise error(f"{src}: invalid YAML{where}: {problem}") from None
    except RecursionError:
        raise error(f"{src}: invalid YAML: nested too deeply") from None
    except (ValueError, OverflowError, TypeError) as exc:  # a constructor's own failure (e.g. a bad date)
        raise error(f"{src}: invalid YAML: {(str(exc).splitlines() or [type(exc).__name__])[0]}") from None
