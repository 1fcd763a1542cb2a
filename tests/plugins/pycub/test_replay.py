"""Whole replay into a real MCAP: topics, compact touch messages, tracking, anaglyph, IMU at rest."""

from __future__ import annotations

import numpy as np
import pytest
from egosim.plugin import Retargeted
from egosim.testing.services import unavailable


@pytest.fixture(scope="module")
def replayed(tmp_path_factory, files, kin):
    from egosim.calibration import BodyCalibration
    from egosim.streams import McapSink, iter_messages
    from egosim_pycub.kinematics import BODY_JOINTS
    from egosim_pycub.runtime import PyCubEmbodiment

    # Sitting-like motion: the left thigh rises and the forearm comes down onto it (self-touch), 10 frames at 30 fps.
    n = 10
    q = np.tile(kin.rest, (n, 1))
    s = np.linspace(0, 1, n)
    q[:, BODY_JOINTS.index("l_hip_pitch")] = np.deg2rad(80 * s)
    q[:, BODY_JOINTS.index("l_elbow")] = np.deg2rad(15 + 25 * s)
    q[:, BODY_JOINTS.index("l_shoulder_roll")] = np.deg2rad(40 - 30 * s)
    q[:, BODY_JOINTS.index("r_shoulder_roll")] = np.deg2rad(40)
    roots = np.tile([0.0, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0], (n, 1))
    rot = np.tile(np.eye(3), (n, 1, 1))
    keypoints = kin.trajectory_keypoints(q, rot, roots[:, :3])
    retargeted = Retargeted(keypoints, list(BODY_JOINTS), q, roots, np.zeros(n, int),
                            state={"timestamps": np.arange(n) / 30.0, "fps": 30.0})  # fmt: skip
    body = PyCubEmbodiment(
        BodyCalibration.for_age(9.0), {"vision_width": 16, "vision_height": 16, "floor": False, "anaglyph_frame": 3}
    )
    out = tmp_path_factory.mktemp("pycub-replay") / "streams.mcap"
    try:
        with McapSink(out) as sink:
            details = body.replay(retargeted, ["proprioception", "touch", "vision", "vestibular"], sink)
    finally:
        body.close()
    messages: dict[str, list] = {}
    for topic, _t, message in iter_messages(out):  # JSON and protobuf (/tf, /vision/…) channels alike
        messages.setdefault(topic, []).append(message)
    return details, messages, q


def test_topics_and_counts(replayed):
    details, messages, q = replayed
    for topic in ("/tf", "/proprioception/joints", "/touch/taxels", "/vision/left", "/vision/right", "/vestibular/imu"):
        assert len(messages[topic]) == len(q), topic
    assert len(messages["/vision/anaglyph"]) == 1
    assert details["taxels"] == 4326 and details["physics_substeps"] == 8
    assert details["solver_iterations"] == 50 and details["vision_mesh_mm"] == 5.0
    if details.get("vision_renderer_warning"):  # no GL for MuJoCo here: TinyRenderer drew the eyes
        unavailable(f"MuJoCo cannot render here: {details['vision_renderer_warning']}")
    assert details["vision_renderer"] == "mujoco"


def test_tracking_and_proprioception(replayed):
    details, messages, q = replayed
    assert details["tracking_error_deg_mean"] < 1.0
    last = messages["/proprioception/joints"][-1]
    assert len(last["name"]) == 32 and len(last["effort"]) == 32
    np.testing.assert_allclose(last["position"], q[-1], atol=np.deg2rad(2))


def test_self_touch_shows_up_compactly(replayed):
    details, messages, _ = replayed
    first, last = messages["/touch/taxels"][0], messages["/touch/taxels"][-1]
    assert first["n_active"] == 0  # limbs apart at the start
    assert last["totals"]["l_upper_leg"] > 0 and ("l_forearm" in last["active"] or "l_hand" in last["active"])
    ids = last["active"]["l_upper_leg"]["ids"]
    assert len(ids) == len(last["active"]["l_upper_leg"]["values"]) < 680  # sparse, not all 680 thigh taxels
    assert details["touch_frames"] >= 1


def test_imu_reads_gravity_when_the_head_is_still(replayed):
    _, messages, _ = replayed
    acc = np.array(messages["/vestibular/imu"][0]["linear_acceleration"])
    assert np.linalg.norm(acc) == pytest.approx(9.81, abs=0.3)
