"""Shared fixtures: the Pose2Sim demo session (from ../shared; skipped when absent, a failure in CI) and synthetic camera rigs."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from egosim.testing.services import unavailable
from egosim.triangulation import Camera
from egosim.triangulation.synthetic import ring_rig

SHARED = Path(os.environ.get("EGOSIM_SHARED", Path(__file__).resolve().parents[2] / ".." / "shared")).resolve()
DEMO = SHARED / "data" / "pose2sim_demo" / "S00_Demo_Session"
TRIAL = DEMO / "S00_P00_SingleParticipant" / "S00_P00_T01_BalancingTrial"


@pytest.fixture(scope="session")
def demo() -> Path:
    if not (TRIAL / "pose").is_dir():
        unavailable(f"the Pose2Sim demo is not at {DEMO} (set EGOSIM_SHARED to the shared data folder)")
    return DEMO


@pytest.fixture(scope="session")
def shared_data():
    """shared_data("rel/path") -> that path under ../shared/data, or skip the test that needs it (fail in CI)."""

    def find(rel: str) -> Path:
        p = SHARED / "data" / rel
        if not p.exists():
            unavailable(f"shared data {rel} not found under {SHARED / 'data'} (set EGOSIM_SHARED)")
        return p

    return find


@pytest.fixture
def rig() -> list[Camera]:
    return ring_rig()


@pytest.fixture
def body_points() -> np.ndarray:
    """(T=20, K=25, 3) points in a person-sized box (metres, z up)."""
    rng = np.random.default_rng(1)
    return rng.uniform([-0.4, -0.4, 0.0], [0.4, 0.4, 1.7], size=(20, 25, 3))
