"""Marker-set mapping: common marker names, hip joint centres from pelvis markers, user marker maps."""

from __future__ import annotations

import json

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.io.markers import load_marker_map, map_named_points, normalize
from egosim.keypoints import INDEX


def test_normalize_drops_subject_prefix_suffix_and_punctuation():
    assert normalize("Daphnee:R_FLE") == "rfle" and normalize("r.ASIS_study") == "rasisstudy"


@pytest.mark.parametrize(
    ("names", "expected"),
    [
        (["RKNE", "LKNE", "RSHO"], {"RKnee": ["RKNE"], "LKnee": ["LKNE"], "RShoulder": ["RSHO"]}),  # Plug-in Gait
        (["R_FLE", "R_FME", "R_SAJ"], {"RKnee": ["R_FLE", "R_FME"], "RShoulder": ["R_SAJ"]}),  # ISB / Qualisys
        (
            ["r_knee_study", "r_mknee_study", "RHJC_study"],
            {"RKnee": ["r_knee_study", "r_mknee_study"], "RHip": ["RHJC_study"]},
        ),  # Pose2Sim LSTM
        (["right_knee", "left_elbow"], {"RKnee": ["right_knee"], "LElbow": ["left_elbow"]}),
        (["RKnee", "Nose"], {"RKnee": ["RKnee"], "Nose": ["Nose"]}),
    ],
)
def test_default_names(names, expected):
    values = np.random.default_rng(1).normal(size=(2, len(names), 3))
    _, _, used = map_named_points(names, values)
    assert used == expected


def test_midpoint_of_epicondyles():
    values = np.zeros((1, 2, 3))
    values[0, 0] = [1.0, 0, 0]
    values[0, 1] = [3.0, 0, 0]
    pos, _, _ = map_named_points(["L_FLE", "L_FME"], values)
    np.testing.assert_allclose(pos[0, INDEX["LKnee"]], [2.0, 0, 0])


def test_harrington_hip_centres_lie_below_medial_and_behind_the_asis():
    # adult pelvis in metres, z up, x forward, y left: ASIS 0.24 m apart, PSIS 0.15 m behind
    names = ["RASI", "LASI", "RPSI", "LPSI"]
    values = np.array([[[0.0, -0.12, 1.0], [0.0, 0.12, 1.0], [-0.15, -0.04, 1.02], [-0.15, 0.04, 1.02]]])
    pos, _, used = map_named_points(names, values)
    r, lh = pos[0, INDEX["RHip"]], pos[0, INDEX["LHip"]]
    assert used["RHip"][0] == "Harrington regression"
    assert r[2] < 1.0 - 0.05 and r[0] < -0.02  # inferior and posterior
    assert -0.12 < r[1] < 0 and 0 < lh[1] < 0.12  # medial of the ASIS, right on the right
    assert np.linalg.norm(r - lh) == pytest.approx(2 * (0.33 * 0.24 + 0.0073), rel=1e-6)


def test_arbitrary_markers_need_a_marker_map(tmp_path):
    names = ["Marker_1", "Marker_2"]
    values = np.ones((3, 2, 3))
    with pytest.raises(InputError, match="--marker-map"):
        map_named_points(names, values)
    for text, suffix in (
        (json.dumps({"RKnee": ["Marker_1"], "LKnee": "Marker_2"}), ".json"),
        ('RKnee = ["Marker_1"]\nLKnee = "Marker_2"\n', ".toml"),
        ("RKnee = Marker_1\n# comment\nLKnee: Marker_2\n", ".txt"),
        (json.dumps({"Marker_1": "RKnee", "Marker_2": "LKnee"}), ".json"),  # marker -> keypoint, inverted
    ):
        f = tmp_path / f"map{suffix}"
        f.write_text(text)
        _, _, used = map_named_points(names, values, marker_map=f)
        assert used == {"RKnee": ["Marker_1"], "LKnee": ["Marker_2"]}


def test_bad_marker_maps_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="not a BODY_25 keypoint"):
        load_marker_map({"Knee": "M1"})
    with pytest.raises(InputError, match="must be a marker name"):
        load_marker_map({"RKnee": 3})
    bad = tmp_path / "m.json"
    bad.write_text("{nope")
    with pytest.raises(InputError, match="not valid"):
        load_marker_map(bad)
    with pytest.raises(InputError, match="does not have"):
        map_named_points(["A"], np.ones((1, 1, 3)), marker_map={"RKnee": "B"})


def test_head_only_points_are_not_a_body():
    with pytest.raises(InputError, match="is this a human"):
        map_named_points(["leftear", "rightear", "tail"], np.ones((2, 3, 2)))
