"""The example plugin's body map: every front location on some bone, cut where the bone's length says."""

import importlib.util
import os

import pytest

if importlib.util.find_spec("egosim_example_stick") is None:  # the setup command installs it; CI must run this
    if os.environ.get("EGOSIM_REQUIRE_SERVICES"):
        pytest.fail("the example plugin is not installed: pip install -e tests/example_plugin", pytrace=False)
    pytest.skip("pip install -e tests/example_plugin", allow_module_level=True)


def test_bones_carry_the_locations():
    from egosim.calibration import BodyCalibration
    from egosim_example_stick.embodiment import StickFigure

    calibration = BodyCalibration.for_age(9.0)
    body_map = StickFigure(calibration).body_map()
    assert body_map.missing_locations() == []
    assert body_map.limb_of("stick/LWrist") == "LH" and body_map.limb_of("stick/RHeel") == "RF"
    forearm = calibration.forearm
    assert body_map.locate("stick/LWrist", (0.0, 0.0, -0.05 * forearm)) == "7L"  # next to the wrist: the hand
    assert body_map.locate("stick/LWrist", (0.0, 0.0, -0.5 * forearm)) == "8L"
    assert body_map.locate("stick/LWrist", (0.0, 0.0, -0.9 * forearm)) == "9L"  # next to the elbow
    assert body_map.locate("stick/MidHip", (0.0, 0.02, 0.0)) == "5L"  # the root's y is the body's left
    assert body_map.locate("stick/MidHip", (0.0, -0.02, 0.0)) == "5R"
    assert body_map.locate("stick/Nose", (0.0, 0.0, 0.0)) is None  # midline bones without a side stay unlabelled
