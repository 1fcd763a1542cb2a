"""The project's plugin conformance suite, run on the emfant embodiment (short session, small eyes)."""

from egosim.testing.conformance import EmbodimentConformance


class TestEmfantConformance(EmbodimentConformance):
    plugin_name = "emfant"
    frames = 12
    options = {"vision_width": 16, "vision_height": 16}
