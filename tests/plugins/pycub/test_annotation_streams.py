"""Behaviour annotation on pyCub: the body map, /touch/contacts and /vision/hands (CONTRACT §8)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as pb
import pytest
from egosim.bodymap import BACK_LOCATIONS, FRONT_LOCATIONS, LIMBS
from egosim.plugin import CONTACTS_TOPIC, HAND_VIEW_TOPIC, Retargeted
from mcap.reader import make_reader
from scipy.spatial.transform import Rotation

STANDING = np.array([0.0, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0])
#: the left hand crosses to the robot's right belly; the right hand is held up ~20 cm in front of the eyes
LEFT_ON_BELLY = {"l_shoulder_pitch": -10, "l_shoulder_roll": 10, "l_shoulder_yaw": 65, "l_elbow": 106}
RIGHT_UP = {"r_shoulder_pitch": -85, "r_shoulder_roll": 10, "r_shoulder_yaw": 40, "r_elbow": 60}


def _mirror(degrees: dict[str, float]) -> dict[str, float]:
    """The same angles on the other arm (iCub's arm joints are mirrored, so the pose is too)."""
    return {("r" if k[0] == "l" else "l") + k[1:]: v for k, v in degrees.items()}


@pytest.fixture(scope="module")
def body_map():
    from egosim_pycub.bodymap import icub_body_map

    return icub_body_map()


# -- the body map ----------------------------------------------------------------------------------------
def test_every_location_is_labelled_and_limbs_are_hands_and_feet(body_map):
    assert body_map.missing_locations() == []
    assert {label.location for label in body_map.labels} == set(FRONT_LOCATIONS) | set(BACK_LOCATIONS)
    assert set(body_map.limbs) == set(LIMBS)
    assert {"l_hand", "l_hand_index_3", "l_hand_thumb_0"} <= set(body_map.limbs["LH"])
    assert "r_foot" in body_map.limbs["RF"] and "r_lower_leg" not in body_map.limbs["RF"]
    for body in body_map.bodies():  # every body ends with an unbounded label: every point has a location
        assert body_map._by_body()[body][-1].bounds == ()


def test_labelled_bodies_are_links_with_geometry(body_map, replayer):
    members = {m for bodies in body_map.limbs.values() for m in bodies}
    assert body_map.bodies() <= set(replayer.link_index) and members <= body_map.bodies()
    colliding = {n for n, i in replayer.link_index.items() if _collides(replayer, i)}
    assert colliding <= body_map.bodies()  # whatever can be touched has a location
    assert body_map.bodies() - colliding == {"l_eye", "r_eye"}  # the eyeballs' geometry is their pupils'


def _collides(replayer, link: int) -> bool:
    return bool(pb.getCollisionShapeData(replayer.robot, link, physicsClientId=replayer.client))


@pytest.mark.parametrize(
    ("body", "point", "location"),
    [
        ("chest", (0.03, -0.05, 0.07), "5L"),  # torso front, low: belly, the robot's left (chest x points left)
        ("chest", (-0.03, -0.05, 0.07), "5R"),
        ("chest", (0.05, 0.10, 0.07), "6L"),
        ("root_link", (-0.04, -0.03, 0.0), "5L"),  # root frame: y points to the robot's right
        ("root_link", (-0.04, 0.03, 0.0), "5R"),
        ("root_link", (0.0, 0.10, -0.06), "4R"),
        ("head", (0.02, 0.20, 0.0), "17L"),  # top of the head
        ("head", (-0.02, 0.20, 0.0), "17R"),
        ("head", (0.03, 0.15, 0.075), "17L"),  # forehead
        ("head", (0.05, 0.08, 0.06), "13L"),  # cheek
        ("head", (-0.01, 0.035, 0.075), "11R"),  # chin
        ("head", (0.075, 0.098, -0.011), "16L"),  # ears
        ("head", (-0.075, 0.098, -0.011), "16R"),
        ("head", (0.03, 0.15, -0.10), "17BL"),
        ("head", (-0.03, 0.06, -0.10), "13BR"),
        ("l_forearm", (-0.037, 0.0, 0.0), "9L"),  # at the elbow ...
        ("l_forearm", (0.10, 0.0, 0.03), "8L"),  # ... at the wrist (the left forearm's x points down)
        ("r_forearm", (0.037, 0.0, 0.0), "9R"),
        ("r_forearm", (-0.10, 0.0, 0.03), "8R"),
        ("r_upper_arm", (0.0, 0.0, -0.07), "10R"),
        ("r_upper_arm", (0.0, 0.0, 0.07), "9R"),
        ("l_upper_leg", (0.0, 0.0, 0.08), "4L"),
        ("l_upper_leg", (0.0, 0.0, -0.13), "3L"),
        ("r_lower_leg", (0.0, 0.0, -0.02), "3R"),
        ("r_lower_leg", (0.0, 0.0, -0.18), "2R"),
        ("l_foot", (0.1, 0.0, 0.0), "1L"),
        ("r_hand", (-0.05, 0.01, 0.0), "7R"),
        ("l_hand_index_2", (0.0, 0.0, 0.0), "7L"),
    ],
)
def test_locate_hand_picked_points(body_map, body, point, location):
    assert body_map.locate(body, point) == location


def _zero_pose_frames(replayer) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    replayer._set_pose(np.array([0.0, 0, 0, 1, 0, 0, 0]), np.zeros(len(replayer.body_ids)), eyes=np.zeros(3))
    out = {}
    for name, i in replayer.link_index.items():
        s = pb.getLinkState(replayer.robot, i, computeForwardKinematics=1, physicsClientId=replayer.client)
        out[name] = (Rotation.from_quat(s[5]).as_matrix(), np.array(s[4]))
    return out


def test_left_and_right_are_mirror_images(body_map, replayer):
    """Points mirrored across the robot's sagittal plane (root y → −y) get the mirrored location."""
    frames = _zero_pose_frames(replayer)
    rng = np.random.default_rng(3)
    agree = total = 0
    for body in sorted(body_map.bodies()):
        twin = {"l": "r", "r": "l"}.get(body[0], "") + body[1:] if body[1] == "_" else body
        if not _collides(replayer, replayer.link_index[body]):
            continue
        lo, hi = np.array(pb.getAABB(replayer.robot, replayer.link_index[body], physicsClientId=replayer.client))
        world = rng.uniform(lo, hi, size=(200, 3))
        mirrored = world * np.array([1.0, -1.0, 1.0])
        (ra, oa), (rb, ob) = frames[body], frames[twin]
        for p, q in zip((world - oa) @ ra, (mirrored - ob) @ rb):
            a, b = body_map.locate(body, p), body_map.locate(twin, q)
            swapped = b[:-1] + {"L": "R", "R": "L"}[b[-1]]
            agree += a == swapped
            total += 1
    assert agree / total > 0.995, (agree, total)


def _link_vertices(files, link: str) -> np.ndarray:
    """Visual-mesh vertices of a link in its own URDF frame (the geometry the body map was measured on)."""
    from egosim_pycub.meshes import read_obj

    node = next(n for n in ET.parse(files.urdf).getroot().findall("link") if n.get("name") == link)
    out = []
    for visual in node.findall("visual"):
        mesh = visual.find("geometry/mesh")
        origin = visual.find("origin")
        xyz = np.array((origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split(), float)
        rpy = np.array((origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split(), float)
        scale = np.array((mesh.get("scale") or "1 1 1").split(), float)
        v, _ = read_obj(files.meshes / "visual" / mesh.get("filename").rsplit("/", 1)[-1])
        out.append(Rotation.from_euler("xyz", rpy).apply(v * scale) + xyz)
    return np.vstack(out)


def test_landmarks_are_remeasured_and_every_label_has_surface(body_map, replayer, files, kin):
    from egosim_pycub import bodymap as bm

    frames = _zero_pose_frames(replayer)

    def local(link, keypoint):
        rot, origin = frames[link]
        return rot.T @ (kin.zero_keypoints[keypoint] - origin)

    np.testing.assert_allclose(local("l_upper_arm", "LElbow")[2], bm.UPPER_ARM_ELBOW_Z, atol=2e-3)
    np.testing.assert_allclose(local("r_forearm", "RElbow")[0], bm.FOREARM_ELBOW_X, atol=2e-3)
    np.testing.assert_allclose(local("l_forearm", "LElbow")[0], -bm.FOREARM_ELBOW_X, atol=2e-3)
    np.testing.assert_allclose(local("r_upper_leg", "RKnee")[2], bm.THIGH_KNEE_Z, atol=2e-3)
    np.testing.assert_allclose(local("r_lower_leg", "RAnkle")[2], -bm.SHANK_LENGTH, atol=2e-3)
    np.testing.assert_allclose(local("chest", "MidHip")[1], bm.CHEST_HIP_Y, atol=2e-3)
    np.testing.assert_allclose(local("chest", "Neck")[1], bm.CHEST_SHOULDER_Y, atol=2e-3)
    np.testing.assert_allclose(local("head", "LEye")[1], bm.HEAD_EYE_Y, atol=2e-3)
    np.testing.assert_allclose(np.abs(local("head", "REar")), np.abs(bm.HEAD_EAR), atol=2e-3)
    # every label of every cut link holds some of that link's surface
    for link in ("root_link", "chest", "head", "l_upper_arm", "r_forearm", "l_upper_leg", "r_lower_leg", "neck_1"):
        vertices = _link_vertices(files, link)[::5]
        found = {body_map.locate(link, v) for v in vertices}
        assert found == {label.location for label in body_map.labels if label.body == link}, link


def test_runtime_body_map_is_the_plugins(files):
    from egosim.calibration import BodyCalibration
    from egosim_pycub.bodymap import icub_body_map
    from egosim_pycub.runtime import PyCubEmbodiment

    body = PyCubEmbodiment(BodyCalibration.for_age(9.0))
    assert body.body_map() == icub_body_map()
    assert body.manifest.api_version == 2


# -- contacts and hand views without a replay --------------------------------------------------------------
def test_mirrored_pose_touches_the_mirrored_location(replayer, pose, body_map):
    from egosim.annotation.contacts import label_contacts

    for degrees, limb, where in ((LEFT_ON_BELLY, "LH", "5R"), (_mirror(LEFT_ON_BELLY), "RH", "5L")):
        replayer._set_pose(STANDING, pose(**degrees))
        contacts = replayer.contacts.compute()
        assert where in label_contacts({"contacts": contacts}, body_map).get(limb, {}), contacts
    replayer._set_pose(STANDING, pose(l_shoulder_roll=40, r_shoulder_roll=40))
    assert replayer.contacts.compute() == []  # arms held away: nothing touches


def _hand_ids(replayer, limb: str) -> list[int]:
    from egosim_pycub.bodymap import LIMB_LINKS

    return [replayer.robot + ((replayer.link_index[n] + 1) << 24) for n in LIMB_LINKS[limb]]


def test_hand_view_agrees_with_the_rendered_image(replayer, pose):
    from egosim_pycub.vision import EyeCameras, HandViews

    replayer._set_pose(STANDING, replayer.kin.rest, eyes=np.zeros(3))
    cams = EyeCameras(pb, replayer.client, replayer.robot, replayer.link_index, replayer.joint_index, 64, 48,
                      60.0, replayer.limits)  # fmt: skip
    views = HandViews(pb, replayer.client, replayer.robot, replayer.link_index, cams)
    seen = 0
    for degrees, raised in (
        (RIGHT_UP, "RH"),
        (_mirror(RIGHT_UP), "LH"),
        ({"l_shoulder_roll": 40, "r_shoulder_roll": 40}, None),
    ):
        replayer._set_pose(STANDING, pose(**degrees), eyes=np.zeros(3))
        message = views.compute()
        centres = views.centres()
        for eye, name in enumerate(("left", "right")):
            seg = cams.render(eye, segmentation=True)[1]
            position, rotation = cams.camera(eye)
            for h, limb in enumerate(("LH", "RH")):
                view = message["eyes"][name][limb]
                assert set(view) == {"in_view", "occluded", "distance_m", "area_px"}
                assert view["in_view"] == (limb == raised), (degrees, name, limb)
                pixels = int(np.isin(seg, _hand_ids(replayer, limb)).sum())
                if not view["in_view"]:
                    assert view["area_px"] == 0.0
                    continue
                seen += 1
                assert pixels > 50 and not view["occluded"], (degrees, name, limb, pixels)
                # the centre projects onto the hand in the picture (checks the camera axes, not just the count)
                x, y, z = rotation.T @ (centres[h] - position)
                focal = 0.5 * 48 / np.tan(np.radians(30.0))
                col, row = int(32 + focal * x / -z), int(24 - focal * y / -z)
                patch = seg[max(row - 2, 0) : row + 3, max(col - 2, 0) : col + 3]
                assert np.isin(patch, _hand_ids(replayer, limb)).any(), (name, limb, row, col)
    assert seen == 4  # each raised hand, in both eyes


def test_a_hand_behind_something_is_occluded(replayer, pose):
    from egosim_pycub.vision import EyeCameras, HandViews

    c = replayer.client
    replayer._set_pose(STANDING, pose(**RIGHT_UP), eyes=np.zeros(3))
    cams = EyeCameras(pb, c, replayer.robot, replayer.link_index, replayer.joint_index, 48, 48, 60.0, replayer.limits)
    views = HandViews(pb, c, replayer.robot, replayer.link_index, cams)
    eye, hand = cams.camera(0)[0], views.centres()[1]
    before = np.isin(cams.render(0, segmentation=True)[1], _hand_ids(replayer, "RH")).sum()
    shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.04] * 3, physicsClientId=c)
    look = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[0.04] * 3, physicsClientId=c)
    box = pb.createMultiBody(0, shape, look, (eye + 0.4 * (hand - eye)).tolist(), physicsClientId=c)
    try:
        view = views.compute()["eyes"]["left"]["RH"]
        after = np.isin(cams.render(0, segmentation=True)[1], _hand_ids(replayer, "RH")).sum()
    finally:
        pb.removeBody(box, physicsClientId=c)
    assert view["in_view"] and view["occluded"]  # still in the picture's frame, but behind the box
    assert before > 50 and after < before / 4, (before, after)
    assert not views.compute()["eyes"]["left"]["RH"]["occluded"]


