"""The compiled EMFANT-style model: counts, couplings, muscle lengths over the ROM, stepping at every age."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from egosim.calibration import BodyCalibration
from egosim_emfant.anatomy import couplings, segment_names
from egosim_emfant.demo_motion import lowest_point
from egosim_emfant.model import build_model, random_hinge_poses
from egosim_emfant.skin import build_skin

#: Units whose origin sits on the thorax although it is on the scapula in life (the 17-segment body has no
#: scapula), so the girdle hinge exaggerates their excursion; they get the wider bounds below.
LUMPED_GIRDLE = {"levator_scapulae", "teres_minor", "teres_major", "serratus_anterior"}
BOUNDS = (0.35, 2.0)  # fraction of the reference-pose length, any single joint anywhere in its range
LUMPED_BOUNDS = (0.2, 2.6)


@pytest.fixture(scope="module")
def infant():
    return build_model(BodyCalibration.for_age(6))


def _lengths(m, d, q):
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    mujoco.mj_tendon(m, d)
    return d.ten_length.copy()


def test_counts_from_the_compiled_model(infant):
    m = infant.model
    skeleton = [m.body(i).name for i in range(1, m.nbody)]
    assert sorted(skeleton) == sorted(segment_names()) and len(skeleton) == 17
    hinges = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    assert len(hinges) == 41 and m.nv - 6 == 41  # EMFANT's 37 + a tibial rotation and an inversion per leg
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert m.ntendon == 162 and m.nu == 162
    assert all(m.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_TENDON for i in range(m.nu))
    assert {m.actuator(i).name for i in range(m.nu)} == {m.tendon(i).name for i in range(m.ntendon)}
    assert m.neq == len(couplings()) == 5
    assert {m.site(f"kp_{n}").id for n in ("Nose", "MidHip", "LBigToe")}  # BODY_25 sites exist
    cams = {m.camera(i).name: float(m.cam_fovy[i]) for i in range(m.ncam)}
    assert cams == {"r_eye": 90.0, "l_eye": 90.0}
    wraps = sum(1 for g in range(m.ngeom) if m.geom(g).name.endswith("_wrap"))
    assert wraps == 16  # per side: elbow, hip and knee front and back, ankle behind the malleoli and the Achilles
    skin = build_skin(m)
    assert 4900 <= skin.count <= 5100
    assert set(skin.per_body()) >= {"head", "r_hand", "l_foot", "thorax"}


def test_engine_pd_actuators_follow_the_muscles_and_leave_the_skin_alone(infant):
    im = build_model(BodyCalibration.for_age(6), lengthranges=infant.lengthranges, pd_actuators=True)
    m = im.model
    assert m.nu == 162 + 41 + 6 and im.n_muscles == 162
    assert all(m.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_TENDON for i in range(162))  # muscles keep ids 0..161
    assert [m.actuator(int(i)).name for i in im.pd_actuator] == [f"pd_{n}" for n in im.joint_names]
    assert all(m.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_SITE for i in im.root_actuator)
    assert m.nmocap == 2 and float(m.body_subtreemass[m.body("pelvis").id]) == pytest.approx(
        float(infant.model.body_mass.sum())
    )
    skin = build_skin(m)  # the mattress (a mocap body) is surroundings, not skin
    assert "support" not in set(skin.per_body()) and 4900 <= skin.count <= 5100


def test_muscle_lengths_stay_physiological_over_each_joint_range(infant):
    m = infant.model
    d = mujoco.MjData(m)
    ref = _lengths(m, d, m.qpos0)
    assert (ref > 0.005).all()
    lo, hi = np.full(m.ntendon, np.inf), np.zeros(m.ntendon)
    hinges = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    deps = {m.eq_obj1id[e]: (m.eq_obj2id[e], m.eq_data[e, 1]) for e in range(m.neq)}
    for j in hinges:
        if j in deps:
            continue  # moved with its master
        for value in np.linspace(*m.jnt_range[j], 13):
            q = m.qpos0.copy()
            q[m.jnt_qposadr[j]] = value
            for dep, (master, coef) in deps.items():
                q[m.jnt_qposadr[dep]] = coef * q[m.jnt_qposadr[master]]
            ratio = _lengths(m, d, q) / ref
            lo, hi = np.minimum(lo, ratio), np.maximum(hi, ratio)
    for t in range(m.ntendon):
        name = m.tendon(t).name
        low, high = LUMPED_BOUNDS if name[2:] in LUMPED_GIRDLE else BOUNDS
        assert low <= lo[t] and hi[t] <= high, f"{name}: {lo[t]:.2f}..{hi[t]:.2f} of its reference length"
    # every unit crosses at least one joint: its length changes over the ranges
    assert (hi - lo > 0.02).all()


def test_sampled_length_ranges_cover_new_poses(infant):
    m = infant.model
    d = mujoco.MjData(m)
    poses = random_hinge_poses(m, 300, seed=123)
    lengths = np.array([_lengths(m, d, q) for q in poses])
    lr = m.actuator_lengthrange
    span = lr[:, 1] - lr[:, 0]
    assert (lengths.min(0) >= lr[:, 0] - 0.05 * span).all()
    assert (lengths.max(0) <= lr[:, 1] + 0.05 * span).all()
    assert np.isfinite(lengths).all() and (lengths > 0).all()


@pytest.mark.parametrize(
    "muscle, joint, sign",
    [
        ("r_biceps_brachii_long", "r_elbow_flexion", -1),  # flexors shorten when the joint flexes
        ("r_triceps_lateral", "r_elbow_flexion", +1),
        ("l_semimembranosus", "l_hip_flexion", +1),  # hamstrings lengthen with hip flexion
        ("l_rectus_femoris", "l_knee_flexion", +1),
        ("r_tibialis_anterior", "r_ankle_dorsiflexion", -1),
        ("r_soleus", "r_ankle_dorsiflexion", +1),
        ("l_iliacus", "l_hip_flexion", -1),
        ("r_deltoid_middle", "r_shoulder_abduction", -1),
        ("r_rectus_abdominis", "lumbar_flexion", -1),
        ("l_flexor_carpi_ulnaris", "l_wrist_flexion", -1),
    ],
)
def test_moment_arm_signs_are_anatomical(infant, muscle, joint, sign):
    m = infant.model
    d = mujoco.MjData(m)
    q = m.qpos0.copy()
    base = _lengths(m, d, q)[m.tendon(muscle).id]
    q[m.jnt_qposadr[m.joint(joint).id]] = 0.4
    for e in range(m.neq):
        q[m.jnt_qposadr[m.eq_obj1id[e]]] = m.eq_data[e, 1] * q[m.jnt_qposadr[m.eq_obj2id[e]]]
    moved = _lengths(m, d, q)[m.tendon(muscle).id]
    assert np.sign(moved - base) == sign


@pytest.mark.parametrize("age", [0.0, 12.0, 24.0])
def test_compiles_and_steps_without_warnings_at_every_age(age):
    cal = BodyCalibration.for_age(age)
    kin = build_model(cal, muscles=False)
    d = mujoco.MjData(kin.model)
    mujoco.mj_kinematics(kin.model, d)
    floor = lowest_point(kin.model, d) - 0.002
    sim = build_model(cal, floor_z=floor, lengthranges=kin.lengthranges)
    m = sim.model
    d = mujoco.MjData(m)
    for _ in range(300):
        mujoco.mj_step(m, d)
    assert all(w.number == 0 for w in d.warning), [w.number for w in d.warning]
    assert np.isfinite(d.qpos).all()
    total = float(m.body_mass.sum())
    assert {0.0: 3.25, 12.0: 9.25, 24.0: 11.85}[age] == pytest.approx(total, rel=0.01)


def test_rhythms_couple_thorax_and_girdles_only_when_asked():
    """Without the rhythms (the retargeting default) the thorax and both girdles are joints of their own; the
    neck's coupling stays."""
    cal = BodyCalibration.for_age(6)
    free = build_model(cal, muscles=False, rhythms=False)
    coupled = build_model(cal, muscles=False, rhythms=True)
    assert free.model.neq == 1 and coupled.model.neq == 5
    assert len(free.independent) == len(coupled.independent) + 4 == 40
    names = [free.joint_names[i] for i in free.independent]
    assert {"thoracic_flexion", "r_girdle_elevation", "l_girdle_elevation"} <= set(names)
    from egosim_emfant.manifest import MANIFEST

    assert MANIFEST.default_options["rhythms"] is False


def test_couplings_hold_in_the_dynamics(infant):
    m = infant.model
    d = mujoco.MjData(m)
    d.qpos[infant.qpos_adr[infant.joint_names.index("r_shoulder_abduction")]] = 0.8
    for _ in range(200):
        mujoco.mj_step(m, d)
    for c in couplings():
        dep = d.qpos[m.jnt_qposadr[m.joint(c.dependent).id]]
        master = d.qpos[m.jnt_qposadr[m.joint(c.master).id]]
        assert dep == pytest.approx(c.coef * master, abs=0.02), c.dependent
