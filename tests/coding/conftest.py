"""Fixtures for the coding tests: the real TinyTouch files in ../shared (skip cleanly when absent) and a
writer of small hand-made coding files."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from egosim.testing.services import unavailable

SHARED = Path(os.environ.get("EGOSIM_SHARED", Path(__file__).resolve().parents[2] / ".." / "shared")).resolve()
EXPORTS = SHARED / "data" / "touchcoder_exports"


@pytest.fixture(scope="session")
def exports() -> Path:
    """../shared/data/touchcoder_exports, or skip (a failure under EGOSIM_REQUIRE_SERVICES=1, as in CI)."""
    if not EXPORTS.is_dir():
        unavailable(f"real TinyTouch codings not found at {EXPORTS} (set EGOSIM_SHARED to the shared folder)")
    return EXPORTS


@pytest.fixture()
def write(tmp_path: Path):
    """write("name.csv", text) -> the path of a new file in tmp_path (lines dedented)."""

    def make(name: str, text: str) -> Path:
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(line.strip() for line in text.strip().splitlines()) + "\n", encoding="utf-8")
        return path

    return make
