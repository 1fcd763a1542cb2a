"""Kinematic replay of a retargeted trajectory into MIMo's four senses.

Per frame the pose is set from the IK result, joint velocities and accelerations come from central
differences, and `mj_inverse` (contacts off) gives the generalised forces that produce the motion (joint
torques → actuation) and the head accelerometer and gyro (→ vestibular); collision detection then finds the
contacts, which press on the touch sensors through a soft-skin contact model and the mattress's load
(egosim_mimo.touch). The body rests on a compliant crib mattress placed from the motion (egosim.support,
egosim_mimo.resting): each frame's root height is the one at which the mattress carries the body's weight.
The eyes can fixate a hand; the eye cameras are rendered offscreen (EGL or OSMesa software GL when there is no
GPU).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from egosim.annotation.view import hand_in_view
from egosim.keypoints import BODY_25
from egosim.plausibility import still_frames
from egosim.plugin import (
    CONTACTS_TOPIC,
    HAND_VIEW_TOPIC,
    REPORTED_DISTANCE_M,
    Progress,
    Retargeted,
    StreamSink,
    no_progress,
)
from egosim.support import Mattress, place_surface
from egosim.world import DEFAULT_WORLD, World, body_yaw, mjcf_fragments, place_world

from egosim_mimo.bodymap import limb_body_ids
from egosim_mimo.geometry import lowest_point
from egosim_mimo.ik import LIMIT_MARGIN
from egosim_mimo.model import BodyModel
from egosim_mimo.proximity import LimbGaps
from egosim_mimo.resting import Resting, SkinPatches, correct_root, mattress_load, rest_on_mattress
from egosim_mimo.touch import TouchSensors, contact_forces, contact_loads, skin_force

NO_CONTACT = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
TRUNK_BODIES = ("hip", "lower_body", "upper_body", "chest")
#: Sensors whose force magnitude is below this (N) are left out of /touch/active.
TOUCH_ACTIVE_N = 1e-4
HAND_BODIES = {"LH": ("left_hand", "left_fingers"), "RH": ("right_hand", "right_fingers")}
EYE_CAMERAS = {"left": "eye_left", "right": "eye_right"}
FIXATION_TARGETS = {
    "left_hand": ("left_fingers",),
    "right_hand": ("right_fingers",),
    "hands": ("left_fingers", "right_fingers"),
}


def floor_estimate(m: mujoco.MjModel, qpos: np.ndarray, fps: float = 30.0, still: np.ndarray | None = None) -> float:
    """Floor height for data without one and without resting (`rest` "off"): where the body's lowest surface
    point rests over time (egosim.support.place_surface: the frames where it does not move vertically)."""
    d = mujoco.MjData(m)
    lows = np.empty(len(qpos))
    for t in range(len(qpos)):
        d.qpos[:] = qpos[t]
        mujoco.mj_kinematics(m, d)
        lows[t] = lowest_point(m, d)
    return place_surface(lows, fps, 0.0, still).height


def mujoco_world(body: BodyModel, qpos: np.ndarray, top: float, name: str) -> World:
    """The world the eyes see (egosim.world), placed on the mattress's top `top` around the root's path, the
    mobile above the highest the head gets (every 10th frame's pose)."""
    m = body.compile()
    d = mujoco.MjData(m)
    hip, head = m.body("hip").id, m.body("head").id
    frames = range(0, len(qpos), 10)
    hips, heads = np.zeros((len(frames), 3)), np.zeros((len(frames), 3))
    for i, t in enumerate(frames):
        d.qpos[:] = qpos[t]
        mujoco.mj_kinematics(m, d)
        hips[i], heads[i] = d.xpos[hip], d.xpos[head]
    head_top = float(heads[:, 2].max() + 2 * m.geom("head").size[0]) if len(heads) else None
    return place_world(name, float(top), qpos[:, :2], head_top_z=head_top, yaw_rad=body_yaw(hips, heads))


def limit_proximity(angles: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """MIMo's limit sensor: 0 until within LIMIT_MARGIN of a limit, 1 at the limit, above 1 beyond it."""
    gap = np.minimum(angles - lower, upper - angles)
    return np.maximum(0.0, 1.0 - gap / LIMIT_MARGIN)


def finite_differences(m: mujoco.MjModel, qpos: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(T, nv) velocities and accelerations by central differences (one-sided at the ends)."""
    n = len(qpos)
    qvel = np.zeros((n, m.nv))
    if n > 1:
        for t in range(n):
            a, b = max(t - 1, 0), min(t + 1, n - 1)
            mujoco.mj_differentiatePos(m, qvel[t], (b - a) * dt, qpos[a], qpos[b])
    qacc = np.gradient(qvel, dt, axis=0) if n > 2 else np.zeros_like(qvel)
    return qvel, qacc


class Replayer:
    """Builds the replay scene (model + floor + eye cameras) and writes the streams of one trajectory."""

    def __init__(
        self,
        body: BodyModel,
        build,
        options: dict[str, Any],
        qpos_hint: np.ndarray,
        fps: float = 30.0,
        still: np.ndarray | None = None,
    ) -> None:
        self.options = options
        self._renderers: list[mujoco.Renderer] = []  # open eye renderers, closed by close()
        width, height = int(options["vision_width"]), int(options["vision_height"])
        floor = None
        self.resting: Resting | None = None
        self.mattress = Mattress(stiffness_pa_per_m=float(options.get("mattress_stiffness_pa_per_m", 3.0e5)))
        if options["floor"]:
            floor = options["floor_height_m"]
            m0 = body.compile()
            if options.get("rest", "height") != "off":
                self.resting = rest_on_mattress(m0, qpos_hint, fps, still, self.mattress, floor,
                                                tilt_deg=float(options.get("rest_max_tilt_deg", 0.0))
                                                if options.get("rest") == "tilt" else 0.0)  # fmt: skip
                floor = self.resting.height
            elif floor is None:
                floor = floor_estimate(m0, qpos_hint, fps, still)
        self.floor_height = floor
        # the world stands on the mattress; without one (floor false) there is none
        world = str(options.get("world", DEFAULT_WORLD)) if floor is not None else "none"
        self.world = mujoco_world(body, qpos_hint, floor, world) if world != "none" else place_world("none", 0.0)
        self.body = build(
            floor_height=floor, offscreen=(max(width, 64), max(height, 64)), fovy_deg=float(options["vision_fov_deg"]),
            world=mjcf_fragments(self.world),
        )
        self.m = self.body.compile()
        # contacts are found out to the annotation's reach; forces still come only from overlaps (touch.py)
        self.m.geom_margin[:] = REPORTED_DISTANCE_M
        self.d = mujoco.MjData(self.m)
        self.width, self.height = width, height

    def _eye_angles(self, d: mujoco.MjData, targets: Sequence[str]) -> dict[str, float]:
        """Joint angles turning each eye's +x axis towards the mean position of the target bodies."""
        m = self.m
        goal = np.mean([d.xpos[m.body(b).id] for b in targets], axis=0)
        head_rot = d.xmat[m.body("head").id].reshape(3, 3)
        angles = {}
        for side, eye in (("R", "right_eye"), ("L", "left_eye")):
            local = head_rot.T @ (goal - d.xpos[m.body(eye).id])
            yaw = np.arctan2(local[1], local[0])
            pitch = np.arctan2(local[2], np.hypot(local[0], local[1]))
            horizontal, vertical, _ = self.body.eye_joints[side]
            for name, value in ((horizontal, -yaw if side == "R" else yaw), (vertical, pitch)):
                lo, hi = m.joint(name).range
                angles[name] = float(np.clip(value, lo, hi))
        return angles

    def run(
        self,
        retargeted: Retargeted,
        modalities: Sequence[str],
        sink: StreamSink,
        progress: Progress = no_progress,
    ) -> dict[str, Any]:
        m, d, opt = self.m, self.d, self.options
        names = retargeted.joint_names
        n = len(retargeted.joint_positions)
        timestamps = np.asarray(retargeted.state["timestamps"], dtype=float)
        dt = float(np.median(np.diff(timestamps))) if n > 1 else 1.0 / float(retargeted.state.get("fps", 30.0))
        qadr = np.array([m.joint(j).qposadr[0] for j in names])
        dofadr = np.array([m.joint(j).dofadr[0] for j in names])
        qpos = np.tile(m.qpos0, (n, 1))
        qpos[:, 0:7] = retargeted.root_poses
        qpos[:, qadr] = retargeted.joint_positions
        shift = self._rest(qpos)
        timing = {"kinematics": 0.0, "inverse_dynamics": 0.0, "touch": 0.0, "contacts": 0.0, "hand_view": 0.0,
                  "vision": 0.0, "write": 0.0}  # fmt: skip
        clock = time.perf_counter()
        fixate = FIXATION_TARGETS.get(str(opt["fixate"]))
        if fixate:
            for t in range(n):
                d.qpos[:] = qpos[t]
                mujoco.mj_kinematics(m, d)
                for name, value in self._eye_angles(d, fixate).items():
                    qpos[t, m.joint(name).qposadr[0]] = value
        qvel, qacc = finite_differences(m, qpos, dt)
        timing["kinematics"] += time.perf_counter() - clock

        want = set(modalities)
        touch = TouchSensors(m, self.body.touch_spacing, float(opt["touch_scale"])) if "touch" in want else None
        gaps = LimbGaps(m, limb_body_ids(m), REPORTED_DISTANCE_M) if touch is not None else None
        renderer = self._renderer() if "vision" in want else None
        if renderer is not None:
            self._renderers.append(renderer)
        hands = HandViews(m, self.width, self.height, float(opt["vision_fov_deg"])) if want & {"touch", "vision"} else None
        every = max(1, int(opt["vision_every"]))
        act_ids = list(range(m.nu))
        act_names = [m.actuator(i).name for i in act_ids]
        act_dof = np.array([m.jnt_dofadr[m.actuator_trnid[i, 0]] for i in act_ids])
        gear = m.actuator_gear[:, 0].copy()
        ctrl_lo, ctrl_hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
        lower, upper = m.jnt_range[[m.joint(j).id for j in names]].T
        slaves = [(m.joint(s).dofadr[0], m.joint(mst).dofadr[0], coef) for s, (mst, coef) in self.body.slaved.items()]
        bodies = list(range(1, m.nbody))
        body_names = [m.body(b).name for b in bodies]
        parents = ["world"] * len(bodies)
        patches = SkinPatches(m) if self.floor_height is not None and touch is not None else None
        acc_adr = m.sensor("vestibular:acc").adr[0]
        gyro_adr = m.sensor("vestibular:gyro").adr[0]
        flags = int(m.opt.disableflags)
        peak_touch = 0.0
        frames_with_touch = 0
        loads = np.full((n, 2), np.nan)  # per frame: support force up, self-contact force (N)
        resting = np.full((n, 3), np.nan)  # per frame: trunk's and head's lowest points above the top, |CoP − CoM| (m)
        head_id = m.body("head").id
        trunk = [m.body(b).id for b in TRUNK_BODIES]
        root_id = m.body("hip").id
        for t in range(n):
            t_ns = int(round(timestamps[t] * 1e9))
            clock = time.perf_counter()
            d.qpos[:], d.qvel[:], d.qacc[:] = qpos[t], qvel[t], qacc[t]
            # free-space inverse dynamics: the root's residual wrench stands in for the support of the floor
            # (solver contact forces on keypoint-driven overlaps are meaningless); contacts come after it
            m.opt.disableflags = flags | NO_CONTACT
            mujoco.mj_inverse(m, d)  # (its mj_comPos leaves the centres of mass for the mattress's load)
            m.opt.disableflags = flags
            if touch is not None:
                mujoco.mj_collision(m, d)
            timing["inverse_dynamics"] += time.perf_counter() - clock
            clock = time.perf_counter()
            sink.write_transforms(t_ns, parents, body_names, d.xpos[1:], d.xquat[1:])
            if "proprioception" in want:
                torque = d.qfrc_inverse.copy()
                # same message as sink.write_joint_states (schema egosim.JointStates), with vectorised rounding:
                # the per-value conversion there costs more than the physics at 49 joints × 2,900 frames
                sink.write_json(
                    "/proprioception/joints",
                    t_ns,
                    {
                        "timestamp": {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000},
                        "name": names,
                        "position": _rounded(qpos[t, qadr]),
                        "velocity": _rounded(qvel[t, dofadr]),
                        "effort": _rounded(torque[dofadr]),
                    },
                    "egosim.JointStates",
                )
                drive = torque.copy()
                for slave, master, coef in slaves:  # slaved joints are driven through their master's motor
                    drive[master] += coef * drive[slave]
                ctrl = drive[act_dof] / gear
                sink.write_json(
                    "/proprioception/actuation",
                    t_ns,
                    {
                        "names": act_names,
                        "torque": _rounded(drive[act_dof]),
                        "ctrl": _rounded(np.clip(ctrl, ctrl_lo, ctrl_hi)),
                        "saturated": int(((ctrl < ctrl_lo) | (ctrl > ctrl_hi)).sum()),
                    },
                )
                sink.write_json(
                    "/proprioception/limits",
                    t_ns,
                    {"names": names, "proximity": _rounded(limit_proximity(qpos[t, qadr], lower, upper))},
                )
            if "vestibular" in want:
                sink.write_json(
                    "/vestibular/imu",
                    t_ns,
                    {
                        "frame_id": "head",
                        "linear_acceleration": _rounded(d.sensordata[acc_adr : acc_adr + 3]),
                        "angular_velocity": _rounded(d.sensordata[gyro_adr : gyro_adr + 3]),
                    },
                )
            timing["write"] += time.perf_counter() - clock
            if touch is not None:
                clock = time.perf_counter()
                support = None
                if patches is not None:
                    load, support = mattress_load(patches, d, self.floor_height, self.mattress)
                    resting[t, 0] = lowest_point(m, d, trunk) - self.floor_height
                    resting[t, 1] = lowest_point(m, d, [head_id]) - self.floor_height
                    if load.centre_of_pressure is not None:
                        resting[t, 2] = np.linalg.norm(load.centre_of_pressure[:2] - d.subtree_com[root_id][:2])
                normal = contact_forces(m, d, support)
                forces, applied = touch.process(d, bool(opt["self_touch_only"]), normal_forces=normal)
                loads[t] = contact_loads(m, d, normal)
                magnitude = np.linalg.norm(forces, axis=1)
                active = np.flatnonzero(magnitude > TOUCH_ACTIVE_N)
                totals = touch.totals(forces)
                timing["touch"] += time.perf_counter() - clock
                clock = time.perf_counter()
                sink.write_json(
                    "/touch/totals", t_ns, {"unit": "N", "bodies": {k: round(v, 6) for k, v in totals.items()}}
                )
                sink.write_json(
                    "/touch/active",
                    t_ns,
                    {"ids": active.tolist(), "forces": _rounded(forces[active]), "contacts": len(applied)},
                )
                timing["write"] += time.perf_counter() - clock
                clock = time.perf_counter()
                sink.write_json(CONTACTS_TOPIC, t_ns, contacts_message(m, d, touch, gaps, normal), "egosim.Contacts")
                timing["contacts"] += time.perf_counter() - clock
                if applied:
                    frames_with_touch += 1
                    peak_touch = max(peak_touch, float(magnitude.max()))
            if hands is not None:
                clock = time.perf_counter()
                sink.write_json(HAND_VIEW_TOPIC, t_ns, hands.message(d), "egosim.HandViews")
                timing["hand_view"] += time.perf_counter() - clock
            if renderer is not None and t % every == 0:
                clock = time.perf_counter()
                images = {}
                for side in ("left", "right"):
                    renderer.update_scene(d, camera=f"eye_{side}")
                    _plain_scene(renderer.scene)
                    images[side] = renderer.render()
                timing["vision"] += time.perf_counter() - clock
                clock = time.perf_counter()
                for side, img in images.items():
                    sink.write_image(f"/vision/{side}", t_ns, img, f"eye_{side}")
                timing["write"] += time.perf_counter() - clock
            if t % 100 == 0:
                progress(t / n, "replaying")
        self.close()
        progress(1.0, "replayed")
        weight = float(m.body_subtreemass[m.body("hip").id]) * -float(m.opt.gravity[2])
        still = still_frames(retargeted.keypoints, BODY_25, 1.0 / dt)
        details: dict[str, Any] = {
            "plausibility": {
                "helper_force_bw": 0.0,  # a kinematic replay: nothing holds the body but its keypoints
                **(
                    {
                        "support_fraction": float(np.median(loads[still, 0]) / weight) if still.any() else None,
                        "max_self_touch_force_bw": float(np.nanmax(loads[:, 1]) / weight) if n else None,
                    }
                    if touch is not None
                    else {}
                ),
            },
            "floor_height_m": self.floor_height,
            "world": self.world.summary(),
            **({"rest": {**self.resting.details(), **shift, **_rest_quality(resting, still)}}
               if self.resting is not None else {}),  # fmt: skip
            "mass_kg": round(float(m.body_subtreemass[m.body("hip").id]), 4),
            "timings": {k: round(v, 4) for k, v in timing.items()},  # parts of the report's "replay" step
        }
        if touch is not None:
            details["touch"] = {
                "sensors": touch.n_sensors,
                "frames_with_contact": frames_with_touch,
                "peak_sensor_force_n": round(peak_touch, 6),
                "self_touch_only": bool(opt["self_touch_only"]),
            }
        if renderer is not None:
            details["vision"] = {
                "width": self.width,
                "height": self.height,
                "fov_deg": float(opt["vision_fov_deg"]),
                "every_nth_frame": every,
                "fixate": str(opt["fixate"]),
                "gl": gl_backend(),
            }
        return details

    def _rest(self, qpos: np.ndarray) -> dict[str, float]:
        """Move each frame's root by its rest correction (in place); what that costs in keypoint position (mm:
        mean and largest over frames of the mean keypoint shift)."""
        if self.resting is None:
            return {}
        m, d = self.m, self.d
        root = m.body("hip").id
        sites = [m.site(s).id for s in self.body.keypoint_sites]
        shifts = np.zeros(len(qpos))
        for t in range(len(qpos)):
            d.qpos[:] = qpos[t]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            before = d.site_xpos[sites].copy()
            correct_root(qpos[t], d.subtree_com[root].copy(), self.resting.corrections[t])
            d.qpos[:] = qpos[t]
            mujoco.mj_kinematics(m, d)
            shifts[t] = float(np.linalg.norm(d.site_xpos[sites] - before, axis=1).mean())
        return {"keypoint_shift_mm": round(float(shifts.mean()) * 1000, 3),
                "max_keypoint_shift_mm": round(float(shifts.max(initial=0.0)) * 1000, 3)}  # fmt: skip

    def close(self) -> None:
        """Release the eye renderers (and their GL context), also after a replay that raised mid-way."""
        while self._renderers:
            self._renderers.pop().close()

    def _renderer(self) -> mujoco.Renderer:
        from egosim.errors import InputError

        problem = rendering_problem()
        if problem is None:
            try:
                return mujoco.Renderer(self.m, self.height, self.width)
            except Exception as exc:  # any GL failure: say how to get rendering
                problem = str(exc)
        raise InputError(
            f"vision needs offscreen OpenGL ({problem}); install EGL/Mesa (apt: libegl1 libgl1-mesa-dri) and set "
            "MUJOCO_GL=egl before starting, or leave vision out of --modalities"
        )


def _rest_quality(resting: np.ndarray, still: np.ndarray) -> dict[str, float | None]:
    """Medians over still frames (mm): how far the trunk's and the head's lowest points are above the mattress's
    top (< 0: sunk in) and how far the centre of pressure is from under the centre of mass (0: no moment left)."""
    rows = resting[still] if still.any() else resting[:0]
    out: dict[str, float | None] = {}
    for key, column in (("trunk_clearance_mm", 0), ("head_clearance_mm", 1), ("centre_of_pressure_offset_mm", 2)):
        values = rows[:, column][np.isfinite(rows[:, column])]
        out[key] = round(float(np.median(values)) * 1000, 2) if len(values) else None
    return out


def _contact(
    m: mujoco.MjModel, d: mujoco.MjData, touch: TouchSensors, bodies, surface_points, dist: float, force: float
) -> dict:
    pair, points, taxels = [], [], []
    for body, point in zip(bodies, surface_points):
        body = int(body)
        pair.append(m.body(body).name if body else "floor")
        points.append(np.round(d.xmat[body].reshape(3, 3).T @ (point - d.xpos[body]), 6).tolist())
        taxels.append(touch.taxels_near(body, points[-1]) if body and dist < 0 else (0 if body else None))
    return {"bodies": pair, "points": points, "force": round(max(force, 0.0), 6), "taxels": taxels, "distance": round(dist, 6)}


def contacts_message(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    touch: TouchSensors,
    gaps: LimbGaps | None = None,
    forces: np.ndarray | None = None,
) -> dict[str, Any]:
    """This frame's contacts for annotation (``/touch/contacts``): both bodies, the point on each body's surface
    in its own frame, the normal force (`forces` per contact, else `contact_forces` without the mattress) and the
    sensors within reach on each side. Overlaps are MuJoCo's contacts; a limb's gaps come from `gaps` (distance
    queries) when given."""
    forces = contact_forces(m, d) if forces is None else forces
    n = d.ncon
    out = []
    if n:
        geoms = d.contact.geom[:n]
        bodies = m.geom_bodyid[geoms]  # (n, 2)
        normal = d.contact.frame[:n, :3]
        dist = d.contact.dist[:n]
        for i in range(n):
            b1, b2 = int(bodies[i, 0]), int(bodies[i, 1])
            if b1 == b2 or (gaps is not None and dist[i] > 0 and gaps.covers(b1, b2)):
                continue
            # the normal points from geom1 to geom2 and the position is midway: each surface is half the
            # (signed) distance away from it
            half = normal[i] * dist[i] / 2
            points = (d.contact.pos[i] - half, d.contact.pos[i] + half)
            out.append(_contact(m, d, touch, (b1, b2), points, float(dist[i]), float(forces[i])))
    for gap in gaps.gaps(m, d) if gaps is not None else ():
        pair = m.geom_bodyid[[gap.geom1, gap.geom2]]
        force = skin_force(m, gap.geom1, gap.geom2, -gap.distance)
        out.append(_contact(m, d, touch, pair, (gap.point1, gap.point2), gap.distance, force))
    return {"contacts": out}


class HandViews:
    """Where each hand is in each eye's picture (``/vision/hands``): pinhole projection of the hand (palm and
    fingers' centre, the palm's half-diagonal as radius) and a ray from the eye for occlusion by the body."""

    def __init__(self, m: mujoco.MjModel, width: int, height: int, fovy_deg: float) -> None:
        self.m, self.width, self.height, self.fovy = m, width, height, fovy_deg
        self.cameras = {eye: m.camera(name).id for eye, name in EYE_CAMERAS.items()}
        self.eye_bodies = {eye: int(m.cam_bodyid[cam]) for eye, cam in self.cameras.items()}
        self.hand_bodies = {hand: {m.body(b).id for b in names} for hand, names in HAND_BODIES.items()}
        self.hand_geoms = {
            hand: [g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in ids] for hand, ids in self.hand_bodies.items()
        }
        palm = {hand: max(geoms, key=lambda g: float(np.prod(m.geom_size[g]))) for hand, geoms in self.hand_geoms.items()}
        self.radius = {hand: float(np.linalg.norm(m.geom_size[g][:2])) for hand, g in palm.items()}
        self._geomid = np.zeros(1, dtype=np.int32)

    def message(self, d: mujoco.MjData) -> dict[str, Any]:
        eyes = {}
        for eye, cam in self.cameras.items():
            position, rotation = d.cam_xpos[cam], d.cam_xmat[cam].reshape(3, 3)
            views = {}
            for hand, geoms in self.hand_geoms.items():
                centre = d.geom_xpos[geoms].mean(axis=0)
                view = hand_in_view(position, rotation, self.fovy, self.width, self.height, centre, self.radius[hand])
                view["occluded"] = bool(view["in_view"]) and self._occluded(d, position, centre, eye, hand)
                views[hand] = view
            eyes[eye] = views
        return {"eyes": eyes}

    def _occluded(self, d: mujoco.MjData, eye_position: np.ndarray, centre: np.ndarray, eye: str, hand: str) -> bool:
        """True when the first geom on the eye → hand-centre ray belongs to another body than that hand."""
        fraction = mujoco.mj_ray(self.m, d, eye_position, centre - eye_position, None, 1, self.eye_bodies[eye], self._geomid)
        if self._geomid[0] < 0 or fraction < 0:
            return False
        return int(self.m.geom_bodyid[self._geomid[0]]) not in self.hand_bodies[hand]


def gl_backend() -> str:
    """The GL backend MuJoCo chose when it was imported: "egl", "osmesa", "glfw", "cgl" or ""."""
    from mujoco.rendering.classic import gl_context

    cls = getattr(gl_context, "GLContext", None)
    return cls.__module__.rsplit(".", 1)[-1] if cls is not None else ""


def rendering_problem() -> str | None:
    """Why offscreen rendering cannot work in this process, or None. GLFW without a display aborts the
    process instead of raising, so it is refused before trying."""
    backend = gl_backend()
    if not backend:
        return "MuJoCo found no OpenGL backend"
    if backend == "glfw" and not os.environ.get("DISPLAY"):
        return "MuJoCo was imported with the GLFW backend and there is no display (MUJOCO_GL was not egl/osmesa)"
    return None


def _plain_scene(scene: mujoco.MjvScene) -> None:
    """Software GL spends most of its time on these effects; the eye images do not need them."""
    for flag in (
        mujoco.mjtRndFlag.mjRND_SHADOW,
        mujoco.mjtRndFlag.mjRND_REFLECTION,
        mujoco.mjtRndFlag.mjRND_SKYBOX,
        mujoco.mjtRndFlag.mjRND_HAZE,
    ):
        scene.flags[flag] = 0


def _rounded(values: np.ndarray) -> list[float]:
    return np.round(np.asarray(values, dtype=np.float64).ravel(), 6).tolist()
