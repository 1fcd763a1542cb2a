"""The safety layer: properties that must hold for any retargeted input, also adversarial, plus its behaviour.

The suite draws a small, derandomised number of cases (tests/conftest.py's profile); the full check is
``ICUB_SAFETY_EXAMPLES=10000 pytest tests/plugins/icub/test_safety.py -k property`` (docs/embodiments/icub.md).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from egosim_icub.embodiment import home_pose
from egosim_icub.safety import (
    ACCELERATION,
    POSITION,
    SELF_COLLISION,
    VELOCITY,
    JointLimits,
    SafetyConfig,
    SafetyError,
    StreamFilter,
    braking_speed,
    limit_jerk,
    plan_stream,
    resample,
    violations,
)
from egosim_pycub.kinematics import BODY_JOINTS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

EXAMPLES = int(os.environ.get("ICUB_SAFETY_EXAMPLES", "40"))
J = len(BODY_JOINTS)
ARM = [BODY_JOINTS.index(n) for n in BODY_JOINTS if n[:2] in ("l_", "r_") and "hip" not in n and "knee" not in n and "ankle" not in n]
PROPERTY = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

configs = st.builds(
    SafetyConfig,
    margin_deg=st.floats(0.0, 10.0),
    speed_fraction=st.floats(0.25, 1.0),  # slower settings hold the same way, with longer (slower to test) transfers
    max_time_scale=st.floats(1.0, 4.0),
    approach_speed_fraction=st.floats(0.25, 1.0),
    return_home=st.booleans(),
)
#: adversarial clips: anything in ±200 degrees (far outside every limit), frame-to-frame jumps included
wild_clips = st.integers(1, 12).flatmap(lambda t: arrays(np.float64, (t, J), elements=st.floats(-200.0, 200.0)))
fps = st.sampled_from([10.0, 30.0, 60.0])


def _start(config: SafetyConfig, data) -> np.ndarray:
    lim = JointLimits.for_joints(BODY_JOINTS, config)
    u = np.array(data.draw(arrays(np.float64, (J,), elements=st.floats(0.0, 1.0))))
    return lim.lower + u * (lim.upper - lim.lower)


@PROPERTY
@given(clip=wild_clips, rate=fps, config=configs, data=st.data())
def test_property_no_command_outside_limits_or_over_a_rate(clip, rate, config, data):
    start = _start(config, data)
    stream = plan_stream(clip, rate, BODY_JOINTS, config, start, home_pose(config))
    lim = JointLimits.for_joints(BODY_JOINTS, config)
    assert violations(stream.positions, stream.dt, lim, start) == {"position": 0, "velocity": 0, "acceleration": 0}
    assert stream.report["time_scale"] <= config.max_time_scale + 1e-12


@PROPERTY
@given(
    clip=st.integers(1, 8).flatmap(lambda t: arrays(np.float64, (t, len(ARM)), elements=st.floats(-120.0, 170.0))),
    rate=fps,
    data=st.data(),
)
def test_property_no_command_in_self_collision(model, clip, rate, data):
    """Arms thrown anywhere (hands through the chest, the head, each other): every emitted sample keeps both
    hands `clearance_m` from the body, checked exactly, sample by sample."""
    _, _, collision = model
    config = SafetyConfig(margin_deg=data.draw(st.floats(0.0, 5.0)))
    home = home_pose(config)
    full = np.tile(home, (len(clip), 1))
    full[:, ARM] = clip
    stream = plan_stream(full, rate, BODY_JOINTS, config, home, home, collision)
    lim = JointLimits.for_joints(BODY_JOINTS, config)
    assert violations(stream.positions, stream.dt, lim, home) == {"position": 0, "velocity": 0, "acceleration": 0}
    clearance = np.array([collision.clearance_of(np.deg2rad(p)) for p in stream.positions])
    assert clearance.min() >= config.clearance_m - 1e-9, (clearance.min(), collision.closest_pair(np.deg2rad(stream.positions[clearance.argmin()])))


def test_braking_speed_stops_within_the_room():
    room = np.linspace(0.0, 30.0, 301)
    step, dt = 6.0, 1 / 30
    v = braking_speed(room, np.full_like(room, step), dt)
    travelled = v * dt  # this sample, then losing `step` per sample until stopped
    w = v.copy()
    while np.any(w > 0):
        w = np.maximum(w - step, 0.0)
        travelled += w * dt
    assert np.all(travelled <= room + 1e-9)
    assert np.all(braking_speed(room + 0.5, np.full_like(room, step), dt) >= v)  # and it uses the room


def test_a_clip_too_fast_is_slowed_down_not_clipped():
    """A smooth swing (from rest to rest) twice as fast as the elbow's velocity limit: the whole clip is
    time-scaled by ~2 and no value is changed by a rate rule."""
    config = SafetyConfig()
    lim = JointLimits.for_joints(BODY_JOINTS, config)
    home = home_pose(config)
    i = BODY_JOINTS.index("l_elbow")
    amp = 20.0
    omega = 2 * lim.vmax[i] / amp  # peak velocity amp * omega = 2 v_max; peak acceleration amp * omega² < 4 a_max
    t = np.arange(0, 2 * np.pi / omega, 1 / 30)
    clip = np.tile(home, (len(t), 1))
    clip[:, i] = 60.0 - amp * np.cos(omega * t)
    stream = plan_stream(clip, 30.0, BODY_JOINTS, config, clip[0], home)
    assert stream.report["time_scale"] == pytest.approx(2.0, rel=0.05)
    inside = stream.phases == 1
    assert not np.any(stream.rules[inside][:, i] & (VELOCITY | ACCELERATION))
    # Each command is the time-stretched target.
    np.testing.assert_allclose(stream.positions[inside][:, i], resample(clip, stream.report["time_scale"])[:, i], atol=1e-9)


def test_targets_outside_the_limits_are_clamped_and_flagged():
    config = SafetyConfig(margin_deg=3.0)
    home = home_pose(config)
    i = BODY_JOINTS.index("r_elbow")
    clip = np.tile(home, (30, 1))
    clip[:, i] = 150.0  # the robot's elbow stops at 106
    stream = plan_stream(clip, 30.0, BODY_JOINTS, config, home, home)
    assert stream.positions[:, i].max() <= 106.0 - 3.0 + 1e-9
    assert np.all(stream.rules[stream.phases == 1][:, i] & POSITION)


def test_approach_and_home_are_slow_and_end_at_rest():
    config = SafetyConfig(approach_speed_fraction=0.25)
    lim = JointLimits.for_joints(BODY_JOINTS, config)
    home = home_pose(config)
    first = home.copy()
    first[BODY_JOINTS.index("torso_yaw")] = 40.0
    stream = plan_stream(np.tile(first, (5, 1)), 30.0, BODY_JOINTS, config, home, home)
    v = np.abs(np.diff(np.vstack([home, stream.positions]), axis=0)) * 30.0
    transfer = stream.phases != 1
    assert np.all(v[transfer] <= 0.25 * lim.vmax + 1e-9)
    assert stream.phases[0] == 0 and stream.phases[-1] == 2
    np.testing.assert_allclose(stream.positions[-1], home, atol=1e-6)
    np.testing.assert_allclose(stream.positions[stream.phases == 1][0], first, atol=1e-6)


def test_a_start_outside_the_margin_only_moves_inwards():
    config = SafetyConfig(margin_deg=5.0)
    lim = JointLimits.for_joints(BODY_JOINTS, config)
    home = home_pose(config)
    start = home.copy()
    k = BODY_JOINTS.index("l_knee")
    start[k] = lim.upper[k] + 4.0  # inside the hardware limit, outside the margin
    stream = plan_stream(np.tile(home, (3, 1)), 30.0, BODY_JOINTS, config, start, home)
    path = np.concatenate([[start[k]], stream.positions[:, k]])
    assert np.all(np.diff(path) <= 1e-12)


def test_a_start_in_self_collision_is_refused(model):
    _, kin, collision = model
    config = SafetyConfig()
    rest = np.rad2deg(kin.rest)  # arms hanging: the hands overlap the thighs in pyCub's geometry
    with pytest.raises(SafetyError, match="move it clear"):
        plan_stream(np.tile(rest, (2, 1)), 30.0, BODY_JOINTS, config, rest, home_pose(config), collision)


def test_a_hand_driven_into_the_body_stops_short_and_is_reported(model):
    _, kin, collision = model
    config = SafetyConfig()
    home = home_pose(config)
    arm = [BODY_JOINTS.index(n) for n in BODY_JOINTS if n.startswith("l_") and "hip" not in n and "knee" not in n and "ankle" not in n]
    down = np.rad2deg(kin.rest)  # the arm hanging straight: the hand sinks into the thigh
    clip = np.tile(home, (60, 1))
    clip[:, arm] = np.linspace(home[arm], down[arm], 60)
    assert collision.clearance_of(np.deg2rad(clip[-1])) < 0
    stream = plan_stream(clip, 30.0, BODY_JOINTS, config, home, home, collision)
    assert stream.report["self_collision_samples"] > 0
    assert np.any(stream.rules & SELF_COLLISION)
    assert stream.report["min_clearance_m"] >= config.clearance_m
    clearance = [collision.clearance_of(np.deg2rad(p)) for p in stream.positions]
    assert min(clearance) >= config.clearance_m - 1e-9


def test_non_finite_clips_are_refused():
    config = SafetyConfig()
    clip = np.tile(home_pose(config), (3, 1))
    clip[1, 0] = np.nan
    with pytest.raises(SafetyError, match="non-finite"):
        plan_stream(clip, 30.0, BODY_JOINTS, config, clip[0], clip[0])


def test_filter_state_is_the_braking_invariant():
    """Driving a joint at full speed towards its limit: the filter brakes in time, never past the limit."""
    config = SafetyConfig(margin_deg=0.0)
    lim = JointLimits.for_joints(BODY_JOINTS, config)
    f = StreamFilter(lim, 1 / 100)
    f.reset(home_pose(config))
    target = home_pose(config)
    k = BODY_JOINTS.index("torso_pitch")
    target[k] = 1e6
    positions = [f.step(target)[0][k] for _ in range(2000)]
    assert max(positions) <= lim.upper[k] + 1e-9
    assert positions[-1] == pytest.approx(lim.upper[k], abs=1e-6)


def _jerk_over(positions: np.ndarray, start: np.ndarray, dt: float, lim: JointLimits) -> np.ndarray:
    """Per sample, whether any joint's jerk (from rest at `start`) exceeds its limit."""
    p = np.vstack([start, start, start, positions])
    return np.any(np.abs(np.diff(p, 3, axis=0)) > lim.jmax * dt**3 * (1 + 1e-6), axis=1)


