"""pyCub's declared choices are the ones its runtime knows (the declarations are the only check)."""

from egosim_pycub.manifest import MANIFEST
from egosim_pycub.replay import FIXATE_LINK
from egosim_pycub.vision import RENDERERS


def test_declared_choices_match_the_runtime():
    choices = {o.name: o.choices for o in MANIFEST.options}
    assert set(choices["vision_renderer"]) == set(RENDERERS)
    assert choices["fixate"] == ("none", *FIXATE_LINK)
