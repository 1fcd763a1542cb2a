"""Replay: every modality's topics in a real MCAP, eyes that fixate, sensible proprioception and vestibular."""

from __future__ import annotations

import numpy as np
import pytest
from egosim.calibration import BodyCalibration
from egosim.plugin import Motion
from egosim.streams import McapSink, iter_messages
from egosim.testing.motions import supine_motion
from egosim.testing.services import unavailable
from egosim_mimo.replay import limit_proximity
from egosim_mimo.runtime import MimoEmbodiment


def _render_available() -> str | None:
    from egosim_mimo.replay import rendering_problem

    problem = rendering_problem()
    if problem is None:
        try:
            import mujoco
            from egosim_mimo.model import build_model

            mujoco.Renderer(build_model(BodyCalibration.for_age(6)).compile(), 16, 16).close()
        except Exception as exc:  # any GL failure means "no offscreen rendering here"
            problem = str(exc)
    if problem:
        return f"offscreen OpenGL unavailable ({problem}); install libegl1 + libgl1-mesa-dri and set MUJOCO_GL=egl"
    return None


@pytest.fixture(scope="module")
def replayed(tmp_path_factory):
    cal = BodyCalibration.for_age(6)
    session = supine_motion(cal, n_frames=30, fps=30.0, seed=1)
    modalities = ["proprioception", "touch", "vestibular"]
    reason = _render_available()
    if reason is None:
        modalities.append("vision")
    emb = MimoEmbodiment(cal, {"fixate": "right_hand", "vision_width": 32, "vision_height": 24})
    retargeted = emb.retarget(
        Motion(session.positions, session.confidence, session.timestamps, session.fps, session.names)
    )
    path = tmp_path_factory.mktemp("replay") / "streams.mcap"
    with McapSink(path) as sink:
        details = emb.replay(retargeted, modalities, sink)
    messages: dict[str, list] = {}
    for topic, _t, message in iter_messages(path):  # JSON and protobuf (/tf, /vision/…) channels alike
        messages.setdefault(topic, []).append(message)
    return emb, retargeted, details, messages, reason


def test_topics_and_transforms(replayed):
    _, retargeted, _, messages, _ = replayed
    n = len(retargeted.joint_positions)
    for topic in ("/tf", "/proprioception/joints", "/proprioception/actuation", "/proprioception/limits",
                  "/vestibular/imu", "/touch/totals", "/touch/active"):  # fmt: skip
        assert len(messages[topic]) == n, topic
    first, last = messages["/tf"][0]["transforms"], messages["/tf"][-1]["transforms"]
    assert {t["parent_frame_id"] for t in first} == {"world"}
    assert {"hip", "head", "right_hand", "left_foot"} <= {t["child_frame_id"] for t in first}
    moved = [
        np.linalg.norm([a["translation"][k] - b["translation"][k] for k in "xyz"])
        for a, b in zip(first, last, strict=True)
    ]
    assert max(moved) > 0.01  # the body moves, so Foxglove's 3D panel shows it moving


def test_plausibility_and_timings_come_with_the_replay(replayed):
    """CONTRACT §13's quantities MIMo's kinematic replay has, and the parts of its time (`egosim.timings`)."""
    _, _, details, _, _ = replayed
    physical = details["plausibility"]
    assert physical["helper_force_bw"] == 0.0  # kinematic: nothing holds the body up
    assert physical["max_self_touch_force_bw"] >= 0.0
    assert physical["support_fraction"] is None or 0.0 <= physical["support_fraction"]
    assert {"kinematics", "inverse_dynamics", "touch", "write"} <= set(details["timings"])


def test_proprioception_and_vestibular_values(replayed):
    emb, retargeted, _, messages, _ = replayed
    joints = messages["/proprioception/joints"][5]
    assert len(joints["name"]) == 53 and len(joints["effort"]) == 53  # the extended joint set
    not_eyes = ["eye" not in n for n in joints["name"]]  # the eyes fixate the right hand during replay
    np.testing.assert_allclose(
        np.array(joints["position"])[not_eyes], retargeted.joint_positions[5][not_eyes], atol=1e-6
    )
    imu = messages["/vestibular/imu"][10]
    # lying still-ish: the accelerometer reads about 1 g
    assert 7.0 < np.linalg.norm(imu["linear_acceleration"]) < 13.0
    actuation = messages["/proprioception/actuation"][5]
    assert len(actuation["ctrl"]) == emb.model.nu


