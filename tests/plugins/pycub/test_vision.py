"""Eye cameras: real images from the eye links; fixating a raised hand puts it in view (checked on pixels)."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
from egosim.testing.services import unavailable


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


def test_egl_renderer_shows_the_fixated_hand_or_falls_back(files, kin, pose):
    """PyBullet's EGL plugin (Mesa's software EGL headless); when it cannot load, TinyRenderer and a warning."""
    from egosim_pycub.manifest import MANIFEST
    from egosim_pycub.replay import Replayer
    from egosim_pycub.vision import EyeCameras

    # own client: the plugin takes over all renders of its client, and draws only bodies loaded after it
    rep = Replayer(files, kin, {**MANIFEST.default_options, "vision_renderer": "egl"})
    try:
        renderer, plugin, warning = rep._renderer
        if plugin is None:
            assert renderer == pb.ER_TINY_RENDERER and "TinyRenderer" in warning
            unavailable(f"EGL unavailable here: {warning}")  # the setup command installs it: in CI this must run
        assert renderer == pb.ER_BULLET_HARDWARE_OPENGL and warning is None
        root = np.array([0.0, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0])
        rep._set_pose(root, pose(l_shoulder_pitch=-60, l_shoulder_roll=30, l_elbow=100), eyes=np.zeros(3))
        cam = EyeCameras(pb, rep.client, rep.robot, rep.link_index, rep.joint_index, 48, 48, 60.0, rep.limits,
                         renderer=renderer)  # fmt: skip
        hand = np.array(pb.getLinkState(rep.robot, rep.link_index["l_hand"], computeForwardKinematics=1,
                                        physicsClientId=rep.client)[0])  # fmt: skip
        cam.fixate(hand)
        rgb, seg = cam.render(0, segmentation=True)
        assert rgb.shape == (48, 48, 3) and rgb.std() > 5
        hand_mask = np.isin(seg, [rep.robot + ((rep.link_index[n] + 1) << 24) for n in rep.link_index
                                  if n.startswith("l_hand")])  # fmt: skip
        assert hand_mask.sum() > 100
        assert np.abs(rgb[hand_mask].astype(int).mean(axis=0) - rgb[~hand_mask].astype(int).mean(axis=0)).sum() > 20
    finally:
        rep.close()


def test_egl_failure_falls_back_to_tinyrenderer_with_a_warning():
    from types import SimpleNamespace

    from egosim_pycub.vision import load_renderer

    def refusing(*_, **__):
        return -1

    def raising(*_, **__):
        raise pb.error("cannot load EGL")

    for load in (refusing, raising):
        fake = SimpleNamespace(ER_TINY_RENDERER=pb.ER_TINY_RENDERER, ER_BULLET_HARDWARE_OPENGL=pb.ER_BULLET_HARDWARE_OPENGL,
                               error=pb.error, loadPlugin=load)  # fmt: skip
        renderer, plugin, warning = load_renderer(fake, 0, "egl")
        assert renderer == pb.ER_TINY_RENDERER and plugin is None
        assert "EGL" in warning and "TinyRenderer" in warning
    assert load_renderer(pb, 0, "tiny") == (pb.ER_TINY_RENDERER, None, None)


def test_frustum_culling_leaves_the_images_unchanged(replayer, pose):
    """Links whose visual box is outside an eye's view are hidden for that image (#23): same pixels, same mask."""
    from egosim_pycub.vision import EyeCameras

    culler = replayer.culler
    try:
        plain = EyeCameras(pb, replayer.client, replayer.robot, replayer.link_index, replayer.joint_index,
                           48, 48, 60.0, replayer.limits)  # fmt: skip
        culled = EyeCameras(pb, replayer.client, replayer.robot, replayer.link_index, replayer.joint_index,
                            48, 48, 60.0, replayer.limits, culler=culler)  # fmt: skip
        root = np.array([0.0, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0])
        poses = [
            pose(l_shoulder_pitch=-60, l_shoulder_roll=30, l_elbow=100),
            pose(neck_pitch=-30, l_hip_pitch=70, r_hip_pitch=60, l_knee=-40),
            pose(r_shoulder_pitch=-80, r_elbow=90, neck_yaw=30),
        ]
        hidden = 0
        for q in poses:
            replayer._set_pose(root, q, eyes=np.zeros(3))
            hand = np.array(pb.getLinkState(replayer.robot, replayer.link_index["l_hand"], computeForwardKinematics=1,
                                            physicsClientId=replayer.client)[0])  # fmt: skip
            for fixate in (False, True):
                if fixate:
                    plain.fixate(hand)
                for eye in (0, 1):
                    culler.restore()
                    rgb, seg = plain.render(eye, segmentation=True)
                    rgb_c, seg_c = culled.render(eye, segmentation=True)
                    hidden += int((~culler.shown).sum())
                    np.testing.assert_array_equal(rgb, rgb_c)
                    np.testing.assert_array_equal(seg, seg_c)
        assert hidden > 0  # something was culled
    finally:
        culler.restore()


