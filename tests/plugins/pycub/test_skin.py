"""Skin: pyCub's taxels activate where the robot touches itself or the floor, and nowhere else."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest


@pytest.fixture(scope="module")
def skin(replayer, files):
    from egosim_pycub.skin import Skin

    return Skin(pb, replayer.client, replayer.robot, replayer.link_index, files.skin_clouds, radius=0.01)


def _active(skin) -> dict[str, int]:
    act = skin.compute()
    return {link: int(np.count_nonzero(act[sl])) for link, sl in skin.part_slices().items() if act[sl].any()}


def test_hand_on_own_thigh_activates_both(replayer, skin, pose, standing):
    # Left thigh raised to 80 degrees, left forearm and hand resting on it; right arm held away from the body.
    replayer._set_pose(standing, pose(l_hip_pitch=80, l_shoulder_roll=10, l_elbow=40, r_shoulder_roll=40))
    active = _active(skin)
    assert active.get("l_hand", 0) + active.get("l_forearm", 0) > 5, active
    assert active.get("l_upper_leg", 0) > 5, active
    values = skin.activations[skin.activations > 0]
    assert np.all((values > 0) & (values <= 1))


def test_no_activation_when_limbs_are_apart(replayer, skin, pose, standing):
    replayer._set_pose(standing, pose(l_hip_pitch=80, l_shoulder_roll=60, l_elbow=40, r_shoulder_roll=40))
    assert _active(skin) == {}
    replayer._set_pose(standing, pose(l_shoulder_roll=40, r_shoulder_roll=40))
    assert _active(skin) == {}


def test_floor_touch_and_self_touch_only(replayer, files, pose, standing):
    from egosim_pycub.skin import Skin

    # Standing with the soles 3 mm above a floor: the foot taxels sense it unless only self-touch counts.
    replayer._set_pose(standing, pose(l_shoulder_roll=40, r_shoulder_roll=40))
    sole = min(
        p[5][2]
        for p in pb.getClosestPoints(replayer.robot, replayer._add_floor(-5.0), 10.0, physicsClientId=replayer.client)
    )
    floor = replayer._add_floor(sole - 0.003)
    try:
        everything = Skin(pb, replayer.client, replayer.robot, replayer.link_index, files.skin_clouds, 0.01,
                          self_touch_only=False, other_bodies=(floor,))  # fmt: skip
        touched = _active(everything)
        assert touched.get("l_foot", 0) > 10 and touched.get("r_foot", 0) > 10, touched
        assert set(touched) <= {"l_foot", "r_foot"}
        self_only = Skin(pb, replayer.client, replayer.robot, replayer.link_index, files.skin_clouds, 0.01,
                         self_touch_only=True, other_bodies=(floor,))  # fmt: skip
        assert _active(self_only) == {}
        # ... but self-touch still counts with self_touch_only
        replayer._set_pose(standing, pose(l_hip_pitch=80, l_shoulder_roll=10, l_elbow=40, r_shoulder_roll=40))
        assert "l_upper_leg" in _active(self_only)
    finally:
        for body in range(pb.getNumBodies(physicsClientId=replayer.client) - 1, 0, -1):
            pb.removeBody(pb.getBodyUniqueId(body, physicsClientId=replayer.client), physicsClientId=replayer.client)


def test_taxel_filter_matches_casting_every_ray(replayer, skin, pose, standing):
    """The per-taxel box filter only skips rays that cannot hit: same activations as casting every ray."""
    for q in (pose(l_hip_pitch=80, l_shoulder_roll=10, l_elbow=40, r_shoulder_roll=40),
              pose(r_hip_pitch=80, r_shoulder_roll=10, r_elbow=40, l_shoulder_roll=40)):  # fmt: skip
        replayer._set_pose(standing, q)
        rays_before = skin.rays_cast
        filtered = skin.compute().copy()
        rays_filtered = skin.rays_cast - rays_before
        every = skin.compute(taxel_filter=False).copy()
        rays_every = skin.rays_cast - rays_before - rays_filtered
        assert np.count_nonzero(every) > 10
        assert rays_filtered < rays_every
        differ = np.abs(filtered - every) > 0.01
        assert differ.sum() <= 1, np.flatnonzero(differ)  # Bullet's convex ray test may differ on a grazing ray
