"""Physical touch (#22): a hand on the body presses with the force of a hand, not with the tracker's stiffness."""

from __future__ import annotations

import numpy as np
from egosim.calibration import BodyCalibration
from egosim.plugin import Motion
from egosim_emfant.demo_motion import posed_session
from egosim_emfant.embodiment import EmfantEmbodiment
from egosim_emfant.model import build_model
from egosim_emfant.separation import ALLOWED_OVERLAP_M, BodySeparator, separate_body_parts

AGE = 6.0
START = {"r_shoulder_abduction": 60, "r_elbow_flexion": 40, "l_shoulder_abduction": 45, "l_elbow_flexion": 20}
#: The right hand on the chest, posed 20 mm into it (retargeting onto a body of other proportions does that).
HAND_IN_CHEST = {"r_shoulder_abduction": 30, "r_elbow_flexion": 140, "r_shoulder_rotation": 70,
                 "l_shoulder_abduction": 45, "l_elbow_flexion": 20}  # fmt: skip
#: Light touch: a hand's (and forearm's) weight and the arm's muscle forces, ~6 N at 6 months.
LIGHT_TOUCH_BW = 0.1


class NullSink:
    def write_transforms(self, *args): ...
    def write_json(self, *args, **kwargs): ...
    def write_image(self, *args): ...
    def write_joint_states(self, *args, **kwargs): ...


def _hand_on_chest(options: dict):
    session = posed_session(BodyCalibration.for_age(AGE), START, HAND_IN_CHEST, n_frames=40, ramp_frames=15)
    body = EmfantEmbodiment(BodyCalibration.for_age(AGE), {"floor_height_m": 0.0, "skin_sensors": 300, **options})
    r = body.retarget(Motion(session.positions, session.confidence, session.timestamps, session.fps, session.names))
    return r, body.replay(r, ["touch"], NullSink())


def _chest_touched(r) -> list[bool]:
    m = r.state["sim"].model
    hand, thorax = m.body("r_hand").id, m.body("thorax").id
    out = []
    for table in r.state["recording"].contacts[-15:]:  # the hand has arrived
        bodies = m.geom_bodyid[table[:, :2].astype(int)] if len(table) else np.zeros((0, 2), int)
        pair = ((bodies == hand).any(axis=1) & (bodies == thorax).any(axis=1)) & (table[:, 9] > 0)
        out.append(bool(pair.any()))
    return out


def test_a_hand_resting_on_the_chest_presses_lightly_and_stays_there():
    r, details = _hand_on_chest({})
    separation = r.details["body_part_separation"]
    assert separation["deepest_overlap_mm"]["before"] > 10.0  # the data put the hand well inside
    assert separation["deepest_overlap_mm"]["after"] <= 1000 * ALLOWED_OVERLAP_M + 0.01
    assert details["plausibility"]["max_self_touch_force_bw"] <= LIGHT_TOUCH_BW
    assert sum(_chest_touched(r)) >= 12  # still a touch: brought to the surface, not pulled away


def test_without_the_separation_the_tracker_pushes_the_hand_into_the_chest():
    """What #22 measured: the PD holds the reference, so the overlap becomes a force of body weights' order."""
    _r, details = _hand_on_chest({"separate_body_parts": False})
    assert details["plausibility"]["max_self_touch_force_bw"] > 2 * LIGHT_TOUCH_BW


def _pose(im, degrees: dict) -> np.ndarray:
    q = im.model.qpos0.copy()
    hinges = np.zeros(len(im.joint_names))
    for name, deg in degrees.items():
        hinges[im.joint_names.index(name)] = np.radians(deg)
    q[im.qpos_adr] = im.coupled_hinges(hinges)
    return q


def test_separation_brings_overlaps_to_light_touch_and_leaves_other_frames_alone():
    im = build_model(BodyCalibration.for_age(AGE), muscles=False)
    q, inside = _pose(im, START), _pose(im, HAND_IN_CHEST)
    sep = BodySeparator(im)
    assert sep.deepest(q) < ALLOWED_OVERLAP_M and sep.deepest(inside) > 0.015
    poses = np.array([q] * 10 + [inside] * 10 + [q] * 10)
    out = separate_body_parts(im, poses, 30.0)
    assert out.deepest_before_m > 0.015 and out.deepest_after_m <= ALLOWED_OVERLAP_M + 1e-5
    touching = [c for c in sep.overlaps(out.qpos[15]) if c[2] < 0.0005]  # still in light touch
    assert touching and min(c[2] for c in touching) >= -ALLOWED_OVERLAP_M - 1e-5
    np.testing.assert_array_equal(out.qpos[:3], poses[:3])  # far from the touch: untouched
    trunk = [im.joint_names.index(n) for n in ("lumbar_flexion", "lumbar_rotation")]
    np.testing.assert_array_equal(out.qpos[:, im.qpos_adr[trunk]], poses[:, im.qpos_adr[trunk]])
    assert np.degrees(out.max_change_rad) < 30.0  # the arm moves out, it is not thrown away


def test_the_bundled_sample_touches_lightly(bundled_sample_report):
    # was 0.61 body weights on these frames (a forearm 5 mm into the belly; 103 N arm-into-head later on)
    assert bundled_sample_report["plausibility"]["max_self_touch_force_bw"] <= 0.3
    separation = bundled_sample_report["embodiment_details"]["body_part_separation"]
    assert separation["deepest_overlap_mm"]["after"] <= 1000 * ALLOWED_OVERLAP_M + 0.01


#: Both arms reaching forward and in, the forearms crossing 31 mm into each other and into the other hand (a real
#: capture's arms do that where its forearms are slimmer than the model's).
CROSSED = {"r_shoulder_flexion": 90, "l_shoulder_flexion": 90, "r_shoulder_abduction": -20, "l_shoulder_abduction": -20}


def _keypoints(im, q):
    import mujoco

    d = mujoco.MjData(im.model)
    d.qpos[:] = q
    mujoco.mj_kinematics(im.model, d)
    return d.site_xpos[im.keypoint_site].copy()


def test_separation_parts_the_body_by_the_joints_no_keypoint_sees():
    """With the session's keypoints known, the least step is the one that moves them least (turning forearms and
    hands, which no keypoint sees, before moving elbows and wrists): 277 mm of keypoint motion with the joint costs
    alone, 26 mm with the keypoints (#11: on bvh-mocapbank the joint-only metric cost 2.5 mm of position MAE)."""
    im = build_model(BodyCalibration.for_age(AGE), muscles=False)
    q = _pose(im, CROSSED)
    assert BodySeparator(im).deepest(q) > 0.02
    moved = {}
    for name, keypoints in (("joint costs", None), ("keypoints", np.ones(len(im.keypoint_site), bool))):
        out = BodySeparator(im, keypoints=keypoints).project(q)
        moved[name] = np.linalg.norm(_keypoints(im, out) - _keypoints(im, q), axis=1).max()
    assert BodySeparator(im).deepest(out) <= ALLOWED_OVERLAP_M  # the keypoint-aware step reaches light touch
    assert moved["keypoints"] < 0.25 * moved["joint costs"], moved