def test_limit_jerk_leaves_smooth_motion_alone_and_smooths_noise():
    config = SafetyConfig()
    lim = JointLimits.for_joints(BODY_JOINTS, config)
    dt = 1 / 30
    t = np.arange(300) * dt
    smooth = np.tile(home_pose(config), (300, 1))
    k = BODY_JOINTS.index("l_elbow")
    smooth[:, k] += 10 * np.sin(2 * np.pi * 0.2 * t)  # jerk 10·(0.4π)³ ≈ 20 deg/s³, far under the limit
    same, report = limit_jerk(smooth, dt, lim.jmax)
    np.testing.assert_array_equal(same, smooth)
    assert report["jerk_smoothing_passes"] == 0
    noisy = smooth + np.random.default_rng(1).normal(0, 0.3, smooth.shape)
    out, report = limit_jerk(noisy, dt, lim.jmax)
    assert report["jerk_over_limit_after_smoothing"] == 0
    assert np.all(np.abs(np.diff(out, 3, axis=0)) <= lim.jmax * dt**3)
    assert report["jerk_smoothing_max_deg"] < 1.5  # of the order of the noise, not of the motion
    assert np.abs(out[:, k] - smooth[:, k]).mean() < np.abs(noisy[:, k] - smooth[:, k]).mean()


