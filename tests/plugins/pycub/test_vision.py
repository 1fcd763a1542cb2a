"""Eye cameras: real images from the eye links; fixating a raised hand puts it in view (checked on pixels)."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest


@pytest.fixture
def cams(replayer):
    from egosim_pycub.vision import EyeCameras

    def make(width=48, height=48):
        replayer._set_pose(np.array([0.0, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0]), replayer.kin.rest, eyes=np.zeros(3))
        return EyeCameras(pb, replayer.client, replayer.robot, replayer.link_index, replayer.joint_index,
                          width, height, 60.0, replayer.limits)  # fmt: skip

    return make


def _hand_pixels(replayer, seg: np.ndarray, link: str = "l_hand") -> int:
    hand = [
        replayer.robot + ((replayer.link_index[n] + 1) << 24)
        for n in replayer.link_index
        if n.startswith(link[:2] + "hand")
    ]
    return int(np.isin(seg, hand).sum())


def test_fixating_the_raised_hand_shows_it(replayer, cams, pose):
    cam = cams()
    raised = pose(l_shoulder_pitch=-60, l_shoulder_roll=30, l_elbow=100)  # hand out of the straight-ahead view
    replayer._set_pose(np.array([0.0, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0]), raised, eyes=np.zeros(3))
    hand = np.array(pb.getLinkState(replayer.robot, replayer.link_index["l_hand"], computeForwardKinematics=1,
                                    physicsClientId=replayer.client)[0])  # fmt: skip
    before_rgb, before_seg = cam.render(0, segmentation=True)
    angles = cam.fixate(hand)
    assert angles["l_eye_pan_joint"] < -0.1  # turned towards the robot's left
    rgb, seg = cam.render(0, segmentation=True)
    assert rgb.shape == (48, 48, 3) and rgb.dtype == np.uint8
    assert rgb.std() > 5  # a real image, not a blank
    assert _hand_pixels(replayer, before_seg) == 0
    assert _hand_pixels(replayer, seg) > 100
    # ... and the pixels say so too: against the same gaze with the arm lowered, the image differs where the hand is
    replayer._set_pose(np.array([0.0, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0]), pose(l_shoulder_roll=30), eyes=None)
    lowered_rgb = cam.render(0)
    hand_mask = np.isin(
        seg,
        [replayer.robot + ((replayer.link_index[n] + 1) << 24) for n in replayer.link_index if n.startswith("l_hand")],
    )
    diff = np.abs(rgb.astype(int) - lowered_rgb.astype(int)).sum(axis=2)
    assert diff[hand_mask].mean() > 30
    assert diff[hand_mask].mean() > 3 * diff[~hand_mask].mean()


def test_both_eyes_and_anaglyph(replayer, cams):
    from egosim_pycub.vision import anaglyph

    cam = cams(32, 24)
    left, right = cam.render(0), cam.render(1)
    assert left.shape == right.shape == (24, 32, 3)
    assert not np.array_equal(left, right) or left.std() == 0  # two viewpoints
    mixed = anaglyph(left, right)
    np.testing.assert_array_equal(mixed[..., 0], left[..., 0])
    np.testing.assert_array_equal(mixed[..., 1:], right[..., 1:])
