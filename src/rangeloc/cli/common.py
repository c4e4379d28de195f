"""Argument types and helpers shared by the sub-commands."""

from __future__ import annotations

import argparse
import math

from ..errors import InputError


def number(text: str) -> float:
    """A finite float (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def numbers(count: int | None = None):
    """Comma-separated finite floats, e.g. ``-0.1,0.05`` (argparse type)."""

    def parse(text: str) -> tuple[float, ...]:
        parts = [p for p in text.replace(" ", "").split(",")]
        if any(p == "" for p in parts):
            raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")
        values = tuple(number(p) for p in parts)
        if count is not None and len(values) != count:
            raise argparse.ArgumentTypeError(f"expected {count} comma-separated numbers, got {text!r}")
        return values

    return parse


def join_negative_values(argv: list[str]) -> list[str]:
    """Turn ``--t -0.1,0.05`` into ``--t=-0.1,0.05``.

    argparse reads a value that starts with ``-`` and is not a plain number
    (``-0.1,0.05``) as an option; every option of ours that takes such a
    value takes exactly one.
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        if a.startswith("--") and "=" not in a and len(nxt) > 1 and nxt[0] == "-" and (nxt[1].isdigit() or nxt[1] == "."):
            out.append(f"{a}={nxt}")
            i += 2
        else:
            out.append(a)
            i += 1
    return out


def require(condition: bool, message: str) -> None:
    if not condition:
        raise InputError(message)