# -- a short replay into a real MCAP -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def replayed(tmp_path_factory, kin):
    from egosim.calibration import BodyCalibration
    from egosim.streams import McapSink
    from egosim_pycub.kinematics import BODY_JOINTS
    from egosim_pycub.runtime import PyCubEmbodiment

    n = 4
    q = kin.rest.copy()
    for name, value in {**LEFT_ON_BELLY, **RIGHT_UP}.items():
        q[BODY_JOINTS.index(name)] = np.deg2rad(value)
    q = np.tile(q, (n, 1))
    roots = np.tile(STANDING, (n, 1))
    keypoints = kin.trajectory_keypoints(q, np.tile(np.eye(3), (n, 1, 1)), roots[:, :3])
    retargeted = Retargeted(keypoints, list(BODY_JOINTS), q, roots, np.zeros(n, int),
                            state={"timestamps": np.arange(n) / 30.0, "fps": 30.0})  # fmt: skip
    body = PyCubEmbodiment(BodyCalibration.for_age(9.0), {"vision_width": 24, "vision_height": 24})
    out = tmp_path_factory.mktemp("pycub-annotation") / "streams.mcap"
    try:
        with McapSink(out) as sink:
            details = body.replay(retargeted, ["touch", "vision"], sink)
        body_map = body.body_map()
    finally:
        body.close()
    messages: dict[str, list] = {}
    with open(out, "rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages():
            if channel.topic in (CONTACTS_TOPIC, HAND_VIEW_TOPIC, "/vision/left"):
                messages.setdefault(channel.topic, []).append(
                    json.loads(message.data) if channel.topic != "/vision/left" else None
                )
    return details, messages, body_map, n


def test_contacts_stream_names_the_touching_limb_and_location(replayed):
    from egosim.annotation.contacts import label_contacts

    details, messages, body_map, n = replayed
    assert len(messages[CONTACTS_TOPIC]) == n
    for message in messages[CONTACTS_TOPIC]:
        state = label_contacts(message, body_map)
        assert "5R" in state["LH"], state  # the left hand on the robot's right belly
        assert "RH" not in state  # the raised right hand touches nothing
        for contact in message["contacts"]:
            assert len(contact["bodies"]) == 2 and len(contact["points"]) == 2 and len(contact["taxels"]) == 2
            assert all(len(p) == 3 for p in contact["points"])
        chest = next(c for c in message["contacts"] if c["bodies"] == ["chest", "l_hand"])
        assert chest["force"] is None  # no self-collision in the simulation, so no self-contact force
        assert all(isinstance(k, int) for k in chest["taxels"])  # both links have skin
        # points are in the link frames (the world point is ~0.7 m up): the chest's front, low, right of centre
        assert chest["points"][0][2] > 0.05 and chest["points"][0][0] < 0 and chest["points"][0][1] < -0.025
        feet = {c["bodies"][0]: c for c in message["contacts"] if c["bodies"][1] == "floor"}
        assert {"l_foot", "r_foot"} <= set(feet)  # standing on the floor, which is placed under the soles
        assert feet["l_foot"]["taxels"][0] > 0 and feet["l_foot"]["taxels"][1] is None
    assert details["contact_frames"] == n


def test_hand_view_stream_sees_the_raised_hand(replayed):
    details, messages, _, n = replayed
    views = messages[HAND_VIEW_TOPIC]
    assert len(views) == n == len(messages["/vision/left"])  # every frame, alongside the rendered images
    for message in views:
        for eye in ("left", "right"):
            right, left = message["eyes"][eye]["RH"], message["eyes"][eye]["LH"]
            assert right["in_view"] and not right["occluded"] and 0.1 < right["distance_m"] < 0.3
            assert right["area_px"] > 0
            assert not left["in_view"] and left["area_px"] == 0.0
    assert {"contacts", "hand_view", "touch", "vision", "simulation"} <= set(details["timings"])
