"""Metric definitions (CONTRACT §4) on hand-made cases whose answers are known."""

import numpy as np
import pytest
from egosim import metrics
from egosim.keypoints import EFFECTORS, INDEX, N_KEYPOINTS
from hypothesis import given, settings
from hypothesis import strategies as st


def rot_z(angle_deg: float) -> np.ndarray:
    a = np.radians(angle_deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def random_pose(rng, frames=5):
    pos = rng.normal(size=(frames, N_KEYPOINTS, 3)) * 0.1
    pos[:, INDEX["MidHip"]] = 0.0
    return pos


def test_identical_poses_have_zero_error():
    pos = random_pose(np.random.default_rng(0))
    acc = metrics.evaluate(pos, pos)
    assert acc.mae_position_mm == 0
    assert acc.mae_orientation_deg == pytest.approx(0, abs=1e-6)
    assert acc.mae_velocity_deg_per_step == pytest.approx(0, abs=1e-6)
    assert len(acc.keypoints_used) == N_KEYPOINTS


def test_constant_offset_gives_that_position_error():
    pos = random_pose(np.random.default_rng(1))
    acc = metrics.evaluate(pos, pos + np.array([0.003, 0.004, 0.0]))  # 5 mm
    assert acc.mae_position_mm == pytest.approx(5.0)
    assert all(v == pytest.approx(5.0) for v in acc.per_keypoint_mae_mm.values())


@pytest.mark.parametrize("angle", [1.0, 10.0, 45.0, 90.0, 179.0])
def test_rotation_about_midhip_gives_that_orientation_error(angle):
    rng = np.random.default_rng(2)
    pos = random_pose(rng)
    # put every effector in the horizontal plane so a rotation about z turns each direction by exactly `angle`
    for e in EFFECTORS:
        pos[:, INDEX[e], 2] = 0.0
    rotated = pos @ rot_z(angle).T
    acc = metrics.evaluate(pos, rotated)
    assert acc.mae_orientation_deg == pytest.approx(angle, abs=1e-6)
    # a rigid rotation of every frame changes no angular velocity
    assert acc.mae_velocity_deg_per_step == pytest.approx(0.0, abs=1e-6)


def test_velocity_error_of_a_known_sweep():
    frames = 10
    pos = np.zeros((frames, N_KEYPOINTS, 3))
    pos[:, :, 0] = 1.0
    pos[:, INDEX["MidHip"]] = 0.0
    emb = pos.copy()
    for t in range(frames):
        # input effector sweeps 2 deg/step, embodiment 3 deg/step, in the horizontal plane
        pos[t, INDEX["LWrist"]] = rot_z(2.0 * t) @ np.array([1.0, 0, 0])
        emb[t, INDEX["LWrist"]] = rot_z(3.0 * t) @ np.array([1.0, 0, 0])
    vel = metrics.velocity_errors_deg(pos, emb)
    np.testing.assert_allclose(vel[:, EFFECTORS.index("LWrist")], 1.0, atol=1e-9)
    np.testing.assert_allclose(np.delete(vel, EFFECTORS.index("LWrist"), axis=1), 0.0, atol=1e-9)
    w = metrics.angular_velocity_deg(pos)[:, EFFECTORS.index("LWrist")]
    np.testing.assert_allclose(w, 2.0, atol=1e-9)


def test_missing_and_low_confidence_keypoints_are_ignored():
    pos = random_pose(np.random.default_rng(3))
    emb = pos.copy()
    emb[:, INDEX["Nose"]] += 1.0  # a huge error ...
    conf = np.ones(pos.shape[:2])
    conf[:, INDEX["Nose"]] = 0.0  # ... on a keypoint the input never saw confidently
    acc = metrics.evaluate(pos, emb, reference_confidence=conf, min_confidence=0.1)
    assert acc.mae_position_mm == pytest.approx(0.0)
    assert "Nose" not in acc.keypoints_used
    pos2 = pos.copy()
    pos2[2, INDEX["LWrist"]] = np.nan
    acc2 = metrics.evaluate(pos2, pos)
    assert np.isfinite(acc2.mae_position_mm) and acc2.mae_position_mm == 0


def test_hip_neck_scale_undoes_a_uniform_shrink():
    pos = random_pose(np.random.default_rng(4))
    small = pos * 0.25  # about MidHip at the origin
    acc = metrics.evaluate(pos, small, scale_to_reference=True)
    assert acc.position_scale == pytest.approx(4.0)
    assert acc.mae_position_mm == pytest.approx(0.0, abs=1e-9)


def test_shape_mismatch_is_refused():
    with pytest.raises(ValueError):
        metrics.evaluate(np.zeros((2, N_KEYPOINTS, 3)), np.zeros((3, N_KEYPOINTS, 3)))


@settings(max_examples=50, deadline=None)
@given(st.floats(0.5, 170.0), st.integers(0, 10_000))
def test_orientation_error_equals_rotation_angle_about_any_axis(angle, seed):
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    pos = np.zeros((1, N_KEYPOINTS, 3))
    # effectors perpendicular to the axis: rotation turns them by exactly `angle`
    for e in EFFECTORS:
        v = np.cross(axis, rng.normal(size=3))
        pos[0, INDEX[e]] = v / np.linalg.norm(v)
    a = np.radians(angle)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    R = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
    errs = metrics.orientation_errors_deg(pos, pos @ R.T)
    np.testing.assert_allclose(errs, angle, atol=1e-6)
