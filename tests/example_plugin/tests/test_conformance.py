"""The example plugin passes egosim's plugin conformance suite with one import, like any third-party plugin."""

import pytest

pytest.importorskip("egosim_example_stick", reason="pip install -e tests/example_plugin")
conformance = pytest.importorskip("egosim.testing.conformance")


class TestStickConformance(conformance.EmbodimentConformance):
    plugin_name = "stick"
    max_position_mae_mm = 40.0
