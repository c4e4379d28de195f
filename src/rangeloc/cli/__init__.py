"""The ``rangeloc`` command line.

Each sub-command lives in its own module exposing ``register(subparsers)``;
the parser it adds sets ``func(args) -> int``.  Degrees on the command line,
radians everywhere else.  Bad input (any :class:`rangeloc.errors.InputError`,
unreadable files) prints one line ``rangeloc: error: ...`` and exits 2.
"""

from __future__ import annotations

import argparse
import sys
from importlib import import_module

from ..errors import InputError

#: Sub-command modules, in the order ``rangeloc --help`` lists them.
COMMANDS = ["locate", "simulate", "demo", "convert", "figures", "view", "study"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit status 2 (argparse's own convention)
        self.exit(2, f"rangeloc: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="rangeloc",
        description="Where can a range sensor be in a polygonal map, given a few distance readings?",
    )
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"rangeloc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        try:
            module = import_module(f".{name}", __name__)
        except ModuleNotFoundError as exc:
            if exc.name == f"{__name__}.{name}":
                continue  # a command not shipped in this build
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from .common import join_negative_values

    parser = build_parser()
    args = parser.parse_args(join_negative_values(list(sys.argv[1:] if argv is None else argv)))
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"rangeloc: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `rangeloc locate ... --json - | head`
        return 0
    except (OSError, UnicodeDecodeError) as exc:
        print(f"rangeloc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
