"""The project's plugin conformance suite, run on the mimo embodiment."""

from __future__ import annotations

from egosim.testing.conformance import EmbodimentConformance


class TestMimoConformance(EmbodimentConformance):
    plugin_name = "mimo"
    frames = 24
    options = {"vision_width": 16, "vision_height": 16}
