"""Geometric retargeting: the closed-form subproblems, recovery of known joint angles, limits, the plugin API."""

from __future__ import annotations

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.keypoints import INDEX
from scipy.spatial.transform import Rotation


def test_subproblem2_recovers_two_rotations():
    from egosim_pycub.analytic import rotation, subproblem2

    rng = np.random.default_rng(1)
    for _ in range(20):
        a1, a2 = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
        p = rng.normal(size=3)
        p /= np.linalg.norm(p)
        t1, t2 = rng.uniform(-2, 2, size=2)
        q = rotation(a1, t1) @ rotation(a2, t2) @ p
        sols = subproblem2(a1, a2, p, q)
        assert any(np.allclose(rotation(a1, s1) @ rotation(a2, s2) @ p, q, atol=1e-8) for s1, s2 in sols)


def _known_motion(kin, n_frames=40, seed=2):
    """Keypoints from FK of a smooth joint trajectory inside the limits, on a moving, tilted root."""
    from egosim_pycub.kinematics import BODY_JOINTS, UNOBSERVED

    rng = np.random.default_rng(seed)
    margin = np.deg2rad(10)
    a, b = (rng.uniform(kin.joints.lower + margin, kin.joints.upper - margin) for _ in range(2))
    for j, name in enumerate(BODY_JOINTS):
        if name in UNOBSERVED:
            a[j] = b[j] = 0.0
        if name.endswith(("_knee", "_elbow")):  # bent: a straight limb leaves the twist about it unobservable
            lo, hi = (-100.0, -40.0) if name.endswith("_knee") else (40.0, 95.0)
            a[j], b[j] = np.deg2rad(rng.uniform(lo, hi, size=2))
    s = (0.5 - 0.5 * np.cos(np.linspace(0, np.pi, n_frames)))[:, None]
    q = a + (b - a) * s
    rot = Rotation.from_euler(
        "zyx", np.c_[np.linspace(0, 1.0, n_frames), np.full(n_frames, 0.3), np.linspace(0, -0.4, n_frames)]
    )
    pos = np.c_[np.linspace(0, 0.2, n_frames), np.zeros(n_frames), np.full(n_frames, 0.4)]
    return q, kin.trajectory_keypoints(q, rot.as_matrix(), pos)


def test_recovers_known_joint_angles(kin):
    from egosim_pycub.retarget import retarget_frames

    q, kp = _known_motion(kin)
    traj = retarget_frames(kin, kp, np.ones(kp.shape[:2], bool), margin_rad=np.deg2rad(1))
    err = np.degrees(np.abs(traj.joints - q))
    # Pelvis pitch about the hip line trades against torso and hip pitch with almost no keypoint change, so a
    # few frames may drift along that near-null space; everything else is recovered.
    assert np.median(err) < 0.2 and np.percentile(err, 95) < 3.0, err.max(axis=0).round(2)
    assert np.abs(traj.keypoints - kp).max() < 2e-3  # metres
    assert np.all((traj.joints >= kin.joints.lower) & (traj.joints <= kin.joints.upper))


def test_targets_beyond_limits_stay_inside_and_are_reported(kin, pose):
    from egosim_pycub.retarget import retarget_frames

    # An over-straight elbow (0 deg, limit 15 deg): the solver must stop at the margin and flag the joint.
    q = pose(l_elbow=0.0, r_elbow=60.0)
    kp = kin.keypoints(q)[None]
    margin = np.deg2rad(2)
    traj = retarget_frames(kin, kp, np.ones(kp.shape[:2], bool), margin_rad=margin)
    from egosim_pycub.kinematics import BODY_JOINTS

    elbow = traj.joints[0, BODY_JOINTS.index("l_elbow")]
    assert np.isclose(elbow, kin.joints.lower[BODY_JOINTS.index("l_elbow")] + margin, atol=1e-4)
    assert traj.limit_hits[0] >= 1 and "l_elbow" in traj.limit_hit_joints


