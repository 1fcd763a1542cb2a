"""Retargeting through IK and the 1 kHz dynamics, streams, and a hand-made self-touch."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from egosim.calibration import BodyCalibration, calibrate
from egosim.errors import InputError
from egosim.metrics import evaluate
from egosim.plugin import Motion
from egosim.session import Session, Subject
from egosim.testing.services import unavailable
from egosim_emfant.demo_motion import demo_session, posed_session
from egosim_emfant.embodiment import EmfantEmbodiment


class RecordingSink:
    """A StreamSink that keeps messages in memory."""

    def __init__(self) -> None:
        self.messages: dict[str, list[tuple[int, Any]]] = {}

    def _add(self, topic: str, t: int, payload: Any) -> None:
        self.messages.setdefault(topic, []).append((t, payload))

    def write_transforms(self, log_time_ns, parents, children, translations, quaternions_wxyz):
        self._add("/tf", log_time_ns, (list(children), np.array(translations)))

    def write_json(self, topic, log_time_ns, message, schema_name=None):
        self._add(topic, log_time_ns, message)

    def write_image(self, topic, log_time_ns, rgb, frame_id):
        self._add(topic, log_time_ns, np.array(rgb))

    def write_joint_states(self, topic, log_time_ns, names, positions, velocities=None, efforts=None):
        self._add(topic, log_time_ns, (list(names), np.array(positions), np.array(velocities), np.array(efforts)))


#: The root held by the (unbounded) residual wrench: tracking without support, as before #22.
RESIDUAL = {"root_assist": "residual"}


def _motion(session: Session) -> Motion:
    return Motion(session.positions, session.confidence, session.timestamps, session.fps, session.names)


@pytest.fixture(scope="module")
def demo():
    session, q_true = demo_session(BodyCalibration.for_age(6), n_frames=45, fps=30.0, seed=3)
    # the PD's tracking accuracy: the demo motion lifts the whole motion once, so its pelvis hovers ~5 cm over
    # the floor, which a body lying on a mattress cannot follow (root_assist "contact": test_support.py)
    body = EmfantEmbodiment(calibrate(session, 6.0), RESIDUAL)
    result = body.retarget(_motion(session))
    return session, body, result


def test_dynamics_follow_the_keypoints_within_5mm(demo):
    session, _body, r = demo
    acc = evaluate(session.positions, r.keypoints)
    assert acc.mae_position_mm < 5.0, acc.per_keypoint_mae_mm
    d = r.details
    assert d["stable"] and d["sim_steps"] >= 1400 and d["sim_timestep_s"] == 0.001
    assert d["tracking_rms_deg"] < 2.0
    assert d["segments"] == 17 and d["dof"] == 41 and d["muscle_tendon_units"] == 162
    assert r.joint_positions.shape == (45, 41) and r.root_poses.shape == (45, 7)


def test_trajectory_respects_rom_and_couplings(demo):
    _session, body, r = demo
    sim = r.state["sim"]
    ranges = sim.hinge_ranges()
    q = r.joint_positions
    assert (q >= ranges[:, 0] - 0.03).all() and (q <= ranges[:, 1] + 0.03).all()
    for dep, (master, coef) in sim.master_of.items():
        np.testing.assert_allclose(q[:, dep], coef * q[:, master], atol=0.02)


def test_streams_at_the_session_rate_and_at_1khz(demo):
    _session, body, r = demo
    sink = RecordingSink()
    body.replay(r, ["proprioception", "vestibular"], sink)
    joints = sink.messages["/proprioception/joints"]
    assert len(joints) == 45  # default: the session's 30 fps
    names, pos, vel, eff = joints[10][1]
    assert len(names) == 41 and np.isfinite(pos).all() and np.isfinite(vel).all() and np.isfinite(eff).all()
    muscles = sink.messages["/proprioception/muscles"][10][1]
    assert len(muscles["length_m"]) == 162 and len(muscles["velocity_m_s"]) == 162 and len(muscles["force_n"]) == 162
    imu = sink.messages["/vestibular/imu"][5][1]
    assert 5.0 < np.linalg.norm(imu["linear_acceleration"]) < 20.0  # gravity dominates a slow infant
    assert len(sink.messages["/tf"]) == 45 and len(sink.messages["/tf"][0][1][0]) == 17
    times = [t for t, _ in joints]
    assert times == sorted(times) and times[0] == 0

    session = demo[0]
    fast = EmfantEmbodiment(calibrate(session, 6.0), {"output_rate_hz": 1000, "skin_sensors": 0, **RESIDUAL})
    short = Session(session.positions[:10], session.confidence[:10], fps=30.0, subject=Subject(age_months=6))
    rf = fast.retarget(_motion(short))
    sink = RecordingSink()
    fast.replay(rf, ["proprioception"], sink)
    assert len(sink.messages["/proprioception/joints"]) == rf.details["sim_steps"]  # every physics step


def _self_touch_session(age: float = 6.0, n_frames: int = 40) -> Session:
    """The right hand reaches to the chest and stays there; the left arm is held away from the body."""
    touch = {"r_shoulder_abduction": 40, "r_elbow_flexion": 135, "r_shoulder_rotation": 60,
             "l_shoulder_abduction": 45, "l_elbow_flexion": 20}  # fmt: skip
    start = {"r_shoulder_abduction": 60, "r_elbow_flexion": 40, "l_shoulder_abduction": 45, "l_elbow_flexion": 20}
    return posed_session(BodyCalibration.for_age(age), start, touch, n_frames=n_frames, ramp_frames=15)


@pytest.mark.parametrize("self_touch_only", [False, True])
def test_hand_on_chest_appears_in_the_touch_stream(self_touch_only):
    session = _self_touch_session()
    # the body that made the motion (the data-calibrated one would differ a little: girdle elevation narrows the
    # measured shoulder width, and IK then trades that error against a slow trunk drift that lifts the chest away)
    body = EmfantEmbodiment(BodyCalibration.for_age(6.0), {"floor_height_m": 0.0, "self_touch_only": self_touch_only})
    r = body.retarget(_motion(session))
    sink = RecordingSink()
    details = body.replay(r, ["touch"], sink)
    assert 4900 <= details["skin_sensors"] <= 5100
    touch = [msg for _t, msg in sink.messages["/touch/skin"]]
    late = touch[-15:]  # the hand has arrived
    touched = [set(msg["regions"]) for msg in late]
    hand_on_chest = [msg for msg, regions in zip(late, touched) if {"r_hand", "thorax"} <= regions]
    assert len(hand_on_chest) >= 12, touched  # rigid contacts flicker now and then; most samples see it
    # the feet stand on the floor at z = 0: floor contacts show unless self-touch only is asked for
    feet = any({"r_foot", "l_foot"} & regions for regions in touched)
    assert feet != self_touch_only
    skin_body = body_ids_of_sensors(r, details)
    for msg in hand_on_chest:
        ids = np.array(msg["active_ids"])
        assert len(ids) == len(msg["active_force_n"]) and len(ids) > 3
        names = {skin_body[i] for i in ids}
        assert {"r_hand", "thorax"} <= names
        forces = np.array(msg["active_force_n"])
        assert (forces > 0).all()
        assert forces.sum() == pytest.approx(sum(msg["regions"].values()), rel=1e-3)  # force is conserved


def body_ids_of_sensors(r, details) -> list[str]:
    from egosim_emfant.skin import build_skin

    m = r.state["sim"].model
    skin = build_skin(m, 5000)
    assert skin.count == details["skin_sensors"]
    return [skin.body_names[int(b)] for b in skin.body]


def test_eyes_render_and_options_are_checked(demo):
    session, body, r = demo
    sink = RecordingSink()
    details = body.replay(r, ["vision"], sink)
    if isinstance(details.get("vision"), str):
        unavailable(details["vision"])  # no OpenGL on this machine: the plugin says so instead of failing (CI: fail)
    left, right = sink.messages["/vision/left"], sink.messages["/vision/right"]
    assert len(left) == len(right) == session.n_frames
    img = left[-1][1]
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8 and img.std() > 1.0
    with pytest.raises(InputError):
        EmfantEmbodiment(BodyCalibration.for_age(6), {"root_assist": "magic"})
    with pytest.raises(InputError):
        EmfantEmbodiment(BodyCalibration.for_age(6), {"output_rate_hz": 5000})
    for bad in ({"smoothing_hz": "smooth"}, {"smoothing_hz": -1}, {"reference_lowpass_hz": -1}, {"rhythms": "yes"}):
        with pytest.raises(InputError):
            EmfantEmbodiment(BodyCalibration.for_age(6), bad)


def test_no_usable_keypoints_is_an_input_error():
    body = EmfantEmbodiment(BodyCalibration.for_age(6), {})
    pos = np.full((4, 25, 3), np.nan)
    with pytest.raises(InputError, match="usable keypoints"):
        body.retarget(Motion(pos, np.zeros((4, 25)), np.arange(4) / 30.0, 30.0, tuple(f"k{i}" for i in range(25))))


def test_pure_physics_root_stays_stable(demo):
    session = demo[0]
    short = Session(session.positions[:20], session.confidence[:20], fps=30.0, subject=Subject(age_months=6))
    body = EmfantEmbodiment(calibrate(short, 6.0), {"root_assist": "none", "skin_sensors": 0})
    r = body.retarget(_motion(short))
    assert r.details["stable"] and r.details["root_residual_body_weights"] == 0.0
    assert r.details["tracking_rms_deg"] < 3.0  # hinges still follow; the root goes where contact puts it


def test_reference_lowpass_removes_jitter_and_keeps_unit_quaternions():
    from egosim_emfant.tracking import smooth_reference

    rng = np.random.default_rng(0)
    t = np.arange(120) / 30.0
    q = np.zeros((120, 44))
    q[:, 3] = 1.0
    q[:, 10] = 0.5 * np.sin(2 * np.pi * 0.5 * t)
    noisy = q.copy()
    noisy[:, 10] += rng.normal(0, 0.05, 120)
    noisy[:, 3:7] += rng.normal(0, 0.01, (120, 4))
    noisy[:, 3:7] /= np.linalg.norm(noisy[:, 3:7], axis=1, keepdims=True)
    smooth = smooth_reference(noisy, 30.0, 4.0)
    assert np.abs(smooth[:, 10] - q[:, 10]).mean() < 0.7 * np.abs(noisy[:, 10] - q[:, 10]).mean()
    np.testing.assert_allclose(np.linalg.norm(smooth[:, 3:7], axis=1), 1.0, atol=1e-12)
    assert smooth_reference(noisy, 30.0, None) is noisy


def test_retargeting_twice_with_one_body_gives_the_same_result():
    session, _ = demo_session(BodyCalibration.for_age(3), n_frames=8, fps=30.0, seed=5, noise_mm=2.0)
    body = EmfantEmbodiment(calibrate(session, 3.0), {"skin_sensors": 0})
    a = body.retarget(_motion(session))
    b = body.retarget(_motion(session))
    np.testing.assert_allclose(a.keypoints, b.keypoints, atol=1e-9)


def test_python_loop_and_engine_pd_agree(demo):
    """The per-step Python computed-torque loop (reference) and the engine PD track the same IK trajectory."""
    session, _body, r = demo
    short = Session(session.positions[:20], session.confidence[:20], fps=30.0, subject=Subject(age_months=6))
    cal = calibrate(short, 6.0)
    runs = {}
    for tracker in ("engine", "python"):
        body = EmfantEmbodiment(cal, {"tracker": tracker, "skin_sensors": 0, **RESIDUAL})
        runs[tracker] = body.retarget(_motion(short))
        assert runs[tracker].details["stable"] and runs[tracker].details["tracker"] == tracker
        assert evaluate(short.positions, runs[tracker].keypoints).mae_position_mm < 5.0
    gap = np.linalg.norm(runs["engine"].keypoints - runs["python"].keypoints, axis=-1)
    assert np.nanmean(gap) < 3e-3
    assert runs["engine"].details["control_rate_hz"] == 200.0
    with pytest.raises(InputError, match="root_assist"):
        EmfantEmbodiment(cal, {"tracker": "python", "root_assist": "floor"})
    with pytest.raises(InputError, match="control_rate_hz"):
        EmfantEmbodiment(cal, {"control_rate_hz": 5})


def test_floor_mode_lets_the_mattress_carry_the_back_with_bounded_help(demo):
    session = demo[0]
    short = Session(session.positions[:30], session.confidence[:30], fps=30.0, subject=Subject(age_months=6))
    limit = 0.5
    body = EmfantEmbodiment(calibrate(short, 6.0), {"root_assist": "floor", "root_limit_body_weights": limit})
    r = body.retarget(_motion(short))
    d = r.details
    assert d["stable"] and d["root_assist"] == "floor" and d["root_limit_body_weights"] == limit
    assert d["root_residual_max_body_weights"] <= limit * np.sqrt(3) + 1e-6  # bounded per axis
    assert 0.0 <= d["root_residual_saturated_fraction"] <= 1.0 and d["mattress_travel_mm"] >= 0.0
    sink = RecordingSink()
    body.replay(r, ["touch"], sink)
    back = {"pelvis", "abdomen", "thorax", "head"}
    touch = [msg for _t, msg in sink.messages["/touch/skin"]]
    on_back = [msg for msg in touch if back & set(msg["regions"])]
    assert len(on_back) >= 0.8 * len(touch)  # the supine back lies on the mattress
    weight = float(r.state["sim"].model.body_subtreemass[r.state["sim"].model.body("pelvis").id]) * 9.81
    back_force = np.mean([sum(v for k, v in msg["regions"].items() if k in back) for msg in on_back])
    assert back_force > 0.3 * weight  # and the mattress, not the hand, carries a good part of the weight
