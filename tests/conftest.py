"""Shared test fixtures: where the reference maps are."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: ../shared beside the repository (read-only reference data: maps, the paper).
SHARED = ROOT.parent / "shared"
MAPS = SHARED / "maps"


@pytest.fixture(scope="session")
def maps_dir() -> Path:
    assert MAPS.is_dir(), f"reference maps not found at {MAPS}"
    return MAPS
