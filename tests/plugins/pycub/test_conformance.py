"""The plugin conformance suite (egosim.testing.conformance) on the pycub plugin."""

from __future__ import annotations

from egosim.testing.conformance import EmbodimentConformance


class TestPyCubConformance(EmbodimentConformance):
    plugin_name = "pycub"
    frames = 12
    options = {"vision_width": 24, "vision_height": 24, "fixate": "left_hand"}
