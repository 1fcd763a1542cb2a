"""Touch: MIMo-like sensor layout and density, force spreading that conserves every contact's force."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from egosim.calibration import BodyCalibration
from egosim_mimo.model import build_model
from egosim_mimo.touch import TouchSensors, box_points, capsule_points, sphere_points


def test_primitive_point_counts_follow_mimo_rules():
    r, s = 0.05, 0.01
    rings = math.ceil(math.pi * r / s)
    expected = sum(max(1, round(2 * math.pi * r * math.sin((i + 0.5) * math.pi / rings) / s)) for i in range(rings))
    assert len(sphere_points(r, s)) == expected
    assert len(sphere_points(0.01, 0.02)) == 1  # spacing larger than the sphere: one point at the centre
    # a box's six face grids share their edges: n^3 - (n-2)^3 distinct points for a cube
    n = max(2, math.ceil(2 * 0.02 / 0.01))
    assert len(box_points(np.array([0.02, 0.02, 0.02]), 0.01)) == n**3 - (n - 2) ** 3
    cap = capsule_points(0.02, 0.05, 0.01)
    assert np.allclose(np.abs(cap[:, 2]).max(), 0.07)  # poles at half-length + radius
    radial = np.hypot(cap[:, 0], cap[:, 1])
    on_surface = np.where(np.abs(cap[:, 2]) <= 0.05, radial, np.hypot(radial, np.abs(cap[:, 2]) - 0.05))
    np.testing.assert_allclose(on_surface, 0.02, atol=1e-9)


@pytest.fixture(scope="module")
def scene():
    body = build_model(BodyCalibration.for_age(18), floor_height=0.0)
    model = body.compile()
    return body, model, TouchSensors(model, body.touch_spacing)


def test_sensor_count_is_mimo_like(scene):
    _, _, touch = scene
    counts = touch.counts()
    # MIMo v1 at 18 months has 5,725 sensors, 68% of them on the mitten fingers (shared/reference/mimo.md §3.1)
    assert 4000 < touch.n_sensors < 7500
    fingers = counts["right_fingers"] + counts["left_fingers"]
    assert 0.5 < fingers / touch.n_sensors < 0.8
    assert counts["right_eye"] == counts["left_eye"] == 1
    assert counts["head"] > counts["upper_body"]  # head spacing 13 mm, trunk 30 mm
    coarse = TouchSensors(scene[1], scene[0].touch_spacing, scale=2.0)
    assert coarse.n_sensors < 0.4 * touch.n_sensors  # doubling the spacing leaves about a quarter


def _lying_with_hand_on_head(model):
    data = mujoco.MjData(model)
    data.qpos[0:3] = [0, 0, 0.04]
    data.qpos[3:7] = [0.0, np.sqrt(0.5), 0.0, np.sqrt(0.5)]  # supine on the floor
    for name, deg in (
        ("robot:right_shoulder_ad_ab", 150),
        ("robot:right_elbow", -100),
        ("robot:right_shoulder_horizontal", 40),
    ):
        data.qpos[model.joint(name).qposadr[0]] = np.radians(deg)
    mujoco.mj_forward(model, data)
    return data


def test_force_is_conserved_and_self_touch_only_ignores_the_floor(scene):
    _, model, touch = scene
    data = _lying_with_hand_on_head(model)
    forces, applied = touch.process(data)
    assert data.ncon > 0 and applied
    # every contact's force reaches the sensors exactly once per sensing body
    for body_id in {b for b, _ in applied}:
        bs = touch.bodies[body_id]
        total_in = sum(f for b, f in applied if b == body_id)
        total_out = forces[bs.offset : bs.offset + len(bs.points)].sum(0)
        np.testing.assert_allclose(total_out, total_in, rtol=1e-9, atol=1e-12)
    floor_bodies = {model.geom_bodyid[data.contact[i].geom1] for i in range(data.ncon)} | {
        model.geom_bodyid[data.contact[i].geom2] for i in range(data.ncon)
    }
    assert 0 in floor_bodies  # the back touches the floor
    self_forces, self_applied = touch.process(data, self_touch_only=True)
    assert len(self_applied) < len(applied)
    world_pairs = sum(
        1
        for i in range(data.ncon)
        if 0 in (model.geom_bodyid[data.contact[i].geom1], model.geom_bodyid[data.contact[i].geom2])
    )
    assert len(applied) - len(self_applied) == world_pairs


def test_force_spreads_to_neighbours_with_linear_weights(scene):
    _, _, touch = scene
    bs = next(b for b in touch.bodies.values() if b.name == "head")
    out = np.zeros((touch.n_sensors, 3))
    point = bs.points[0] * 1.0
    touch._spread(bs, point, np.array([0.0, 0.0, 1.0]), out)
    got = out[bs.offset : bs.offset + len(bs.points), 2]
    assert got.sum() == pytest.approx(1.0)
    assert (got > 0).sum() > 1  # shared with neighbours
    dist = np.linalg.norm(bs.points - point, axis=1)
    assert got[dist > 2 * bs.spacing].max() == 0.0  # weights vanish at twice the spacing
    assert got.argmax() == 0  # the nearest sensor gets the most