def test_a_noisy_clip_streams_with_its_jerk_limited_and_transfers_are_minimum_jerk():
    """Frame-to-frame noise asks for jerk far over the limit on nearly every sample; the planned stream keeps
    it there only where a rule had to step in, and approach and return home never exceed it."""
    config = SafetyConfig()
    lim = JointLimits.for_joints(BODY_JOINTS, config)
    home = home_pose(config)
    rng = np.random.default_rng(0)
    t = np.arange(600) / 30
    clip = np.tile(home, (len(t), 1))
    for i, name in enumerate(BODY_JOINTS):
        if name.endswith(("elbow", "shoulder_pitch", "knee", "neck_pitch")):
            clip[:, i] = np.clip(home[i] + 15 * np.sin(np.pi * t + i) + rng.normal(0, 0.5, len(t)), lim.lower[i], lim.upper[i])
    start = home.copy()
    start[BODY_JOINTS.index("torso_yaw")] += 20.0
    raw = plan_stream(clip, 30.0, BODY_JOINTS, config, start, home, smooth_jerk=False)
    planned = plan_stream(clip, 30.0, BODY_JOINTS, config, start, home)
    over_raw = _jerk_over(raw.positions, start, raw.dt, lim)
    over = _jerk_over(planned.positions, start, planned.dt, lim)
    assert over_raw[raw.phases == 1].mean() > 0.5
    assert over[planned.phases == 1].mean() < 0.02
    assert not over[planned.phases != 1].any()  # approach from rest, home from the clip's last motion
    assert planned.report["jerk_limit_exceeded"] < raw.report["jerk_limit_exceeded"] / 20
    assert violations(planned.positions, planned.dt, lim, start) == {"position": 0, "velocity": 0, "acceleration": 0}
    np.testing.assert_allclose(planned.positions[-1], home, atol=1e-6)
