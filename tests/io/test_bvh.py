"""BVH forward kinematics on hand-made clips whose joint positions are known."""

from __future__ import annotations

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.io import read_input
from egosim.io.bvh import forward_kinematics, parse_bvh
from egosim.keypoints import INDEX

CHAIN = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition {order}
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 {order}
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 0 0 0 0 0 0 0 0
5 0 0 {root} {spine}
"""


def _clip(order: str, root: str, spine: str) -> str:
    return CHAIN.replace("{order}", order).replace("{root}", root).replace("{spine}", spine)


def test_rotation_about_z_bends_the_chain():
    joints, motion, dt = parse_bvh(_clip("Zrotation Xrotation Yrotation", "90 0 0", "0 0 0"))
    world = forward_kinematics(joints, motion)
    assert dt == 0.04 and [j.name for j in joints] == ["Hips", "Spine", "Spine_end"]
    np.testing.assert_allclose(world[0], [[0, 0, 0], [0, 10, 0], [0, 20, 0]], atol=1e-9)
    # root at x=5, rotated +90 deg about z: the +y offsets point along -x
    np.testing.assert_allclose(world[1], [[5, 0, 0], [-5, 0, 0], [-15, 0, 0]], atol=1e-9)


def test_child_rotation_composes_with_parent():
    joints, motion, _ = parse_bvh(_clip("Zrotation Xrotation Yrotation", "90 0 0", "-90 0 0"))
    world = forward_kinematics(joints, motion)
    np.testing.assert_allclose(world[1, 2], [-5, 10, 0], atol=1e-9)  # spine undoes the root's turn


def test_channel_order_is_honoured():
    # Rz(90) then Rx(90) differs from Rx(90) then Rz(90): the end site lands in different places
    a = forward_kinematics(*parse_bvh(_clip("Zrotation Xrotation Yrotation", "90 90 0", "0 0 0"))[:2])
    b = forward_kinematics(*parse_bvh(_clip("Xrotation Zrotation Yrotation", "90 90 0", "0 0 0"))[:2])
    # Rz Rx (0,10,0): Rx -> (0,0,10), Rz -> (0,0,10); Rx Rz (0,10,0): Rz -> (-10,0,0), Rx -> (-10,0,0)
    np.testing.assert_allclose(a[1, 1] - a[1, 0], [0, 0, 10], atol=1e-9)
    np.testing.assert_allclose(b[1, 1] - b[1, 0], [-10, 0, 0], atol=1e-9)


def test_rig_names_map_and_y_up_turns_into_z_up(tmp_path):
    text = (
        """HIERARCHY
ROOT mixamorig:Hips
{
 OFFSET 0 0 0
 CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
 JOINT mixamorig:RightUpLeg
 { OFFSET -10 0 0 CHANNELS 3 Zrotation Yrotation Xrotation
   JOINT mixamorig:RightLeg { OFFSET 0 -40 0 CHANNELS 3 Zrotation Yrotation Xrotation
     JOINT mixamorig:RightFoot { OFFSET 0 -40 0 CHANNELS 3 Zrotation Yrotation Xrotation
       End Site { OFFSET 0 0 10 } } } }
 JOINT mixamorig:LeftUpLeg
 { OFFSET 10 0 0 CHANNELS 3 Zrotation Yrotation Xrotation
   JOINT mixamorig:LeftLeg { OFFSET 0 -40 0 CHANNELS 3 Zrotation Yrotation Xrotation
     JOINT mixamorig:LeftFoot { OFFSET 0 -40 0 CHANNELS 3 Zrotation Yrotation Xrotation
       End Site { OFFSET 0 0 10 } } } }
 JOINT mixamorig:Spine { OFFSET 0 10 0 CHANNELS 3 Zrotation Yrotation Xrotation
   JOINT mixamorig:Neck { OFFSET 0 40 0 CHANNELS 3 Zrotation Yrotation Xrotation
     End Site { OFFSET 0 10 0 } } }
}
MOTION
Frames: 3
Frame Time: 0.0333333
"""
        + "\n".join(["0 90 0 " + " ".join(["0"] * 27)] * 3)
        + "\n"
    )
    path = tmp_path / "rig.bvh"
    path.write_text(text)
    s = read_input(path)  # no Y-up/Z-up in BVH: detected from the legs and trunk
    assert s.source_format == "bvh" and s.n_frames == 3 and s.fps == pytest.approx(30, rel=1e-4)
    p = s.positions[0]
    assert p[INDEX["Neck"], 2] > p[INDEX["MidHip"], 2] > p[INDEX["RKnee"], 2] > p[INDEX["RAnkle"], 2]
    assert np.linalg.norm(p[INDEX["RHip"]] - p[INDEX["RKnee"]]) == pytest.approx(0.40)  # cm guessed
    assert np.isfinite(p[INDEX["RBigToe"]]).all()  # the foot's end site


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("HIERARCHY\nROOT Hips\n{\nOFFSET 0 0\n", "damaged"),
        (
            "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n}\nMOTION\nFrames: 99999999999\n"
            "Frame Time: 0.01\n0 0 0\n",
            "frames",
        ),
        (
            "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n}\nMOTION\nFrames: 2\n"
            "Frame Time: 0.01\n",
            "no motion rows",
        ),
        ("HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 3 Wobble Yrotation Zrotation\n}\nMOTION\n", "damaged"),
        ("MOTION\n", "not a BVH"),
    ],
)
def test_damaged_bvh_is_an_input_error(text, match, tmp_path):
    path = tmp_path / "bad.bvh"
    path.write_text(text)
    with pytest.raises(InputError, match=match):
        read_input(path, format="bvh")


def test_truncated_motion_keeps_the_complete_rows(tmp_path):
    text = _clip("Zrotation Xrotation Yrotation", "0 0 0", "0 0 0").replace("Frames: 2", "Frames: 5")
    joints, motion, _ = parse_bvh(text)
    assert motion.shape == (2, 9)