#: the iCub's eye camera (iKinGazeCtrl's camera calibration example, 320 x 240 px): vertical focal length in px
ICUB_FY_320x240 = 227.041


def test_default_eyes_have_the_icubs_field_of_view(replayer):
    """Default images are 4:3 with the iCub's vertical focal length scaled to their size; checked on pixels:
    a small ball at known angles off the gaze lands where a pinhole with that focal length puts it."""
    from egosim_pycub.manifest import MANIFEST
    from egosim_pycub.vision import EyeCameras

    o = MANIFEST.default_options
    width, height, fov = o["vision_width"], o["vision_height"], o["vision_fov_deg"]
    assert width * 3 == height * 4
    assert 120 / np.tan(np.radians(fov) / 2) == pytest.approx(ICUB_FY_320x240, abs=0.5)
    c = replayer.client
    replayer._set_pose(np.array([0.0, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0]), replayer.kin.rest, eyes=np.zeros(3))
    cams = EyeCameras(pb, c, replayer.robot, replayer.link_index, replayer.joint_index, width, height, fov,
                      replayer.limits)  # fmt: skip
    focal = (height / 2) / np.tan(np.radians(fov) / 2)
    eye, axes = cams.camera(0)  # columns: image right, image up, backwards
    look = pb.createVisualShape(pb.GEOM_SPHERE, radius=0.015, rgbaColor=[1, 0, 0, 1], physicsClientId=c)
    # 33° to the right is inside the iCub's 35.2° half-width, outside a 60° x 60° camera's 30°; 25° up likewise
    for right, up in ((33.0, 0.0), (0.0, 25.0), (-20.0, -15.0)):
        x, y = np.tan(np.radians(right)), np.tan(np.radians(up))
        ball = pb.createMultiBody(0, -1, look, (eye + axes @ np.array([x, y, -1.0])).tolist(), physicsClientId=c)
        try:
            seg = cams.render(0, segmentation=True)[1]
        finally:
            pb.removeBody(ball, physicsClientId=c)
        rows, cols = np.nonzero(seg == ball)
        assert len(rows) > 3, (right, up)
        assert cols.mean() + 0.5 == pytest.approx(width / 2 + focal * x, abs=1.0), (right, up)
        assert rows.mean() + 0.5 == pytest.approx(height / 2 - focal * y, abs=1.0), (right, up)


def _mujoco_scene(replayer, width, height, fov):
    scene = replayer._eye_scene(width, height, fov)
    if scene is None:  # EGL/Mesa are installed by the setup command: in CI this must run
        unavailable(f"MuJoCo cannot render here: {replayer._scene_warning}")
    return scene


def _agreement(seg: np.ndarray, other: np.ndarray) -> float:
    """Fraction of pixels whose label `other` has within one pixel (rasterisers differ on edge pixels)."""
    padded = np.pad(other, 1, constant_values=-2)
    h, w = seg.shape
    near = np.stack([padded[i : i + h, j : j + w] for i in range(3) for j in range(3)])
    return float((near == seg[None]).any(axis=0).mean())


