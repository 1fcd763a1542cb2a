"""The iCub lying on the shared crib mattress (egosim.support): placement, rest, support force, touch."""

from __future__ import annotations

import json

import numpy as np
import pytest
from egosim.plugin import CONTACTS_TOPIC, Retargeted
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

N_FRAMES = 40  # still frames need a 0.5 s window on both sides of them at 30 fps


def _supine(kin, n: int = N_FRAMES, z: float = 0.3) -> Retargeted:
    """Lying still on its back (root x, the robot's backward, points down), knees and elbows bent."""
    from egosim_pycub.kinematics import BODY_JOINTS

    q = kin.rest.copy()
    for name, value in {"l_hip_pitch": 40, "r_hip_pitch": 40, "l_knee": -60, "r_knee": -60, "l_elbow": 60,
                        "r_elbow": 60, "l_shoulder_roll": 20, "r_shoulder_roll": 20}.items():  # fmt: skip
        q[BODY_JOINTS.index(name)] = np.deg2rad(value)
    q = np.tile(q, (n, 1))
    rot = Rotation.from_euler("y", 90, degrees=True)
    roots = np.tile([0.0, 0.0, z, *np.roll(rot.as_quat(), 1)], (n, 1))  # quaternion w x y z
    keypoints = kin.trajectory_keypoints(q, np.tile(rot.as_matrix(), (n, 1, 1)), roots[:, :3])
    return Retargeted(keypoints, list(BODY_JOINTS), q, roots, np.zeros(n, int),
                      state={"timestamps": np.arange(n) / 30.0, "fps": 30.0})  # fmt: skip


def _replay(tmp_path, retargeted: Retargeted, **options):
    from egosim.calibration import BodyCalibration
    from egosim.streams import McapSink
    from egosim_pycub.runtime import PyCubEmbodiment

    body = PyCubEmbodiment(BodyCalibration.for_age(9.0), {"vision_width": 16, "vision_height": 12, **options})
    out = tmp_path / "streams.mcap"
    try:
        with McapSink(out) as sink:
            details = body.replay(retargeted, ["touch"], sink)
    finally:
        body.close()
    with open(out, "rb") as fh:
        contacts = [json.loads(m.data) for _, _, m in make_reader(fh).iter_messages(topics=[CONTACTS_TOPIC])]
    return details, contacts


@pytest.fixture(scope="module")
def lying(tmp_path_factory, kin):
    return _replay(tmp_path_factory.mktemp("pycub-mattress"), _supine(kin))


def test_the_mattress_carries_the_weight_of_the_still_robot(lying):
    details, contacts = lying
    support = details["support"]
    assert details["plausibility"]["support_fraction"] == pytest.approx(1.0, abs=0.15)
    assert details["plausibility"]["helper_force_bw"] == 0.0
    assert support["frames_on_mattress"] == N_FRAMES and support["still_frames"] > 0
    weight = support["robot_weight_n"]
    assert 300 < weight < 360  # pyCub's iCub: 33.5 kg
    for message in contacts:  # the floor contacts' forces are the mattress's load: the weight, on the back
        floor = {c["bodies"][0]: c["force"] for c in message["contacts"] if c["bodies"][1] == "floor"}
        assert sum(floor.values()) == pytest.approx(weight, rel=0.15), floor
        assert floor.get("chest", 0.0) > 0.5 * weight, floor


def test_the_mattress_is_placed_under_the_robot_not_where_it_was_put(tmp_path, kin):
    """The same motion 20 cm higher rests on a mattress 20 cm higher: the surface comes from the motion."""
    low, _ = _replay(tmp_path, _supine(kin, z=0.3))
    high, _ = _replay(tmp_path, _supine(kin, z=0.5))
    assert high["floor_height_m"] - low["floor_height_m"] == pytest.approx(0.2, abs=1e-3)
    given, _ = _replay(tmp_path, _supine(kin, z=0.3), floor_height_m=low["floor_height_m"] + 0.01)
    assert given["support"]["placement"] == "given"
    # a top 1 cm higher lifts the body by 1 cm: the rest does not depend on where the top is
    assert given["support"]["lift_mm_median"] - low["support"]["lift_mm_median"] == pytest.approx(10.0, abs=0.5)


def test_a_rigid_floor_instead(tmp_path, kin):
    details, contacts = _replay(tmp_path, _supine(kin), mattress=False)
    assert "support" not in details and details["plausibility"]["support_fraction"] is None
    assert details["floor_height_m"] is not None


def test_sunk_taxels_are_pressed(replayer, files, pose, standing):
    """Taxels below a support surface's top feel it (a ray cast from inside the floor would hit nothing)."""
    import pybullet as pb
    from egosim_pycub.skin import Skin

    replayer._set_pose(standing, pose(l_shoulder_roll=40, r_shoulder_roll=40))
    c = replayer.client
    probe = replayer._add_floor(-5.0)
    sole = min(p[5][2] for p in pb.getClosestPoints(replayer.robot, probe, 10.0, physicsClientId=c))
    pb.removeBody(probe, physicsClientId=c)
    floor = replayer._add_floor(sole + 0.02)  # the soles 2 cm into the mattress
    try:
        plain = Skin(pb, c, replayer.robot, replayer.link_index, files.skin_clouds, 0.01, other_bodies=(floor,))
        sunk = Skin(pb, c, replayer.robot, replayer.link_index, files.skin_clouds, 0.01, other_bodies=(floor,),
                    surface=(floor, sole + 0.02))  # fmt: skip
        feet = sunk.part_slices()["l_foot"]
        assert np.count_nonzero(plain.compute()[feet]) < 10
        pressed = sunk.compute()[feet]
        assert np.count_nonzero(pressed == 1.0) > 50 and (sunk.hit_body[feet][pressed > 0] == floor).all()
    finally:
        pb.removeBody(floor, physicsClientId=c)
