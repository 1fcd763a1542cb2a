"""EMFANT's behaviour-annotation part (API version 2): the body map, `/touch/contacts` and `/vision/hands`."""

from __future__ import annotations

import dataclasses
import json
from collections import Counter

import numpy as np
import pytest
from egosim.bodymap import FRONT_LOCATIONS
from egosim.calibration import BodyCalibration
from egosim.plugin import CONTACTS_TOPIC, HAND_VIEW_TOPIC, REPORTED_DISTANCE_M, Motion
from egosim.session import Session
from egosim.streams import McapSink
from egosim_emfant.demo_motion import posed_session
from egosim_emfant.embodiment import EmfantEmbodiment

AGE = 6.0
#: Left hand laid on the left belly; right arm from resting at the side to the hand held in front of the face
#: (poses checked on the kinematic model: the hand box meets the abdomen with the forearm clear of the trunk — the
#: elbow out to the side, the arm rotated in — and the right hand projects into both eyes).
START = {"l_shoulder_abduction": 30, "r_shoulder_abduction": 20}
END = {"l_shoulder_flexion": -10, "l_shoulder_abduction": 35, "l_shoulder_rotation": 60, "l_elbow_flexion": 110,
       "r_shoulder_flexion": 60, "r_shoulder_rotation": 30, "r_elbow_flexion": 90}  # fmt: skip
ARRIVED = 15  # frames the movement takes


@pytest.fixture(scope="module")
def body():
    return EmfantEmbodiment(BodyCalibration.for_age(AGE), {"floor_height_m": 0.0})


@pytest.fixture(scope="module")
def bodymap(body):
    return body.body_map()


def _session(n_frames: int = 36) -> Session:
    """Keypoints of the moving body standing on the floor at z = 0 (like test_retarget's hand on the chest)."""
    return posed_session(BodyCalibration.for_age(AGE), START, END, n_frames=n_frames, ramp_frames=ARRIVED)


def _read(path, topic: str) -> list[dict]:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return [json.loads(msg.data) for _s, _c, msg in make_reader(fh).iter_messages(topics=[topic])]


@pytest.fixture(scope="module")
def replayed(body, tmp_path_factory):
    session = _session()
    r = body.retarget(Motion(session.positions, session.confidence, session.timestamps, session.fps, session.names))
    path = tmp_path_factory.mktemp("emfant-annotation") / "streams.mcap"
    with McapSink(path) as sink:
        details = body.replay(r, ["touch"], sink)
    return r, details, path


# -- body map ---------------------------------------------------------------------------------------------
def test_body_map_covers_every_front_location_on_real_bodies(body, bodymap):
    assert bodymap.missing_locations() == []
    named = {label.location for label in bodymap.labels}
    assert set(FRONT_LOCATIONS) <= named
    assert {"13BL", "13BR", "17BL", "17BR"} <= named
    m = body.kinematic.model
    model_bodies = {m.body(i).name for i in range(m.nbody)}
    assert bodymap.bodies() <= model_bodies
    assert bodymap.bodies() == set(body.kinematic.segment_names)  # all 17 segments carry a location
    assert dict(bodymap.limbs) == {"LH": ("l_hand",), "RH": ("r_hand",), "LF": ("l_foot",), "RF": ("r_foot",)}
    for b in bodymap.bodies():  # every body ends with an unbounded label: each point gets a location
        assert [lab for lab in bodymap.labels if lab.body == b][-1].bounds == ()


def _head_point(body, direction) -> np.ndarray:
    """A point on the head sphere's surface (head frame) in a direction from its centre."""
    head = body.kinematic.layout.segments["head"].geoms[0]
    u = np.asarray(direction, dtype=float)
    return np.asarray(head.pos) + head.size[0] * u / np.linalg.norm(u)


