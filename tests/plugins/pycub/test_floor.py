"""The proportion floor (egosim_pycub.floor): zero on the robot's own proportions, and a true lower bound otherwise."""

from __future__ import annotations

import numpy as np
from egosim.keypoints import INDEX
from egosim.metrics import evaluate
from scipy.spatial.transform import Rotation


def _robot_motion(kin, n_frames=6, seed=4):
    rng = np.random.default_rng(seed)
    margin = np.deg2rad(15)
    q = rng.uniform(kin.joints.lower + margin, kin.joints.upper - margin, size=(n_frames, len(kin.joints.names)))
    rot = Rotation.from_euler("zyx", rng.uniform(-0.5, 0.5, size=(n_frames, 3))).as_matrix()
    pos = np.c_[rng.uniform(-0.1, 0.1, size=(n_frames, 2)), np.full(n_frames, 0.4)]
    return q, rot, kin.trajectory_keypoints(q, rot, pos)


def _scaled(kp, s):
    mid = kp[:, INDEX["MidHip"] : INDEX["MidHip"] + 1]
    return mid + s * (kp - mid)


def test_floor_is_zero_on_the_robots_own_proportions(kin):
    from egosim_pycub.floor import proportion_floor

    q, rot, kp = _robot_motion(kin)
    target = _scaled(kp, 1.5)
    # start from a perturbed pose: the fit must find the generating one (up to the unobserved wrist joints)
    start = np.clip(q + np.deg2rad(8), kin.joints.lower, kin.joints.upper)
    floor = proportion_floor(kin, target, np.ones(target.shape[:2], bool), start, rot, max_iterations=300)
    acc = evaluate(target, floor.keypoints, scale_to_reference=True)
    assert abs(acc.position_scale - 1.5) < 0.01
    assert acc.mae_position_mm < 1.0


def test_floor_bounds_longer_shanks_from_below_and_beats_the_retargeter(kin):
    from egosim_pycub.floor import proportion_floor
    from egosim_pycub.retarget import retarget_frames

    q, rot, kp = _robot_motion(kin, seed=5)
    target = kp.copy()
    gap = 0.03  # metres added to each shank: every foot point moves with its ankle, so only the shank changes
    for side in "LR":
        shank = kp[:, INDEX[f"{side}Ankle"]] - kp[:, INDEX[f"{side}Knee"]]
        shift = gap * shank / np.linalg.norm(shank, axis=1, keepdims=True)
        for name in ("Ankle", "Heel", "BigToe", "SmallToe"):
            target[:, INDEX[f"{side}{name}"]] += shift
    valid = np.ones(target.shape[:2], bool)
    ours = retarget_frames(kin, target, valid, margin_rad=np.deg2rad(2))
    floor = proportion_floor(kin, target, valid, ours.joints, ours.root_rot, limits=False, max_iterations=300)
    mae_floor = evaluate(target, floor.keypoints, scale_to_reference=True).mae_position_mm
    mae_ours = evaluate(target, ours.keypoints, scale_to_reference=True).mae_position_mm
    # Rigid shanks: e_knee + e_ankle ≥ 30 mm per leg whatever the pose or the scale near 1, over 25 keypoints.
    assert mae_floor >= 0.9 * 2 * 30.0 / 25
    assert mae_floor <= mae_ours + 1e-6
