"""Sensory streams from the logged simulation, at the output rate, into the job's MCAP sink.

Topics: `/tf` (world → each of the 17 segments), `/proprioception/joints` (41 angles, velocities, PD torques),
`/proprioception/muscles` (162 muscle-tendon lengths, velocities, muscle forces), `/touch/skin` (per-segment
totals plus the sparse active receptors), `/vestibular/imu` (head accelerometer and gyro), `/vision/left` and
`/vision/right` (90° eyes). Touch is expanded from the logged contacts (never 5,000 floats per message).
Behaviour annotation (CONTRACT §8): `/touch/contacts` (every contact, labelled by `annotation.body_map`) with
touch, `/vision/hands` (each hand in each eye, from the kinematics, every sample) with vision or touch.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np
from egosim.plugin import CONTACTS_TOPIC, HAND_VIEW_TOPIC, Progress, StreamSink, no_progress

from egosim_emfant.annotation import ContactMessages, HandViews, collision_table
from egosim_emfant.model import InfantModel
from egosim_emfant.skin import build_skin
from egosim_emfant.tracking import Recording

MODALITY_ORDER = ("proprioception", "touch", "vestibular", "vision")


def write_streams(
    sim: InfantModel,
    rec: Recording,
    t0: float,
    modalities: Sequence[str],
    sink: StreamSink,
    options: Mapping[str, Any],
    progress: Progress = no_progress,
) -> dict[str, Any]:
    m = sim.model
    d = mujoco.MjData(m)
    n = len(rec.out_times)
    stamps = [int(round((t0 + t) * 1e9)) for t in rec.out_times]
    bodies = list(sim.segment_names)
    body_ids = np.array([m.body(b).id for b in bodies])
    details: dict[str, Any] = {"output_samples": n}
    skin = None
    if "touch" in modalities and int(options["skin_sensors"]) > 0 and rec.contacts:
        t = time.perf_counter()
        skin = build_skin(m, int(options["skin_sensors"]))
        details["skin_sensors"] = skin.count
        details["skin_build_seconds"] = round(time.perf_counter() - t, 3)
    elif "touch" in modalities:
        details["touch"] = "skipped: skin_sensors is 0"
    renderer, vision_every = _vision_setup(m, modalities, options, rec, details)
    # the contact stream reuses the tracker's logged contacts (solver forces); without them (skin off) one
    # collision pass per sample finds where the body touches, with no force
    contacts = ContactMessages(m) if "touch" in modalities else None
    hand_views = None
    if ("vision" in modalities or "touch" in modalities) and HandViews.available(m):
        hand_views = HandViews(m, int(options["vision_width"]), int(options["vision_height"]))
    muscle_names = [m.actuator(i).name for i in range(sim.n_muscles)]
    specific_force = interval_specific_force(m, rec) if "vestibular" in modalities else None
    active_total = 0
    parts = (*(x for x in MODALITY_ORDER if x in modalities), *(["contacts"] if contacts else []),
             *(["hand_view"] if hand_views else []))  # fmt: skip
    spent = dict.fromkeys(("kinematics", *parts), 0.0)
    clock = time.perf_counter()

    def lap(part: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        spent[part] += now - clock
        clock = now

    for i in range(n):
        d.qpos[:] = rec.qpos[i]
        d.qvel[:] = rec.qvel[i]
        mujoco.mj_kinematics(m, d)
        ts = stamps[i]
        sink.write_transforms(ts, ["world"] * len(bodies), bodies, d.xpos[body_ids], d.xquat[body_ids])
        lap("kinematics")
        if "proprioception" in modalities:
            sink.write_joint_states("/proprioception/joints", ts, sim.joint_names, rec.qpos[i, sim.qpos_adr],
                                    rec.qvel[i, sim.dof_adr], rec.joint_torque[i, sim.dof_adr])  # fmt: skip
            message = {"names": sim.tendon_names, "length_m": _list(rec.tendon_length[i], 6),
                       "velocity_m_s": _list(rec.tendon_velocity[i], 5)}  # fmt: skip
            if sim.n_muscles:
                message["force_n"] = _list(rec.actuator_force[i], 4)
                message["actuators"] = muscle_names
            sink.write_json("/proprioception/muscles", ts, message)
            lap("proprioception")
        taxels = None
        if skin is not None:
            taxels = np.zeros((len(rec.contacts[i]), 2), dtype=np.int64)
            ids, values, totals = skin.touch(m, d, rec.contacts[i], bool(options["self_touch_only"]), taxels)
            active_total += len(ids)
            sink.write_json("/touch/skin", ts, {
                "sensors": skin.count,
                "regions": {k: round(v, 5) for k, v in sorted(totals.items())},
                "active_ids": ids.tolist(),
                "active_force_n": _list(values, 6),
            })  # fmt: skip
            lap("touch")
        if contacts is not None:
            table = rec.contacts[i] if rec.contacts else collision_table(m, d)
            sink.write_json(CONTACTS_TOPIC, ts, contacts.message(d, table, taxels, contacts.near(d)))
            lap("contacts")
        if hand_views is not None:
            sink.write_json(HAND_VIEW_TOPIC, ts, hand_views.message(d))
            lap("hand_view")
        if "vestibular" in modalities:
            acc, gyro = specific_force[i], rec.vestibular[i, 3:6]
            sink.write_json("/vestibular/imu", ts, {"frame_id": "head", "linear_acceleration": _list(acc, 5),
                                                    "angular_velocity": _list(gyro, 5)})  # fmt: skip
            lap("vestibular")
        if renderer is not None and i % vision_every == 0:
            # the eyes need the cameras and lights placed, not the whole forward dynamics of 162 muscles
            mujoco.mj_comPos(m, d)
            mujoco.mj_camlight(m, d)
            for topic, camera in (("/vision/left", "l_eye"), ("/vision/right", "r_eye")):
                renderer.update_scene(d, camera=camera)
                sink.write_image(topic, ts, renderer.render(), camera)
            lap("vision")
        if i % 50 == 0:
            progress(i / max(n, 1), "streams")
    if skin is not None:
        details["touch_active_sensors_per_sample"] = round(active_total / max(n, 1), 2)
    if renderer is not None:
        renderer.close()
    details["timings"] = {k: round(v, 4) for k, v in spent.items()}  # parts of the report's "replay" step
    return details


def interval_specific_force(m: mujoco.MjModel, rec: Recording, site: str = "vestibular") -> np.ndarray:
    """(N, 3) accelerometer readings at the output samples, each the mean specific force around its sample:
    the site's world velocity differenced across the neighbouring samples (centred; one-sided at the ends), minus
    gravity, in the site's frame at the sample (what MuJoCo's accelerometer reads, averaged).

    Why not the engine's instantaneous sensor: below 1 kHz the stream decimates the 1 ms physics, and a body on a
    soft mattress rings at tens of hertz in its contacts (the bundled sample: 45 m/s² p99 at 1 kHz), which a
    sample every 33 ms aliases into jolts of up to 72 m/s² that the motion does not have. A real IMU reports
    band-limited samples; the velocity difference is the mean acceleration over the interval, a low-pass with its
    first zero at the output rate's Nyquist. At 1 kHz output it is the per-step acceleration."""
    sid = m.site(site).id
    d = mujoco.MjData(m)
    n = len(rec.out_times)
    velocity, rotation = np.zeros((n, 3)), np.zeros((n, 3, 3))
    res = np.zeros(6)
    for i in range(n):
        d.qpos[:] = rec.qpos[i]
        d.qvel[:] = rec.qvel[i]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, sid, res, 0)
        velocity[i] = res[3:]
        rotation[i] = d.site_xmat[sid].reshape(3, 3)
    if n < 2:
        return rec.vestibular[:, :3].copy()
    world = np.gradient(velocity, rec.out_times, axis=0) - m.opt.gravity
    return np.einsum("nji,nj->ni", rotation, world)


