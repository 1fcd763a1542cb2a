"""The MJCF generator: compiles cleanly over ages and sizes, MIMo's joint set, sites exactly on calibration."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from egosim.calibration import BodyCalibration
from egosim.keypoints import BODY_25
from egosim_mimo import joints as J
from egosim_mimo.model import build_model

CALIBRATIONS = {
    "newborn": BodyCalibration.for_age(0),
    "3m": BodyCalibration.for_age(3),
    "12m": BodyCalibration.for_age(12),
    "24m": BodyCalibration.for_age(24),
    "adult-sized": BodyCalibration.for_age(24).scaled(2.4),
    "odd": BodyCalibration.from_dict(
        {**BodyCalibration.for_age(9).to_dict(), "trunk_length": 0.3, "forearm": 0.06, "neck_to_nose": 0.05}
    ),
}

#: calibration field -> the keypoint pair it measures (MEASURED_BY of egosim.calibration)
DISTANCES = {
    "hip_width": ("RHip", "LHip"),
    "shoulder_width": ("RShoulder", "LShoulder"),
    "trunk_length": ("MidHip", "Neck"),
    "neck_to_nose": ("Neck", "Nose"),
    "upper_arm": ("RShoulder", "RElbow"),
    "forearm": ("LElbow", "LWrist"),
    "thigh": ("RHip", "RKnee"),
    "shank": ("LKnee", "LAnkle"),
    "foot_length": ("RHeel", "RBigToe"),
    "heel_height": ("LAnkle", "LHeel"),
    "eye_distance": ("REye", "LEye"),
    "ear_distance": ("REar", "LEar"),
}


@pytest.mark.parametrize("name", list(CALIBRATIONS))
def test_compiles_and_steps_without_warnings(name):
    model = build_model(CALIBRATIONS[name], floor_height=0.0).compile()
    data = mujoco.MjData(model)
    data.qpos[2] = 1.2 * CALIBRATIONS[name].thigh + CALIBRATIONS[name].shank  # standing, then falling over
    for _ in range(300):
        mujoco.mj_step(model, data)
    warnings = {
        mujoco.mjtWarning(i).name: data.warning[i].number for i in range(len(data.warning)) if data.warning[i].number
    }
    assert warnings == {}
    assert np.isfinite(data.qpos).all()
    assert data.ncon > 0  # it reached the floor


@pytest.mark.parametrize("name", list(CALIBRATIONS))
def test_default_pose_reproduces_calibrated_lengths_exactly(name):
    cal = CALIBRATIONS[name]
    model = build_model(cal).compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    p = {n: data.site(f"kp:{n}").xpos for n in BODY_25}
    for field, (a, b) in DISTANCES.items():
        assert np.linalg.norm(p[a] - p[b]) == pytest.approx(getattr(cal, field), abs=1e-9), field
    np.testing.assert_allclose(p["Neck"], (p["RShoulder"] + p["LShoulder"]) / 2, atol=1e-12)
    np.testing.assert_allclose(p["MidHip"], (p["RHip"] + p["LHip"]) / 2, atol=1e-12)


def test_mimo_joint_set(mimo_body6):
    body, model = mimo_body6
    assert len(body.joint_names) == 49  # newest mitten MIMo: 49 hinges ...
    assert len(body.joint_names) - len(body.slaved) == 46  # ... 46 independent DoF
    assert model.nq == 7 + 49 and model.nv == 6 + 49
    assert model.nu == 46
    assert model.joint("root").type == mujoco.mjtJoint.mjJNT_FREE
    # ranges and mirrored axes come from the table
    elbow = next(s for s in J.ARM if s.name == "elbow")
    np.testing.assert_allclose(np.degrees(model.joint("robot:right_elbow").range), elbow.range_deg)
    np.testing.assert_allclose(model.joint("robot:right_hip2").axis, [1, 0, 0])
    np.testing.assert_allclose(model.joint("robot:left_hip2").axis, [-1, 0, 0])
    np.testing.assert_allclose(model.joint("robot:left_knee").axis, [0, -1, 0])


def test_extended_joint_set_adds_a_shoulder_girdle_and_frees_the_upper_trunk(body6, cal6):
    """MIMo's joints plus sternoclavicular elevation and protraction per side (pivoting at the clavicle's
    medial end) and the upper-trunk hinges on their own motors: 53 independent DoF, same rest pose."""
    body, model = body6
    assert len(body.joint_names) == 53 and body.slaved == {}
    assert model.nq == 7 + 53 and model.nu == 53
    mimo = build_model(cal6, joint_set="mimo").compile()
    rest, rest_mimo = mujoco.MjData(model), mujoco.MjData(mimo)
    mujoco.mj_kinematics(model, rest)
    mujoco.mj_kinematics(mimo, rest_mimo)
    for n in BODY_25:
        np.testing.assert_allclose(rest.site(f"kp:{n}").xpos, rest_mimo.site(f"kp:{n}").xpos, atol=1e-12)
    for side, sy in (("right", -1), ("left", 1)):
        shoulder = rest.site(f"kp:{side[0].upper()}Shoulder").xpos.copy()
        for joint, moved in (("elevation", 2), ("protraction", 0)):  # raises / brings forward the shoulder
            d = mujoco.MjData(model)
            d.qpos[model.joint(f"robot:{side}_shoulder_{joint}").qposadr[0]] = np.radians(20)
            mujoco.mj_kinematics(model, d)
            step = d.site(f"kp:{side[0].upper()}Shoulder").xpos - shoulder
            span = 0.8 * cal6.shoulder_width / 2  # CLAVICLE_SPAN
            assert step[moved] == pytest.approx(span * np.sin(np.radians(20)), rel=1e-6)
            assert sy * step[1] < 0  # the shoulder swings about a pivot nearer the midline
    with pytest.raises(ValueError, match="joint set"):
        build_model(cal6, joint_set="human")


def test_infant_mass_and_densities(cal6):
    model = build_model(cal6).compile()
    mass = model.body_subtreemass[model.body("hip").id]
    assert 5.0 < mass < 9.5  # a 6-month-old weighs about 7.5 kg (WHO median); ours is lean
    big = build_model(CALIBRATIONS["adult-sized"]).compile()
    assert big.body_subtreemass[1] > 20 * mass / 2  # volume grows with the cube of size


def test_motor_strength_scales_with_size():
    small = build_model(CALIBRATIONS["newborn"]).compile()
    large = build_model(CALIBRATIONS["24m"]).compile()
    knee = "act:right_knee"
    assert small.actuator(knee).gear[0] < large.actuator(knee).gear[0]


def test_neck_site_can_sit_above_the_shoulder_line():
    cal = CALIBRATIONS["12m"]
    model = build_model(cal, neck_above_shoulders=0.03).compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    p = {n: data.site(f"kp:{n}").xpos for n in BODY_25}
    mid = (p["RShoulder"] + p["LShoulder"]) / 2
    np.testing.assert_allclose(p["Neck"] - mid, [0, 0, 0.03], atol=1e-9)
    for field in ("trunk_length", "neck_to_nose", "shoulder_width", "upper_arm"):
        a, b = DISTANCES[field]
        assert np.linalg.norm(p[a] - p[b]) == pytest.approx(getattr(cal, field), abs=1e-9), field


def test_runtime_measures_the_trackers_neck():
    from egosim_mimo.runtime import neck_above_shoulders

    cal = CALIBRATIONS["12m"]
    model = build_model(cal, neck_above_shoulders=0.025).compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    frame = np.array([data.site(f"kp:{n}").xpos for n in BODY_25])
    positions = np.tile(frame, (10, 1, 1))
    assert neck_above_shoulders(positions, np.ones((10, 25), bool), cal.trunk_length) == pytest.approx(0.025)
    flat = build_model(cal).compile()
    data = mujoco.MjData(flat)
    mujoco.mj_kinematics(flat, data)
    frame = np.array([data.site(f"kp:{n}").xpos for n in BODY_25])
    assert neck_above_shoulders(np.tile(frame, (10, 1, 1)), np.ones((10, 25), bool), cal.trunk_length) == 0.0


def test_a_measured_face_is_the_models_face_and_comes_back_from_its_keypoints():
    """The face template measured from a person's keypoints (egosim.face) puts MIMo's nose and eyes where that
    person's are, relative to the ears, in every pose, and the rest pose still meets |Nose − Neck|; calibrating
    keypoints of that model recovers the template."""
    from egosim.calibration import calibrate
    from egosim.face import FACE_FIELDS, face_coordinates
    from egosim.session import Session
    from egosim_mimo.ik import KeypointIK

    typical = BodyCalibration.for_age(12)
    face = {"nose_forward": 0.064, "eye_forward": 0.052, "eye_up": 0.03}  # a flatter face than MIMo's
    cal = BodyCalibration.from_dict({**typical.to_dict(), "face": face})
    body = build_model(cal)
    ik = KeypointIK(body.compile(), body)
    rest = ik.sites()
    names = list(BODY_25)
    assert np.linalg.norm(rest[names.index("Nose")] - rest[names.index("Neck")]) == pytest.approx(cal.neck_to_nose)
    rng = np.random.default_rng(4)
    frames = []
    for _ in range(12):
        mid, half = (ik.lower + ik.upper) / 2, (ik.upper - ik.lower) / 2
        ik.q = mid + 0.3 * half * rng.uniform(-1, 1, len(mid))
        ik.root_quat = rng.normal(size=4) / np.linalg.norm(rng.normal(size=4))
        frames.append(ik.sites().copy())
    points = np.array(frames)
    at = {n: points[:, names.index(n)] for n in ("Nose", "REye", "LEye", "REar", "LEar")}
    measured = face_coordinates(at["Nose"], at["REye"], at["LEye"], at["REar"], at["LEar"])
    for name, values in zip(FACE_FIELDS, measured):
        np.testing.assert_allclose(values, face[name], atol=1e-9, err_msg=name)

    session = Session(positions=points, confidence=np.ones(points.shape[:2]), fps=30.0)
    recovered = calibrate(session, 12)
    assert recovered.sources["face"] == "data"
    for name in FACE_FIELDS:
        assert recovered.face[name] == pytest.approx(face[name], abs=1e-6), name


def test_a_measured_foot_is_the_models_foot():
    """Measured distances between foot landmarks (another tracker's heel and toe points) are met exactly by
    MIMo's rest pose, on both feet, with the sole under the lowest landmark."""
    import itertools

    shape = {
        "Ankle": (0, 0, 0),
        "Heel": (-0.012, 0, -0.03),
        "BigToe": (0.06, 0.015, -0.022),
        "SmallToe": (0.05, -0.02, -0.03),
    }
    foot = {f"{a}-{b}": math.dist(shape[a], shape[b]) for a, b in itertools.combinations(shape, 2)}
    typical = BodyCalibration.for_age(12).to_dict()
    cal = BodyCalibration.from_dict(
        {**typical, "foot": foot, "heel_height": foot["Ankle-Heel"], "foot_length": foot["Heel-BigToe"]}
    )
    model = build_model(cal, floor_height=0.0).compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for side in "RL":
        for pair, d in {**foot, "Ankle-Heel": cal.heel_height, "Heel-BigToe": cal.foot_length}.items():
            a, b = pair.split("-")
            got = np.linalg.norm(data.site(f"kp:{side}{a}").xpos - data.site(f"kp:{side}{b}").xpos)
            assert got == pytest.approx(d, abs=1e-6), (side, pair)
        sole = data.geom(f"{'right' if side == 'R' else 'left'}_sole")
        bottom = sole.xpos[2] - model.geom(sole.id).size[2]
        lowest = min(data.site(f"kp:{side}{n}").xpos[2] for n in ("Heel", "BigToe", "SmallToe"))
        assert bottom == pytest.approx(lowest, abs=1e-9)
    medial = data.site("kp:RBigToe").xpos[1] - data.site("kp:RSmallToe").xpos[1]
    assert medial > 0 and data.site("kp:LBigToe").xpos[1] - data.site("kp:LSmallToe").xpos[1] == pytest.approx(-medial)
