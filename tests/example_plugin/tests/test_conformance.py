"""The example plugin passes egosim's plugin conformance suite with one import, like any third-party plugin."""

import importlib.util
import os

import pytest

if importlib.util.find_spec("egosim_example_stick") is None:  # the setup command installs it; CI must run this
    if os.environ.get("EGOSIM_REQUIRE_SERVICES"):
        pytest.fail("the example plugin is not installed: pip install -e tests/example_plugin", pytrace=False)
    pytest.skip("pip install -e tests/example_plugin", allow_module_level=True)

from egosim.testing import conformance  # (after the check above, which says what is missing)


class TestStickConformance(conformance.EmbodimentConformance):
    plugin_name = "stick"
    max_position_mae_mm = 40.0
