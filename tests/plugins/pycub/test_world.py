"""The eyes' world (egosim.world) in pyCub's MuJoCo eyes: on the mattress, above a standing robot's head, seen in
the images of a lying robot, gone with "none"."""

from __future__ import annotations

import io

import numpy as np
import pytest
from egosim.plugin import Retargeted
from egosim.testing.services import unavailable
from egosim.world import MOBILE_ABOVE_HEAD, image_structure

LYING = [0.0, 0.0, 0.15, np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]  # face up: root -x (forward) onto +z


def _motion(kin, root, n=8):
    from egosim_pycub.kinematics import BODY_JOINTS

    q = np.tile(kin.rest, (n, 1))
    q[:, BODY_JOINTS.index("l_shoulder_pitch")] = np.deg2rad(np.linspace(-20, -60, n))
    roots = np.tile(root, (n, 1))
    rot = np.tile(np.array(_matrix(root[3:])), (n, 1, 1))
    keypoints = kin.trajectory_keypoints(q, rot, roots[:, :3])
    return Retargeted(keypoints, list(BODY_JOINTS), q, roots, np.zeros(n, int),
                      state={"timestamps": np.arange(n) / 30.0, "fps": 30.0})  # fmt: skip


def _matrix(wxyz):
    from scipy.spatial.transform import Rotation

    w, x, y, z = wxyz
    return Rotation.from_quat([x, y, z, w]).as_matrix()


def _top(m, d, name):
    g = m.geom(name).id
    return float(d.geom_xpos[g][2] + m.geom_size[g][2])


def test_the_world_is_placed_on_the_support_for_a_lying_and_a_standing_robot(replayer, kin, standing):
    import mujoco

    lying = _motion(kin, LYING)
    world = replayer._world(lying, 0.05, lying.root_poses)
    assert world.kind == "crib" and abs(np.sin(world.yaw_rad)) < 0.2  # the crib along the lying robot (x)
    scene = replayer._eye_scene(32, 24, 55.7, world)
    if scene is None:
        unavailable(f"MuJoCo cannot render here: {replayer._scene_warning}")
    m = scene.model
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    assert _top(m, d, "world_mattress") == pytest.approx(0.05)
    assert m.geom_group[scene.floor_geom] != 0  # the floor box is not drawn under the world
    assert scene.support_geoms == [m.geom("world_mattress").id]

    upright = _motion(kin, standing)
    nose = float(np.nanmax(upright.keypoints[:, 0, 2]))
    world = replayer._world(upright, 0.0, upright.root_poses)
    mobile = min(g.pos[2] - g.size[2] for g in world.part("mobile") if g.kind == "box")
    assert mobile >= nose + 0.10 + MOBILE_ABOVE_HEAD - 1e-9  # above the standing robot's head
    assert world.ceiling_z > mobile
    assert replayer._world(upright, None, upright.root_poses) is None  # no floor, no world


def _replay(kin, tmp_path, **options):
    from egosim.calibration import BodyCalibration
    from egosim.streams import McapSink, iter_messages
    from egosim_pycub.runtime import PyCubEmbodiment
    from PIL import Image

    body = PyCubEmbodiment(BodyCalibration.for_age(9.0), {"vision_width": 32, "vision_height": 24, **options})
    try:
        with McapSink(tmp_path / "streams.mcap") as sink:
            details = body.replay(_motion(kin, LYING), ["vision"], sink)
    finally:
        body.close()
    images = [np.asarray(Image.open(io.BytesIO(msg["data"])).convert("RGB"))
              for _t, _s, msg in iter_messages(tmp_path / "streams.mcap", ["/vision/left", "/vision/right"])]
    return details, images  # fmt: skip


def test_a_lying_robot_sees_the_nursery_and_none_is_the_old_scene(kin, tmp_path):
    details, images = _replay(kin, tmp_path)
    if details["vision_renderer"] != "mujoco":
        unavailable(f"MuJoCo cannot render here: {details.get('vision_renderer_warning')}")
    assert details["world"]["world"] == "crib"
    assert details["world"]["support_top_m"] == pytest.approx(details["floor_height_m"], abs=1e-4)
    assert len(images) == 16 and np.mean([image_structure(i) for i in images]) >= 0.95

    (tmp_path / "none").mkdir()
    details, _ = _replay(kin, tmp_path / "none", world="none")
    assert details["world"] == {"world": "none"}


def test_world_none_builds_the_old_eye_scene(replayer):
    scene = replayer._eye_scene(32, 24, 55.7, None)
    if scene is None:
        unavailable(f"MuJoCo cannot render here: {replayer._scene_warning}")
    m = scene.model
    assert not any(m.geom(g).name.startswith("world_") for g in range(m.ngeom))
    assert m.geom_group[scene.floor_geom] == 0 and scene.support_geoms == [scene.floor_geom]


def test_tinyrenderer_draws_the_world_too(kin, tmp_path):
    details, images = _replay(kin, tmp_path, vision_renderer="tiny")
    assert details["vision_renderer"] == "tiny" and details["world"]["world"] == "crib"
    assert len(images) == 16 and np.mean([image_structure(i) for i in images]) >= 0.95
    (tmp_path / "none").mkdir()
    _details, old = _replay(kin, tmp_path / "none", vision_renderer="tiny", world="none")
    assert np.mean([image_structure(i) for i in old]) < np.mean([image_structure(i) for i in images])
