"""MIMo on its mattress (egosim_mimo.resting, egosim.support) and physical touch forces (egosim_mimo.touch)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from egosim import anthropometry as anthro
from egosim.calibration import BodyCalibration
from egosim_mimo.model import build_model
from egosim_mimo.touch import TouchSensors, skin_force

SAMPLE = Path(__file__).resolve().parents[3] / "service" / "egosim" / "samples" / "synthetic_infant.npz"


@pytest.fixture(scope="module")
def sample_report(tmp_path_factory):
    """The bundled supine 4-month-old, frames 0:150, through the whole pipeline (touch only: fast)."""
    from egosim.pipeline import run_retarget
    from egosim.session import load_session

    session = load_session(SAMPLE)
    return run_retarget(session, "mimo", tmp_path_factory.mktemp("rest"), modalities=["touch"], frames=(0, 150))


def test_the_supine_sample_rests_on_its_mattress(sample_report):
    """Issue #22: in still frames the mattress carries the body's weight (±15 %) and the back lies on it (the
    trunk within 3 mm of the top, or sunk into it); before, only the head touched and the floor carried 0.3 N."""
    plausibility = sample_report["plausibility"]
    rest = sample_report["embodiment_details"]["rest"]
    assert 0.85 <= plausibility["support_fraction"] <= 1.15, plausibility
    assert rest["trunk_clearance_mm"] <= 3.0, rest
    assert rest["placement"] == "rest" and rest["rest_frames"] > 0
    assert rest["corrected_frames"] == 150
    # what the rest costs: the keypoints move with the root by the sinking depth's changes, centimetres at most
    assert rest["max_keypoint_shift_mm"] < 40.0
    # the accuracy numbers stay those of the IK result
    assert sample_report["mae_position_mm"] < 5.0


def test_the_skin_patches_cover_the_body_once():
    """The support sees the outer skin: about an infant's body surface (Mosteller), the trunk capsules' overlaps
    counted once."""
    from egosim_mimo.resting import SkinPatches

    m = build_model(BodyCalibration.for_age(4)).compile()
    patches = SkinPatches(m)
    mosteller = np.sqrt(anthro.who_length_cm(4) * anthro.who_weight_kg(4) / 3600.0)
    assert 0.7 * mosteller < patches.areas.sum() < 1.1 * mosteller
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    points, normals, _ = patches.world(d)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    assert len(points) == len(patches.areas)


def test_self_touch_forces_are_light(sample_report):
    """Light self-touch presses with a fraction of the body's weight (before: 2.6 body weights)."""
    assert sample_report["plausibility"]["max_self_touch_force_bw"] < 0.25


def test_a_light_touch_presses_with_about_the_weight_of_the_hand_and_forearm():
    """A 4.8 mm overlap of a 4-month-old's mitten tip on its thigh (issue #22: 140.6 N with 10 N/mm) presses with
    the order of the touching segment's weight, not several body weights."""
    m = build_model(BodyCalibration.for_age(4)).compile()
    force = skin_force(m, m.geom("right_tip").id, m.geom("left_thigh").id, 0.0048)
    g = -m.opt.gravity[2]
    arm = (m.body_subtreemass[m.body("right_lower_arm").id]) * g  # forearm, hand and fingers
    assert 0.1 * arm < force < 3.0 * arm, (force, arm)
    assert force < 0.05 * m.body_subtreemass[m.body("hip").id] * g
    assert skin_force(m, m.geom("right_tip").id, m.geom("left_thigh").id, 0.0) == 0.0
    deeper = skin_force(m, m.geom("right_tip").id, m.geom("left_thigh").id, 0.0096)
    assert deeper == pytest.approx(force * 2**1.5)  # Hertz: δ^3/2


