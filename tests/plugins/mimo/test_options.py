"""MIMo's declared choices are the ones its runtime knows (the declarations are the only check)."""

from egosim_mimo.joints import JOINT_SETS
from egosim_mimo.manifest import MANIFEST
from egosim_mimo.replay import FIXATION_TARGETS


def test_declared_choices_match_the_runtime():
    choices = {o.name: o.choices for o in MANIFEST.options}
    assert choices["joint_set"] == JOINT_SETS
    assert choices["fixate"] == ("none", *FIXATION_TARGETS)
