"""Suite-wide setup. MuJoCo fixes its OpenGL backend at first import, so headless EGL is chosen before any
test module imports it (an explicit MUJOCO_GL in the environment wins).

Hypothesis draws the same examples on every run and keeps no example database, so a property test's verdict
does not depend on earlier runs or on the machine; `HYPOTHESIS_PROFILE=explore` draws new ones (and remembers
failures) for a developer hunting bugs."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")


import pytest
from hypothesis import settings

settings.register_profile("repeatable", derandomize=True, database=None)
settings.register_profile("explore")
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))


@pytest.fixture(scope="session")
def stick_plugin() -> str:
    """The example third-party plugin (tests/example_plugin), installed by the setup command."""
    from egosim import registry
    from egosim.testing.services import unavailable

    if "stick" not in registry.available():
        unavailable("the example plugin is not installed: pip install -e tests/example_plugin")
    return "stick"
