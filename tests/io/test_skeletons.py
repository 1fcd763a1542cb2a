"""Skeleton mappings onto BODY_25: every mapping lands where its names say, midpoints are derived."""

from __future__ import annotations

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.io.skeletons import BY_COUNT, SKELETONS, finalize, get_skeleton, map_to_body25, skeleton_for_count
from egosim.keypoints import BODY_25, INDEX


@pytest.mark.parametrize("name", sorted(SKELETONS))
def test_mapping_moves_each_source_point_to_its_canonical_slot(name):
    skel = SKELETONS[name]
    k = len(skel.names)
    values = np.arange(k * 3, dtype=float).reshape(1, k, 3)
    pos, conf = map_to_body25(values, np.ones((1, k)), skel.names, skel.to_body25)
    assert pos.shape == (1, 25, 3)
    for target, source in skel.to_body25.items():
        sources = (source,) if isinstance(source, str) else source
        expected = np.mean([values[0, skel.names.index(s)] for s in sources], axis=0)
        np.testing.assert_allclose(pos[0, INDEX[target]], expected)
    # unmapped canonical points are missing, except the derived midpoints
    for n in BODY_25:
        if n not in skel.to_body25 and n not in ("Neck", "MidHip"):
            assert np.isnan(pos[0, INDEX[n]]).all() and conf[0, INDEX[n]] == 0


def test_left_right_are_not_swapped():
    coco = get_skeleton("COCO-17")
    values = np.zeros((1, 17, 2))
    values[0, coco.names.index("left_wrist")] = [10, 0]
    values[0, coco.names.index("right_wrist")] = [-10, 0]
    pos, _ = map_to_body25(values, np.ones((1, 17)), coco.names, coco.to_body25)
    assert pos[0, INDEX["LWrist"], 0] == 10 and pos[0, INDEX["RWrist"], 0] == -10


def test_neck_and_midhip_derived_only_where_missing():
    pos = np.full((2, 25, 3), np.nan)
    conf = np.zeros((2, 25))
    for n, x in (("RShoulder", 0.0), ("LShoulder", 2.0), ("RHip", 4.0), ("LHip", 6.0)):
        pos[:, INDEX[n]] = x
        conf[:, INDEX[n]] = 0.9
    pos[1, INDEX["Neck"]] = 42.0
    conf[1, INDEX["Neck"]] = 1.0
    out, c = finalize(pos, conf)
    assert out[0, INDEX["Neck"], 0] == 1.0 and out[1, INDEX["Neck"], 0] == 42.0
    assert out[0, INDEX["MidHip"], 0] == 5.0 and c[0, INDEX["MidHip"]] == pytest.approx(0.9)


def test_low_confidence_and_nan_become_gaps():
    pos = np.ones((1, 25, 2))
    conf = np.ones((1, 25))
    conf[0, 0] = 0.0
    pos[0, 3, 1] = np.nan
    out, c = finalize(pos, conf)
    assert np.isnan(out[0, 0]).all() and np.isnan(out[0, 3]).all() and c[0, 3] == 0


def test_lookup_by_alias_and_count():
    assert get_skeleton("mediapipe").name == "mediapipe33" and get_skeleton("H36M-17").name == "h36m17"
    assert get_skeleton("MINI-RGBD").name == "smil24" and get_skeleton("Halpe").name == "halpe26"
    for count, name in BY_COUNT.items():
        assert skeleton_for_count(count).name == name
    with pytest.raises(InputError, match="matches no known skeleton"):
        skeleton_for_count(19)
    with pytest.raises(InputError, match="has 17 keypoints"):
        skeleton_for_count(25, "coco17")
    with pytest.raises(InputError, match="unknown skeleton"):
        get_skeleton("octopus")