def _vision_setup(m, modalities, options, rec, details):
    if "vision" not in modalities:
        return None, 1
    width, height = int(options["vision_width"]), int(options["vision_height"])  # in [8, 1000] (the manifest)
    try:
        renderer = _renderer(m, width, height)
    except Exception as exc:  # no GL at all: say so, keep the other streams
        details["vision"] = (
            f"skipped: no OpenGL context ({type(exc).__name__}: {exc}); set MUJOCO_GL=egl before "
            "starting egosim and install the apt packages libegl1 libgl1-mesa-dri (or libosmesa6 "
            "with MUJOCO_GL=osmesa)"
        )
        return None, 1
    rate = options["vision_rate_hz"]
    out_rate = 1.0 / max(float(np.median(np.diff(rec.out_times))) if len(rec.out_times) > 1 else 1.0, 1e-9)
    every = max(1, int(round(out_rate / float(rate)))) if rate else 1
    details["vision"] = {"width": width, "height": height, "fov_deg": 90, "every_nth_output_sample": every}
    return renderer, every


def _renderer(m: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """An offscreen renderer. MuJoCo fixes its OpenGL backend at first import (MUJOCO_GL); switching it later
    can abort the process, so a failure here is reported instead of retried. The offscreen buffer is sized to
    the eye image (software GL clears and reads the whole buffer for every image)."""
    m.vis.global_.offwidth, m.vis.global_.offheight = width, height
    return mujoco.Renderer(m, height, width)


def _list(values: np.ndarray, digits: int) -> list[float]:
    """Rounded by numpy in one call: per-value rounding in Python cost seconds over 162 muscles × 2,900 frames."""
    return np.round(np.asarray(values, dtype=np.float64).ravel(), digits).tolist()