def test_a_contact_spreads_on_the_touched_skin():
    """Each body's share of a contact is spread around the point on its own surface (before: on the other's)."""
    xml = """<mujoco><worldbody>
      <body name="a" pos="0 0 1"><freejoint/><geom type="sphere" size="0.02"/></body>
      <body name="b" pos="0.035 0 1"><freejoint/><geom type="sphere" size="0.03"/></body>
    </worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.ncon == 1 and d.contact[0].dist == pytest.approx(-0.015)
    touch = TouchSensors(m, {"a": 0.004, "b": 0.004})
    spread_at: dict[str, np.ndarray] = {}
    original = TouchSensors._spread

    def record(bs, point, force, out):
        spread_at[bs.name] = point.copy()
        original(bs, point, force, out)

    touch._spread = record
    forces, applied = touch.process(d)
    assert np.linalg.norm(spread_at["a"]) == pytest.approx(0.02, abs=1e-6)  # a's own surface, towards b
    assert np.linalg.norm(spread_at["b"]) == pytest.approx(0.03, abs=1e-6)
    assert spread_at["a"][0] > 0 > spread_at["b"][0]
    assert len(applied) == 2 and np.abs(forces).sum() > 0


@pytest.mark.parametrize("age", [0.0, 4.0, 12.0, 24.0])
def test_masses_follow_the_who_median_and_infant_segment_fractions(age):
    """Issue #22: MIMo weighed 73–88 % of the WHO median; now the total is the WHO median for age (±10 %) and
    the head, trunk and legs carry their infant fractions."""
    m = build_model(BodyCalibration.for_age(age)).compile()
    total = float(m.body_subtreemass[m.body("hip").id])
    assert total == pytest.approx(anthro.who_weight_kg(age), rel=0.10)
    fractions = anthro.segment_fractions(age)
    head = m.body_subtreemass[m.body("head").id] / total
    legs = 2 * m.body_subtreemass[m.body("left_upper_leg").id] / total
    trunk = sum(m.body_mass[m.body(b).id] for b in ("hip", "lower_body", "upper_body", "chest")) / total
    assert head == pytest.approx(fractions["head"], abs=1e-6)
    assert legs == pytest.approx(2 * (fractions["thigh"] + fractions["shank"] + fractions["foot"]), abs=1e-6)
    assert trunk == pytest.approx(fractions["trunk"], abs=1e-6)
    assert 0.35 < trunk < 0.55 and 0.15 < head < 0.25


def test_a_measured_weight_replaces_the_who_median():
    m = build_model(BodyCalibration.for_age(6), body_mass_kg=9.0).compile()
    assert m.body_subtreemass[m.body("hip").id] == pytest.approx(9.0, rel=1e-6)


def test_who_tables():
    assert anthro.who_weight_kg(0, "male") == pytest.approx(3.3464)
    assert anthro.who_weight_kg(24, "female") == pytest.approx(11.4775)
    assert anthro.who_weight_kg(6) == pytest.approx((7.9340 + 7.2970) / 2)
    assert anthro.who_length_cm(18) == pytest.approx((82.2587 + 80.7079) / 2)
    assert anthro.who_weight_kg(4.5) == pytest.approx((anthro.who_weight_kg(4) + anthro.who_weight_kg(5)) / 2)
    fractions = anthro.segment_fractions(4.0)
    both = {"head", "trunk"}
    assert sum(v * (1 if k in both else 2) for k, v in fractions.items()) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="age"):
        anthro.who_weight_kg(30)
    with pytest.raises(ValueError, match="sex"):
        anthro.who_weight_kg(3, "boy")


@pytest.mark.parametrize("options", [{"floor_height_m": 0.01}, {"rest": "off"}, {"floor": False}])
def test_rest_options(options, tmp_path):
    """A given mattress height is kept (the rest still lifts each frame onto it); `rest: "off"` and no floor leave
    the root where the IK put it."""
    from egosim.plugin import Motion
    from egosim.streams import McapSink
    from egosim.testing.motions import supine_motion
    from egosim_mimo.runtime import MimoEmbodiment

    cal = BodyCalibration.for_age(6)
    session = supine_motion(cal, n_frames=20, fps=30.0, seed=1)
    emb = MimoEmbodiment(cal, options)
    retargeted = emb.retarget(Motion(session.positions, session.confidence, session.timestamps, session.fps,
                                     session.names))  # fmt: skip
    with McapSink(tmp_path / "streams.mcap") as sink:
        details = emb.replay(retargeted, ["touch"], sink)
    if "floor_height_m" in options:
        assert details["rest"]["placement"] == "given" and details["floor_height_m"] == 0.01
        assert details["rest"]["corrected_frames"] > 0
    else:
        assert "rest" not in details
        assert (details["floor_height_m"] is None) == (options.get("floor") is False)
