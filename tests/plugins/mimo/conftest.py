"""Shared fixtures of the mimo plugin tests (small models, built once per module)."""

from __future__ import annotations

import os

# MuJoCo fixes its GL backend at first import: headless runs render through EGL (see egosim_mimo/__init__.py)
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

import pytest
from egosim.calibration import BodyCalibration


@pytest.fixture(scope="module")
def cal6() -> BodyCalibration:
    return BodyCalibration.for_age(6)


@pytest.fixture(scope="module")
def body6(cal6):
    from egosim_mimo.model import build_model

    body = build_model(cal6)
    return body, body.compile()


@pytest.fixture(scope="module")
def mimo_body6(cal6):
    """MIMo's own joint set (46 independent DoF), without the extended set's girdle and freed upper trunk."""
    from egosim_mimo.model import build_model

    body = build_model(cal6, joint_set="mimo")
    return body, body.compile()
