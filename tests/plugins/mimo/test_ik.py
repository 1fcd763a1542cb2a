"""Keypoint IK: exact Jacobians, known joint angles recovered, sub-millimetre on model-generated targets."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from egosim_mimo.ik import KeypointIK, solve_sequence


@pytest.fixture(scope="module")
def ik(body6):
    body, model = body6
    return KeypointIK(model, body)


def _pose(ik: KeypointIK, rng: np.random.Generator, spread: float = 0.35) -> np.ndarray:
    """Random independent joint angles inside the ranges; unobservable joints (wrists, fingers) at rest."""
    mid, half = (ik.lower + ik.upper) / 2, (ik.upper - ik.lower) / 2
    q = mid + spread * half * rng.uniform(-1, 1, len(mid))
    return np.where(ik.unobserved, ik.rest, q)


def _targets(ik: KeypointIK, q: np.ndarray, root_pos, root_quat) -> np.ndarray:
    ik.set_state(np.asarray(root_pos, float), np.asarray(root_quat, float), ik.coupling @ q)
    return ik.sites().copy()


def test_jacobian_matches_finite_differences(ik):
    rng = np.random.default_rng(1)
    quat = np.array([0.9, 0.1, 0.3, 0.2]) / np.linalg.norm([0.9, 0.1, 0.3, 0.2])
    base = _targets(ik, _pose(ik, rng), [0.1, -0.2, 0.3], quat)
    state = ik.state()
    jac = ik.jacobian()[np.repeat(np.isin(np.arange(ik.m.nsite), ik.site_ids), 3)]
    # rows are in model-site order; compare against the same order
    order = np.argsort(np.argsort(ik.site_ids))
    numeric = np.zeros((3 * len(ik.site_ids), ik.n))
    eps = 1e-7
    for i in range(ik.n):
        dz = np.zeros(ik.n)
        dz[i] = eps
        ik.restore(state)
        quat2 = ik.root_quat.copy()
        mujoco.mju_quatIntegrate(quat2, dz[3:6], 1.0)
        ik.root_pos, ik.root_quat, ik.q = ik.root_pos + dz[:3], quat2, ik.q + dz[6:]
        numeric[:, i] = ((ik.sites() - base)[np.argsort(order)] / eps).ravel()
    ik.restore(state)
    np.testing.assert_allclose(jac, numeric, atol=2e-5)


def test_recovers_known_joint_angles(mimo_body6):
    body, model = mimo_body6
    ik = KeypointIK(model, body, tolerance=1e-8, smoothness_weight=0.0, posture_weight=0.0, trunk_posture_weight=0.0)
    rng = np.random.default_rng(2)
    for _ in range(3):
        truth = _pose(ik, rng)
        targets = _targets(ik, truth, [0.05, 0.02, 0.3], [1, 0, 0, 0])
        ik.reset()
        ik.q = truth + rng.normal(0, 0.05, truth.shape)  # a nearby start, as from the previous frame
        ik.q = np.clip(ik.q, ik.lower, ik.upper)
        ik.root_pos = np.array([0.05, 0.02, 0.3])
        ik.q_prev = None
        res = ik.solve(targets, np.ones(25, bool), max_iterations=100)
        assert res.residual_m < 1e-5
        # the trunk's twist and lean are spread over joints that BODY_25 cannot tell apart (a one-dimensional
        # family of trunk poses puts every keypoint in the same place), so for the trunk and head we check the
        # orientations the keypoints do determine; every limb joint must match one by one
        names = [n.removeprefix("robot:") for n in ik.ind_names]
        trunk = [i for i, n in enumerate(names) if n.startswith(("hip_lean", "hip_rot", "hip_bend", "chest", "head"))]
        limb = ~ik.unobserved
        limb[trunk] = False
        error = np.degrees(np.abs(ik.q - truth))
        assert error[limb].max() < 0.5, dict(zip(np.array(names)[limb], error[limb].round(2)))
        fitted = {b: ik.d.xquat[ik.m.body(b).id].copy() for b in ("chest", "head")}
        _targets(ik, truth, [0.05, 0.02, 0.3], [1, 0, 0, 0])
        for b, quat in fitted.items():
            angle = 2 * np.degrees(np.arccos(min(1.0, abs(quat @ ik.d.xquat[ik.m.body(b).id]))))
            assert angle < 0.5, b


def test_extended_joint_set_fits_its_own_poses_and_recovers_the_limbs(body6):
    """With the shoulder girdle and the freed upper trunk, BODY_25 no longer pins the chest (the girdle can
    take up what the chest does) nor the pelvis's tilt (the lower trunk can bend under it), so the fit is
    checked on what the keypoints do determine: every keypoint, the elbows, knees and ankles joint by joint,
    and the orientation of each upper arm and thigh. The default posture weight resolves the redundancy
    (without it the normal equations are singular along it)."""
    body, model = body6
    ik = KeypointIK(model, body, tolerance=1e-8, smoothness_weight=0.0)
    assert ik.secondary.sum() == 7  # 4 girdle hinges, 3 upper-trunk hinges
    rng = np.random.default_rng(2)
    names = [n.removeprefix("robot:") for n in ik.ind_names]
    limb = np.array([n.endswith(("elbow", "knee", "foot1", "foot2")) for n in names])
    segments = ("right_upper_arm", "left_upper_arm", "right_upper_leg", "left_upper_leg")
    for _ in range(3):
        truth = _pose(ik, rng)
        targets = _targets(ik, truth, [0.05, 0.02, 0.3], [1, 0, 0, 0])
        arms = {b: ik.d.xquat[ik.m.body(b).id].copy() for b in segments}
        ik.reset()
        ik.q = np.clip(truth + rng.normal(0, 0.05, truth.shape), ik.lower, ik.upper)
        ik.root_pos = np.array([0.05, 0.02, 0.3])
        ik.q_prev = None
        res = ik.solve(targets, np.ones(25, bool), max_iterations=200)
        # the posture weights' pull on the redundant joints: ~0.02 mm, and up to ~0.25 mm from the trunk's
        # (these random poses bend and twist the trunk by up to 10°, see TRUNK_POSTURE_WEIGHT)
        assert res.residual_m < 4e-4
        error = np.degrees(np.abs(ik.q - truth))
        assert error[limb].max() < 0.5, dict(zip(np.array(names)[limb], error[limb].round(2)))
        for b, quat in arms.items():
            angle = 2 * np.degrees(np.arccos(min(1.0, abs(quat @ ik.d.xquat[ik.m.body(b).id]))))
            assert angle < 0.5, b


def test_sub_millimetre_on_model_generated_motion(ik):
    rng = np.random.default_rng(3)
    n = 90
    t = np.arange(n) / 30.0
    start, end = _pose(ik, rng, 0.25), _pose(ik, rng, 0.25)
    blend = 0.5 - 0.5 * np.cos(np.pi * t / t[-1])
    targets = np.stack(
        [
            _targets(ik, (1 - b) * start + b * end, [0.02 * b, 0.0, 0.3], [0.0, np.sqrt(0.5), 0.0, np.sqrt(0.5)])
            for b in blend
        ]
    )
    ik.reset()
    out = solve_sequence(ik, targets, np.ones((n, 25), bool))
    err_mm = np.linalg.norm(out["sites"] - targets, axis=-1) * 1000
    assert err_mm.mean() < 0.5
    assert err_mm.max() < 2.0
    assert out["converged"].mean() > 0.95


def test_missing_keypoints_are_skipped_per_frame(ik):
    rng = np.random.default_rng(4)
    truth = _pose(ik, rng, 0.2)
    targets = np.tile(_targets(ik, truth, [0, 0, 0.3], [1, 0, 0, 0]), (6, 1, 1))
    valid = np.ones((6, 25), bool)
    valid[2:4, 4] = False  # RWrist missing for two frames
    targets[2:4, 4] = np.nan
    valid[:, 20] = False  # LSmallToe never seen
    targets[:, 20] = np.nan
    ik.reset()
    out = solve_sequence(ik, targets, valid)
    assert np.isfinite(out["sites"]).all()
    err = np.linalg.norm(out["sites"] - targets, axis=-1)[valid]
    assert err.max() < 1e-3


def test_joint_limits_hold(ik):
    rng = np.random.default_rng(5)
    truth = _pose(ik, rng)
    targets = _targets(ik, truth, [0, 0, 0.3], [1, 0, 0, 0]) * 1.3  # unreachable: stretched body
    ik.reset()
    out = solve_sequence(ik, targets[None], np.ones((1, 25), bool))
    angles = out["hinges"][0]
    lo, hi = ik.m.jnt_range[ik.hinge_ids].T
    assert ((angles >= lo - 1e-9) & (angles <= hi + 1e-9)).all()


def test_a_cold_start_finds_a_supine_infant_from_one_frame():
    """The first frame of a session (or a one-frame session) has no previous pose: three cold starts (see
    `_cold_start`) find a supine infant with flexed limbs from a single frame, in every one of 20 poses. The
    rest pose placed by all keypoints alone left one of these 80 mm off."""
    from egosim.calibration import BodyCalibration
    from egosim_mimo.model import build_model
    from egosim_mimo.synthetic import clean_motion

    keypoints, _, cal = clean_motion(seed=0, n_frames=300)
    body = build_model(BodyCalibration.from_dict(cal.to_dict()))
    cold = KeypointIK(body.compile(), body)
    valid = np.ones(keypoints.shape[:2], dtype=bool)
    errors = []
    for t in range(0, 300, 15):  # each frame on its own, from a cold start
        out = solve_sequence(cold, keypoints[t : t + 1], valid[t : t + 1])
        errors.append(np.linalg.norm(out["sites"][0] - keypoints[t], axis=-1).mean())
    assert max(errors) < 1e-3, np.round(np.array(errors) * 1000, 1)


def test_the_trunk_twist_split_settles_instead_of_drifting(ik):
    """The pelvis and shoulder keypoints see only the sum of the trunk's twists: started from a pose that splits
    it as lumbar -15° / chest +11° (the drift once seen on the scripted session), frames of the same target
    bring the split back near the relaxed one within a second instead of keeping it (smoothness alone would)."""
    rng = np.random.default_rng(6)
    truth = _pose(ik, rng, 0.15)
    names = list(ik.ind_names)
    lumbar, chest = names.index("robot:hip_rot1"), names.index("robot:chest_rot")
    truth[[lumbar, chest]] = np.radians(-2.0), 0.0
    target = _targets(ik, truth, [0, 0, 0.3], [1, 0, 0, 0])
    twisted = truth.copy()
    twisted[[lumbar, chest]] = np.radians(-15.0), np.radians(11.0)
    ik.reset()
    ik.set_state(np.array([0, 0, 0.3]), np.array([1.0, 0, 0, 0]), ik.coupling @ twisted)
    ik.q_prev = ik.q.copy()
    for _ in range(25):
        ik.solve(target, np.ones(25, bool))
    assert abs(np.degrees(ik.q[lumbar]) + 2.0) < 3.0
    assert abs(np.degrees(ik.q[chest])) < 3.0
