"""Suite-wide setup. MuJoCo fixes its OpenGL backend at first import, so headless EGL is chosen before any
test module imports it (an explicit MUJOCO_GL in the environment wins)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def stick_plugin() -> str:
    """The example third-party plugin (tests/example_plugin), installed by the setup command."""
    from egosim import registry
    from egosim.testing.services import unavailable

    if "stick" not in registry.available():
        unavailable("the example plugin is not installed: pip install -e tests/example_plugin")
    return "stick"