def test_missing_keypoints_are_tolerated(kin):
    from egosim_pycub.retarget import retarget_frames

    q, kp = _known_motion(kin, n_frames=10)
    valid = np.ones(kp.shape[:2], bool)
    valid[:, INDEX["LWrist"]] = False
    valid[3:6, INDEX["Nose"]] = False
    traj = retarget_frames(kin, kp, valid, margin_rad=np.deg2rad(1))
    assert np.isfinite(traj.joints).all()
    ok = valid[..., None].repeat(3, -1)
    assert np.abs(traj.keypoints - kp)[ok].max() < 5e-3


def test_plugin_retarget_places_root_on_the_hips_and_reports_scale():
    from egosim.calibration import BodyCalibration, calibrate
    from egosim.metrics import evaluate
    from egosim.plugin import Motion
    from egosim.testing.motions import supine_motion
    from egosim_pycub.runtime import PyCubEmbodiment

    session = supine_motion(BodyCalibration.for_age(9.0), n_frames=8, seed=4)
    body = PyCubEmbodiment(calibrate(session), {})
    r = body.retarget(Motion(session.positions, session.confidence, session.timestamps, session.fps, session.names))
    mid = INDEX["MidHip"]
    np.testing.assert_allclose(r.keypoints[:, mid], session.positions[:, mid], atol=1e-9)
    acc = evaluate(session.positions, r.keypoints, scale_to_reference=True)
    assert acc.position_scale == pytest.approx(r.details["hip_neck_scale"], rel=0.02)
    assert r.details["joint_values_outside_limits"] == 0
    np.testing.assert_allclose(np.linalg.norm(r.root_poses[:, 3:], axis=1), 1.0)


def test_bad_options_are_input_errors():
    from egosim.calibration import BodyCalibration
    from egosim_pycub.runtime import PyCubEmbodiment

    with pytest.raises(InputError, match="fixate"):
        PyCubEmbodiment(BodyCalibration.for_age(9.0), {"fixate": "the moon"})
    with pytest.raises(InputError, match="vision_width"):
        PyCubEmbodiment(BodyCalibration.for_age(9.0), {"vision_width": 0})


def test_empty_frames_and_upper_body_only_input(kin):
    from egosim_pycub.retarget import retarget_frames

    q, kp = _known_motion(kin, n_frames=8)
    valid = np.ones(kp.shape[:2], bool)
    lower_body = [INDEX[n] for n in ("LKnee", "RKnee", "LAnkle", "RAnkle", "LHeel", "RHeel", "LBigToe", "RBigToe",
                                     "LSmallToe", "RSmallToe", "LEar", "REar")]  # fmt: skip
    valid[:, lower_body] = False
    valid[4] = False  # a frame with nothing at all: the previous pose is held
    traj = retarget_frames(kin, kp, valid, margin_rad=np.deg2rad(1))
    assert np.isfinite(traj.joints).all() and np.isfinite(traj.keypoints).all()
    np.testing.assert_allclose(traj.root_pos[4], traj.root_pos[3])
    upper = [INDEX[n] for n in ("LWrist", "RWrist", "LElbow", "RElbow", "Nose")]
    assert np.abs(traj.keypoints[:, upper] - kp[:, upper])[[0, 1, 2, 3, 5, 6, 7]].max() < 5e-3


def test_input_without_hips_is_an_input_error():
    from egosim.calibration import BodyCalibration
    from egosim.plugin import Motion
    from egosim_pycub.runtime import PyCubEmbodiment

    pos = np.full((3, 25, 3), np.nan)
    pos[:, INDEX["LWrist"]] = 0.1
    body = PyCubEmbodiment(BodyCalibration.for_age(9.0), {})
    with pytest.raises(InputError, match="MidHip, Neck, LHip, RHip"):
        body.retarget(Motion(pos, np.isfinite(pos[..., 0]).astype(float), np.arange(3) / 30, 30.0, ()))