def test_locate_hand_picked_points(body, bodymap):
    seg = body.kinematic.layout.segments
    shank = float(np.linalg.norm(seg["l_foot"].pos))
    upper_arm = float(np.linalg.norm(seg["l_forearm"].pos))
    thigh = float(np.linalg.norm(seg["l_shank"].pos))
    ab = seg["abdomen"].geoms[0]
    belly_z, belly_r = ab.fromto[2], ab.size[0]
    loc = bodymap.locate
    assert loc("abdomen", (belly_r, 0.01, belly_z)) == "5L"  # front of the lower trunk, a little left
    assert loc("abdomen", (belly_r, -0.01, belly_z)) == "5R"
    assert loc("thorax", (0.04, 0.02, 0.03)) == "6L"
    assert loc("l_shank", (0.02, 0.0, -0.8 * shank)) == "2L"  # distal shin
    assert loc("l_shank", (0.02, 0.0, -0.1 * shank)) == "3L"  # just below the knee
    assert loc("l_thigh", (0.02, 0.0, -0.9 * thigh)) == "3L"
    assert loc("l_thigh", (0.02, 0.0, -0.2 * thigh)) == "4L"
    assert loc("r_upper_arm", (0.0, 0.0, -0.2 * upper_arm)) == "10R"
    assert loc("r_upper_arm", (0.0, 0.0, -0.95 * upper_arm)) == "9R"
    assert loc("r_forearm", (0.0, 0.0, -0.05)) == "8R"
    assert loc("l_hand", (0.0, 0.0, -0.03)) == "7L"
    assert loc("r_foot", (0.03, 0.0, -0.02)) == "1R"
    assert loc("head", _head_point(body, (0, 0.1, 1))) == "17L"  # top of the head
    assert loc("head", _head_point(body, (0, -0.1, 1))) == "17R"
    assert loc("head", _head_point(body, (1, 0.2, 0.4))) == "17L"  # forehead
    assert loc("head", _head_point(body, (-1, 0.2, 0.5))) == "17BL"  # back of the head, upper
    assert loc("head", _head_point(body, (-1, -0.2, -0.5))) == "13BR"  # back of the head, lower
    assert loc("head", _head_point(body, (1, 0.6, -0.2))) == "13L"  # left cheek
    assert loc("head", _head_point(body, (1, 0.0, -0.6)) + (0, 0.005, 0)) == "11L"  # chin
    ear = np.asarray(seg["head"].sites["kp_REar"]) * (1, 1.1, 1)
    assert loc("head", ear) == "16R"


def test_left_and_right_mirror(bodymap):
    rng = np.random.default_rng(0)
    pairs = {"pelvis": "pelvis", "abdomen": "abdomen", "thorax": "thorax", "neck": "neck", "head": "head"}
    pairs |= {f"l_{s}": f"r_{s}" for s in ("upper_arm", "forearm", "hand", "thigh", "shank", "foot")}
    for left, right in pairs.items():
        for p in rng.uniform(-0.15, 0.15, size=(200, 3)):
            p[1] = abs(p[1]) + 1e-4  # off the midline (y = 0 belongs to the left)
            a, b = bodymap.locate(left, p), bodymap.locate(right, p * (1, -1, 1))
            assert a is not None and b is not None
            assert a.endswith("L") and b.endswith("R") and a[:-1] == b[:-1], (left, p, a, b)


