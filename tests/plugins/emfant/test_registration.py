"""Landmark registration and the joints real captures need (#11): the Neck and shoulder keypoints wherever a
tracker puts them, and a foot turned out of the knee's plane."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from egosim.calibration import BodyCalibration
from egosim.keypoints import INDEX
from egosim_emfant.ik import KeypointIK
from egosim_emfant.model import build_model
from egosim_emfant.registration import MAX_OFFSET_M, apply_offsets, capped_sum, site_offsets


def _sites(im, q):
    d = mujoco.MjData(im.model)
    d.qpos[:] = q
    mujoco.mj_kinematics(im.model, d)
    return d.site_xpos[im.keypoint_site].copy(), d


def _poses(im, n=40, seed=3):
    """Random arm and trunk poses inside the ranges (the shoulder offset must hold in the thorax frame)."""
    rng = np.random.default_rng(seed)
    ranges = im.hinge_ranges()
    out = np.tile(im.model.qpos0, (n, 1))
    for q in out:
        h = np.zeros(len(im.joint_names))
        for i, name in enumerate(im.joint_names):
            if any(k in name for k in ("shoulder", "elbow", "lumbar", "girdle")):
                h[i] = rng.uniform(*(0.5 * ranges[i]))
        q[im.qpos_adr] = im.coupled_hinges(h)
    return out


def test_shoulder_joint_centres_and_the_neck_site_are_registered_where_the_data_has_them():
    """Data whose Neck sits 10 mm forward and whose shoulders sit 8 mm behind the model's in the thorax frame (as
    bvh-freebvh's): registration finds both, the shoulder as a joint centre (the keypoint stays on the joint
    whatever the arm does), and the girdle's pivot stays where it was on the thorax."""
    cal = BodyCalibration.for_age(12)
    truth = build_model(cal, muscles=False)
    moved = {"Neck": np.array([0.010, 0.0, 0.004]), "RShoulder": np.array([-0.008, 0.0, 0.0]),
             "LShoulder": np.array([-0.008, 0.0, 0.0])}  # fmt: skip
    apply_offsets(truth, moved)
    poses = _poses(truth)
    targets = np.array([_sites(truth, q)[0] for q in poses])
    weights = np.ones(targets.shape[:2])
    im = build_model(cal, muscles=False)
    girdle = im.model.joint("r_girdle_elevation").id
    pivot_before = _sites(im, im.model.qpos0)[1].xanchor[girdle].copy()
    found: dict[str, np.ndarray] = {}
    for _ in range(2):
        fit = KeypointIK(im).solve(targets, weights, iterations=30)
        total = capped_sum(found, site_offsets(im, fit.qpos, targets, weights))
        apply_offsets(im, {k: v - found.get(k, 0.0) for k, v in total.items()})
        found = total
    # three keypoints on one rigid thorax: a constant tilt of the thorax and offsets of all three are nearly the
    # same thing to the data, so each offset is found to a few millimetres, in its direction
    for name, offset in moved.items():
        assert np.linalg.norm(found[name] - offset) < 4e-3 and np.dot(found[name], offset) > 0.5 * offset @ offset, name
    np.testing.assert_allclose(_sites(im, im.model.qpos0)[1].xanchor[girdle], pivot_before, atol=1e-9)
    fit = KeypointIK(im).solve(targets, weights, iterations=30)
    assert np.nanmax(fit.residual_mm) < 1.5
    # the cap: a bigger body may move its landmarks further, in proportion
    far = {"Neck": np.array([0.05, 0.0, 0.0])}
    assert np.linalg.norm(capped_sum({}, far)["Neck"]) == MAX_OFFSET_M
    assert np.isclose(np.linalg.norm(capped_sum({}, far, size_factor=2.0)["Neck"]), 2 * MAX_OFFSET_M)


@pytest.mark.parametrize(("joint", "deg"), [("r_knee_rotation", -25.0), ("r_ankle_inversion", 20.0)])
def test_a_foot_turned_or_rolled_out_of_the_knee_plane_is_reached_without_moving_the_knee(joint, deg):
    """Real captures turn the foot 30° out of the plane of hip, knee and ankle (bvh-freebvh) and roll it (Qualisys);
    the tibial rotation and the ankle inversion reach it, so IK leaves the knee where the data has it (it was
    17-22 mm off with a one-DoF knee and ankle)."""
    im = build_model(BodyCalibration.for_age(12), muscles=False)
    q = im.model.qpos0.copy()
    h = np.zeros(len(im.joint_names))
    turned_out = {"r_hip_flexion": 40, "r_knee_flexion": 60, joint: deg, "r_ankle_dorsiflexion": 10}
    for name, angle in turned_out.items():
        h[im.joint_names.index(name)] = np.radians(angle)
    q[im.qpos_adr] = im.coupled_hinges(h)
    target, _ = _sites(im, q)
    weight = np.zeros(len(target))
    for name in ("MidHip", "RHip", "LHip", "Neck", "RKnee", "RAnkle", "RBigToe", "RSmallToe", "RHeel"):
        weight[INDEX[name]] = 1.0
    fitted, fit = KeypointIK(im).cold_start(target, weight, 300)
    sites, _ = _sites(im, fitted)
    errors = {n: np.linalg.norm(sites[INDEX[n]] - target[INDEX[n]]) for n in ("RKnee", "RAnkle", "RBigToe")}
    assert fit < 1e-3 and max(errors.values()) < 2e-3, errors
    assert abs(np.degrees(fitted[im.qpos_adr[im.joint_names.index(joint)]]) - deg) < 3.0
