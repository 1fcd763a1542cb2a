"""Fixtures for the importer tests: where the shared real data lives (skip cleanly when it is absent; under EGOSIM_REQUIRE_SERVICES=1, as in CI, fail)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from egosim.testing.services import unavailable

SHARED = Path(os.environ.get("EGOSIM_SHARED", Path(__file__).resolve().parents[2] / ".." / "shared")).resolve()
DATA = SHARED / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    if not DATA.is_dir():
        unavailable(f"shared data not found at {DATA} (set EGOSIM_SHARED)")
    return DATA


@pytest.fixture(scope="session")
def shared():
    """shared("rel/path") -> the shared data file, or skip the test that needs it."""

    def find(rel: str) -> Path:
        p = DATA / rel
        if not p.exists():
            unavailable(f"shared data file {rel} not found under {DATA} (set EGOSIM_SHARED)")
        return p

    return find
