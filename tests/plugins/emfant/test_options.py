"""EMFANT's declared choices are the ones its runtime knows (the declarations are the only check, but for
root_assist per tracker)."""

import pytest
from egosim.calibration import BodyCalibration
from egosim.errors import InputError
from egosim.spectrum import AUTO
from egosim_emfant.embodiment import TRACKERS, EmfantEmbodiment
from egosim_emfant.manifest import MANIFEST
from egosim_emfant.tracking import ROOT_ASSIST
from egosim_emfant.tracking_engine import ENGINE_ROOT_ASSIST


def test_declared_choices_match_the_runtime():
    choices = {o.name: o.choices for o in MANIFEST.options}
    assert set(choices["tracker"]) == set(TRACKERS)
    assert set(choices["root_assist"]) == {*ENGINE_ROOT_ASSIST, *ROOT_ASSIST, AUTO}


def test_vision_size_sets_both_sides_and_a_combination_is_still_checked():
    with pytest.warns(DeprecationWarning, match="vision_size is deprecated"):
        body = EmfantEmbodiment(BodyCalibration.for_age(6), {"vision_size": 32})
    assert (body.options["vision_width"], body.options["vision_height"]) == (32, 32)
    with pytest.raises(InputError, match="with tracker 'python'"):
        EmfantEmbodiment(BodyCalibration.for_age(6), {"tracker": "python", "root_assist": "contact"})