def test_mujoco_eyes_see_what_tinyrenderer_sees(replayer, pose):
    """The default renderer (#23) draws the same robot, floor and view as TinyRenderer: per pixel the same link
    (or floor, or nothing) up to one pixel at edges in >= 99 % of the pixels of every image, the fixated hand as
    large as TinyRenderer has it, and the hand's own pixels differ from the arm lowered."""
    from egosim_pycub.vision import EyeCameras

    c = replayer.client
    floor = replayer._add_floor(0.3)
    scene = _mujoco_scene(replayer, 64, 48, 55.7)
    scene.set_floor(floor, 0.3)
    try:
        args = (pb, c, replayer.robot, replayer.link_index, replayer.joint_index, 64, 48, 55.7, replayer.limits)
        mj = EyeCameras(*args, culler=replayer.culler, scene=scene)
        tiny = EyeCameras(*args)
        root = np.array([0.0, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0])
        hand_ids = [replayer.robot + ((replayer.link_index[n] + 1) << 24) for n in replayer.link_index
                    if n.startswith("l_hand")]  # fmt: skip
        seen = 0
        for q in (pose(l_shoulder_pitch=-60, l_shoulder_roll=30, l_elbow=100),
                  pose(l_shoulder_pitch=-30, l_shoulder_roll=20, l_elbow=60, l_hip_pitch=60)):  # fmt: skip
            replayer._set_pose(root, q, eyes=np.zeros(3))
            hand = np.array(pb.getLinkState(replayer.robot, replayer.link_index["l_hand"], computeForwardKinematics=1,
                                            physicsClientId=c)[0])  # fmt: skip
            mj.fixate(hand)
            for eye in (0, 1):
                rgb, seg = mj.render(eye, segmentation=True)
                rgb_t, seg_t = tiny.render(eye, segmentation=True)
                assert rgb.shape == rgb_t.shape == (48, 64, 3) and rgb.dtype == np.uint8
                assert _agreement(seg, seg_t) >= 0.99 and _agreement(seg_t, seg) >= 0.99
                assert (seg == seg_t).mean() >= 0.9
                assert np.isin(seg, floor).any() == np.isin(seg_t, floor).any()
                in_hand = np.isin(seg, hand_ids)
                seen += int(in_hand.sum() > 50)
                assert abs(int(in_hand.sum()) - int(np.isin(seg_t, hand_ids).sum())) <= 0.25 * in_hand.sum() + 5
        assert seen >= 3
        replayer._set_pose(root, pose(l_shoulder_roll=30), eyes=None)
        lowered = mj.render(0)
        diff = np.abs(rgb.astype(int) - lowered.astype(int)).sum(axis=2)
        if in_hand.any():
            assert diff[in_hand].mean() > 30
    finally:
        scene.set_floor(None)
        pb.removeBody(floor, physicsClientId=c)
        replayer.culler.restore()


def test_mujoco_eyes_need_their_culler(replayer):
    from egosim_pycub.vision import EyeCameras

    scene = _mujoco_scene(replayer, 64, 48, 55.7)
    with pytest.raises(ValueError, match="FrustumCuller"):
        EyeCameras(pb, replayer.client, replayer.robot, replayer.link_index, replayer.joint_index, 64, 48, 55.7,
                   replayer.limits, scene=scene)  # fmt: skip


def test_mujoco_failure_falls_back_to_tinyrenderer_with_a_warning(files, kin, monkeypatch):
    import egosim_pycub.replay as replay
    from egosim_pycub.manifest import MANIFEST

    def refusing(*_, **__):
        raise RuntimeError("no offscreen OpenGL backend for MuJoCo")

    monkeypatch.setattr(replay, "MujocoEyes", refusing)
    rep = replay.Replayer(files, kin, MANIFEST.default_options)
    try:
        assert rep._eye_scene(64, 48, 55.7) is None
        assert "MuJoCo" in rep._scene_warning and "TinyRenderer" in rep._scene_warning
    finally:
        rep.close()


def test_mujoco_eyes_are_built_after_the_simplified_meshes_were_removed(files, kin, monkeypatch, tmp_path):
    """MuJoCo reads the meshes when vision first runs, maybe long after the robot was loaded: the process-wide
    simplified copies the URDF names are made again if someone removed them meanwhile. (Played on a copy of
    the process's folder: the other tests' robots keep theirs.)"""
    import shutil

    from egosim_pycub import data
    from egosim_pycub.manifest import MANIFEST
    from egosim_pycub.replay import Replayer

    copy = tmp_path / "visual"
    shutil.copytree(data._simplified_dir(), copy)
    monkeypatch.setattr(data, "_SIMPLIFIED_DIR", [copy])
    monkeypatch.setattr(data, "_SIMPLIFIED", {key: copy / path.name for key, path in data._SIMPLIFIED.items()})
    rep = Replayer(files, kin, MANIFEST.default_options)
    try:
        shutil.rmtree(copy)
        scene = rep._eye_scene(64, 48, 55.7)
        if scene is None:
            assert "opening file" not in (rep._scene_warning or "")
            unavailable(f"MuJoCo cannot render here: {rep._scene_warning}")
        assert scene.model.nmesh > 50
    finally:
        rep.close()