# -- streams ----------------------------------------------------------------------------------------------
def test_contacts_name_the_touching_limb_and_location(bodymap, replayed):
    _r, details, path = replayed
    messages = _read(path, CONTACTS_TOPIC)
    assert len(messages) == details["output_samples"]
    assert {"contacts", "hand_view"} <= set(details["timings"])
    late = messages[ARRIVED + 5 :]
    belly = 0
    for msg in late:
        touched = set()
        for c in msg["contacts"]:
            assert len(c["bodies"]) == len(c["points"]) == len(c["taxels"]) == 2 and c["bodies"][0] != c["bodies"][1]
            assert c["force"] is not None and c["force"] >= 0
            if c["distance"] > 0:  # the near pass: surfaces apart but within reach, no force, no receptors
                assert c["force"] == 0.0 and c["distance"] <= 2 * REPORTED_DISTANCE_M  # MuJoCo may give a little more
                continue
            for name, taxels in zip(c["bodies"], c["taxels"]):
                assert (taxels is None) == (name == "floor")
            limbs = [bodymap.limb_of(b) for b in c["bodies"]]
            if "LH" in limbs:
                other = 1 - limbs.index("LH")
                touched.add(bodymap.locate(c["bodies"][other], c["points"][other]))
        belly += "5L" in touched
        assert not {loc for loc in touched if loc and loc.endswith("R")}, touched  # nothing on the right side
    assert belly >= 0.8 * len(late)
    # the feet stand on the floor, with receptors lit on the foot side
    feet = [c for msg in late for c in msg["contacts"] if "floor" in c["bodies"] and c["distance"] <= 0]
    assert feet and {b for c in feet for b in c["bodies"]} <= {"floor", "l_foot", "r_foot"}
    assert any(t for c in feet for t in c["taxels"] if t is not None)


def test_contact_points_lie_on_the_named_bodies(replayed):
    r, _details, path = replayed
    sim = r.state["sim"]
    m = sim.model
    messages = _read(path, CONTACTS_TOPIC)
    surface = {}
    for g in range(m.ngeom):  # how far from its frame origin a body's surface reaches
        if m.geom_contype[g]:
            b = m.body(int(m.geom_bodyid[g])).name
            surface[b] = max(surface.get(b, 0.0), float(np.linalg.norm(m.geom_pos[g]) + m.geom_rbound[g]))
    for msg in messages[::5]:
        for c in msg["contacts"]:
            for name, point in zip(c["bodies"], c["points"]):
                if name != "floor":
                    assert np.linalg.norm(point) <= surface[name] + 0.01, (name, point)


def test_hand_in_front_of_the_face_is_seen_and_the_resting_hand_is_not(replayed):
    _r, details, path = replayed
    views = _read(path, HAND_VIEW_TOPIC)
    assert len(views) == details["output_samples"]  # every sample, no rendering asked for
    for msg in views:
        assert set(msg["eyes"]) == {"left", "right"}
        for eye in msg["eyes"].values():
            assert set(eye) == {"LH", "RH"}
            for v in eye.values():
                assert set(v) == {"in_view", "occluded", "distance_m", "area_px"}
    start, late = views[:3], views[ARRIVED + 5 :]
    for msg in start:  # both hands at the sides
        for eye in msg["eyes"].values():
            assert not eye["RH"]["in_view"] and not eye["LH"]["in_view"]
    for msg in late:
        for eye in msg["eyes"].values():
            rh = eye["RH"]
            assert rh["in_view"] and not rh["occluded"] and rh["area_px"] > 0 and rh["distance_m"] < 0.25
            assert not eye["LH"]["in_view"]  # on the belly, under the eyes' 45° half field


def test_without_logged_contacts_a_collision_pass_gives_them_without_force(body, replayed, tmp_path):
    r, _details, _path = replayed
    rec = dataclasses.replace(r.state["recording"], contacts=[])
    bare = dataclasses.replace(r, state={**r.state, "recording": rec})
    path = tmp_path / "streams.mcap"
    with McapSink(path) as sink:
        details = body.replay(bare, ["touch"], sink)
    assert "skin_sensors" not in details
    messages = _read(path, CONTACTS_TOPIC)
    contacts = [c for msg in messages[ARRIVED + 5 :] for c in msg["contacts"]]
    touching = [c for c in contacts if c["distance"] <= 0]  # the near pass adds surfaces apart, at force 0
    assert touching and all(c["force"] is None and c["taxels"] == [None, None] for c in touching)
    assert all(c["force"] == 0.0 for c in contacts if c["distance"] > 0)
    assert Counter(b for c in contacts for b in c["bodies"])["l_hand"] > 0