def test_limit_proximity_ramp():
    lower, upper = np.array([-1.0]), np.array([1.0])
    assert limit_proximity(np.array([0.0]), lower, upper)[0] == 0.0
    assert limit_proximity(np.array([1.0]), lower, upper)[0] == pytest.approx(1.0)
    assert limit_proximity(np.array([1.0 - 0.0175]), lower, upper)[0] == pytest.approx(0.5)
    assert limit_proximity(np.array([1.01]), lower, upper)[0] > 1.0


def test_touch_stream_is_compact_and_consistent(replayed):
    _, _, details, messages, _ = replayed
    assert details["touch"]["sensors"] > 1000
    for totals, active in zip(messages["/touch/totals"], messages["/touch/active"], strict=True):
        assert len(active["forces"]) == 3 * len(active["ids"])
        total = sum(totals["bodies"].values())
        # the supine body rests on its mattress in every frame: there is always a contact that presses
        assert active["contacts"] > 0 and active["ids"] and total > 0, (active["contacts"], total)
    assert details["rest"]["corrected_frames"] == len(messages["/touch/totals"])


def test_vision_images_and_fixation(replayed):
    emb, _, details, messages, reason = replayed
    if reason:
        unavailable(reason)  # the setup command installs EGL: in CI this must run
    import io

    from PIL import Image

    left = messages["/vision/left"]
    assert len(left) == len(messages["/tf"]) and left[0]["format"] == "png"  # foxglove.CompressedImage
    img = np.asarray(Image.open(io.BytesIO(left[3]["data"])))
    assert img.shape == (24, 32, 3)
    assert img.std() > 1.0  # not a blank frame
    assert details["vision"]["fixate"] == "right_hand"


def test_eyes_turn_towards_the_fixation_target():
    import mujoco
    from egosim_mimo.model import build_model
    from egosim_mimo.replay import Replayer

    cal = BodyCalibration.for_age(6)
    body = build_model(cal)
    options = dict(MimoEmbodiment.manifest.default_options, floor=False)
    replayer = Replayer(body, lambda **kw: build_model(cal, **kw), options, np.zeros((1, 56)))
    m, d = replayer.m, replayer.d
    d.qpos[m.joint("robot:right_shoulder_ad_ab").qposadr[0]] = np.radians(80)  # arm raised sideways ...
    d.qpos[m.joint("robot:right_shoulder_horizontal").qposadr[0]] = np.radians(70)  # ... and brought forward
    d.qpos[m.joint("robot:right_elbow").qposadr[0]] = np.radians(-40)
    mujoco.mj_kinematics(m, d)
    for name, value in replayer._eye_angles(d, ("right_fingers",)).items():
        d.qpos[m.joint(name).qposadr[0]] = value
    mujoco.mj_kinematics(m, d)
    target = d.xpos[m.body("right_fingers").id]
    for eye in ("right_eye", "left_eye"):
        gaze = d.xmat[m.body(eye).id].reshape(3, 3)[:, 0]
        to_target = target - d.xpos[m.body(eye).id]
        angle = np.degrees(np.arccos(np.clip(gaze @ to_target / np.linalg.norm(to_target), -1.0, 1.0)))
        assert angle < 1.0, eye


@pytest.mark.parametrize(
    "options",
    [{"fixate": "nose"}, {"vision_width": 0}, {"smoothing_hz": "fast"}, {"floor": "yes"}, {"rest": "sideways"},
     {"rest_max_tilt_deg": 90}, {"mattress_stiffness_pa_per_m": 0}, {"body_mass_kg": -1}],
)
def test_bad_option_values_are_input_errors(options):
    from egosim.errors import InputError

    with pytest.raises(InputError, match=next(iter(options))):
        MimoEmbodiment(BodyCalibration.for_age(6), options)
