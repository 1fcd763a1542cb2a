"""Self-contact: the synthetic motion does not pass through itself, the resolver pushes overlaps apart, and the
optional physically consistent retargeting mode leaves no deep overlap."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from egosim.keypoints import BODY_25
from egosim.plugin import Motion
from egosim_mimo.contacts import TRUNK_JOINTS, ContactResolver
from egosim_mimo.ik import KeypointIK
from egosim_mimo.model import build_model
from egosim_mimo.synthetic import FLOOR_SLACK_M, TRIM_OVERLAP_M, clean_motion
from egosim_mimo.touch import TouchSensors

FRAMES = 600


@pytest.fixture(scope="module")
def generated():
    keypoints, traj, cal = clean_motion(seed=0, n_frames=FRAMES)
    body = build_model(cal, floor_height=0.0, joint_set="mimo")  # the generator's joint set
    return keypoints, traj, cal, body, body.compile()


def _overlaps(m: mujoco.MjModel, d: mujoco.MjData) -> tuple[float, float, set[tuple[str, str]]]:
    """(deepest self overlap, deepest limb-floor overlap, touching body pairs) at the posed data."""
    resting = {"hip", "lower_body", "upper_body", "chest"}
    deepest = floor = 0.0
    pairs = set()
    for c in d.contact[: d.ncon]:
        b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
        if b1 == 0 or b2 == 0:
            if m.body(max(b1, b2)).name not in resting:
                floor = max(floor, -c.dist)
        elif c.dist < 0:
            deepest = max(deepest, -c.dist)
            pairs.add((m.body(b1).name, m.body(b2).name))
    return deepest, floor, pairs


def test_generated_motion_does_not_pass_through_itself_but_touches(generated):
    _, traj, _, body, m = generated
    d = mujoco.MjData(m)
    touch = TouchSensors(m, body.touch_spacing)
    deepest = floor = peak_sensor = peak_contact = 0.0
    touching_frames, pairs = 0, set()
    for t in range(FRAMES):
        d.qpos[:7], d.qpos[7:] = traj["roots"][t], traj["hinges"][t]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        depth, low, touched = _overlaps(m, d)
        deepest, floor = max(deepest, depth), max(floor, low)
        forces, applied = touch.process(d, self_touch_only=True)
        if applied:
            touching_frames += 1
            pairs |= touched
            peak_sensor = max(peak_sensor, float(np.linalg.norm(forces, axis=1).max()))
            peak_contact = max(peak_contact, max(float(np.linalg.norm(f)) for _, f in applied))
    # before the repair this motion had overlaps of up to 50 mm (and sensor peaks of 555 N)
    assert deepest < 1e-3, f"self overlap {deepest * 1000:.2f} mm"
    assert deepest <= TRIM_OVERLAP_M + 3e-4
    assert floor < FLOOR_SLACK_M + 5e-4, f"limb {floor * 1000:.2f} mm into the floor"
    # genuine light self-touch: hands or forearms resting on the body in a few percent of the frames
    assert touching_frames > 0.01 * FRAMES, pairs
    assert any("hand" in a or "hand" in b or "fingers" in a or "fingers" in b for a, b in pairs), pairs
    # physiological forces through the 10 N/mm skin: a few newtons (≤ 0.5 mm overlap), not hundreds
    assert peak_sensor < 10.0 and peak_contact < 10.0, (peak_sensor, peak_contact)


def test_resolver_pushes_a_hand_out_of_the_thigh_and_keeps_the_trunk(generated):
    _, traj, _, body, m = generated
    ik = KeypointIK(m, body)
    names = [n.removeprefix("robot:") for n in ik.ind_names]
    ik.set_state(traj["roots"][0, :3], traj["roots"][0, 3:], traj["hinges"][0])
    # drive the right arm down and in until the hand sinks into the body
    resolver = ContactResolver(ik, allowed_overlap=3e-4)
    for value in np.linspace(0, 1, 40):
        ik.q[names.index("right_shoulder_horizontal")] = np.radians(-20 + 90 * value)
        ik.q[names.index("right_elbow")] = np.radians(-100 * value)
        if max((o.depth for o in resolver.overlaps()), default=0.0) > 5e-3:
            break
    before = max(o.depth for o in resolver.overlaps())
    assert before > 5e-3
    trunk = [names.index(j) for j in TRUNK_JOINTS]
    trunk_before = ik.q[trunk].copy()
    _, excess = resolver.resolve()
    after = max((o.depth for o in resolver.overlaps()), default=0.0)
    assert excess <= 1e-5 and after <= 3e-4 + 2e-5, (before, after)
    np.testing.assert_array_equal(ik.q[trunk], trunk_before)


def test_resolve_contacts_option_leaves_no_deep_overlap(generated):
    from egosim_mimo.runtime import MimoEmbodiment

    keypoints, _, cal, _, _ = generated
    rng = np.random.default_rng(0)
    noisy = keypoints + rng.normal(0, 0.004, keypoints.shape)  # noise drives limbs into the body now and then
    motion = Motion(noisy, np.ones(noisy.shape[:2]), np.arange(FRAMES) / 30.0, 30.0, tuple(BODY_25))
    plain = MimoEmbodiment(cal, {}).retarget(motion)
    resolved = MimoEmbodiment(cal, {"resolve_contacts": True}).retarget(motion)
    assert "contacts" not in plain.details
    info = resolved.details["contacts"]
    assert info["max_overlap_after_mm"] <= 0.35
    assert np.isfinite(resolved.keypoints).all()
    err = np.linalg.norm(resolved.keypoints - keypoints, axis=-1).mean() * 1000
    assert err < 5.0  # still a close fit: only limbs that collide give way
