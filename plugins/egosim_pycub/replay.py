"""PyBullet (DIRECT) replay of a retargeted iCub trajectory: position control at the session rate, skin, eyes, IMU.

The base follows the retargeted root pose kinematically (reset every frame; pyCub's robot is fixed-base too);
every movable joint is position-controlled towards its target with the URDF's force limits (eyes at 0 or
fixating; the fingers are rigid at 0, see `data.pybullet_urdf_text`). Each session frame runs `physics_hz / fps`
physics steps, then the sensors are read. With touch it also writes `/touch/contacts` (`contacts`) and, with touch or vision, `/vision/hands`
(`vision.HandViews`) for behaviour annotation; the links are labelled by `bodymap`. The floor is by default the shared
crib mattress, with the root lifted per frame so the posed robot rests on it (`mattress`).
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pybullet as pb
from egosim.keypoints import BODY_25
from egosim.plausibility import still_frames
from egosim.plugin import CONTACTS_TOPIC, HAND_VIEW_TOPIC, Progress, Retargeted, StreamSink
from egosim.world import DEFAULT_WORLD, World, body_yaw, place_world
from scipy.spatial.transform import Rotation

from . import data
from .contacts import ContactFinder
from .kinematics import BODY_JOINTS, EYE_JOINTS, IcubKinematics
from .mattress import UndersideSampler, link_loads, rest_on_mattress, robot_weight
from .skin import Skin
from .vision import (
    EyeCameras,
    FrustumCuller,
    HandViews,
    MujocoEyes,
    anaglyph,
    load_renderer,
    pybullet_world,
    visual_boxes,
)

FIXATE_LINK = {"left_hand": "l_hand", "right_hand": "r_hand"}
_SKIP_TF = ("thumb", "index", "middle", "ring", "little", "_dh_frame")
GRAVITY = np.array([0.0, 0.0, -9.81])


class Replayer:
    """One PyBullet DIRECT client with the iCub loaded; `run` replays one retargeted trajectory."""

    def __init__(self, files: data.ModelFiles, kin: IcubKinematics, options: Mapping[str, Any]) -> None:
        self.files, self.kin, self.options = files, kin, dict(options)
        self.client = pb.connect(pb.DIRECT)
        # The EGL plugin only draws bodies loaded after it, so it is loaded first (TinyRenderer needs nothing).
        self._renderer = load_renderer(pb, self.client, str(self.options.get("vision_renderer", "tiny")))
        # Visual meshes only feed the eye cameras: vertex-clustered copies render ~3x faster (see `meshes`).
        visual_cell = self._visual_cell = float(self.options.get("vision_mesh_mm", 0.0)) / 1000.0
        # The fingers are held at 0 (nothing observes them): rigid, they leave the dynamics 35 instead of 75 DOF.
        self._urdf_dir = data.write_pybullet_urdf(files, visual_cell=visual_cell, rigid_fingers=True).parent
        self.robot = pb.loadURDF(
            str(self._urdf_dir / "icub_full_pybullet.urdf"), useFixedBase=True, physicsClientId=self.client
        )
        pb.setGravity(*GRAVITY, physicsClientId=self.client)
        self.link_index = {"root_link": -1}
        self.joint_index: dict[str, int] = {}
        self.movable: list[int] = []
        self.max_force: list[float] = []
        self.limits: dict[str, tuple[float, float]] = {}
        for i in range(pb.getNumJoints(self.robot, physicsClientId=self.client)):
            info = pb.getJointInfo(self.robot, i, physicsClientId=self.client)
            name, link = info[1].decode(), info[12].decode()
            self.link_index[link] = i
            self.joint_index[name] = i
            if info[2] != pb.JOINT_FIXED:
                self.movable.append(i)
                self.max_force.append(float(info[10]))
                self.limits[name] = (float(info[8]), float(info[9]))
        self.body_ids = [self.joint_index[j] for j in BODY_JOINTS]
        self.tf_links = [n for n in self.link_index if not any(s in n for s in _SKIP_TF)]
        self.floor: int | None = None
        self._world_bodies: list[int] = []  # the eyes' world for TinyRenderer / EGL (visual-only bodies)
        self._sampler: UndersideSampler | None = None  # the robot's underside on the mattress, built on first use
        # the eyes render only the links whose visual box reaches their view (`vision.FrustumCuller`)
        self.culler = FrustumCuller(
            pb, self.client, self.robot, *visual_boxes(self._urdf_dir / "icub_full_pybullet.urdf", self.link_index)
        )
        self.contacts = ContactFinder(
            pb, self.client, self.robot, self.link_index, float(self.options["contact_distance"])
        )
        self._scene: MujocoEyes | None = None  # the eyes' MuJoCo scene ("mujoco" renderer), built on first use
        self._scene_warning: str | None = None

    def _eye_scene(self, width: int, height: int, fov_deg: float, world: World | None = None) -> MujocoEyes | None:
        """The MuJoCo eye scene for the "mujoco" renderer (None: another renderer, or MuJoCo could not render,
        then TinyRenderer draws and the report says why), with `world` around the robot (rebuilt when it moves)."""
        if str(self.options.get("vision_renderer", "mujoco")) != "mujoco" or self._scene_warning is not None:
            return None
        scene = self._scene
        key = (width, height, fov_deg, _world_key(world))
        if scene is not None and (scene.width, scene.height, scene.fov_deg, _world_key(scene.world)) == key:
            return scene
        if scene is not None:
            scene.close()
        self._scene = None
        try:
            # written again first: MuJoCo reads the meshes now, and the process-wide simplified copies the URDF
            # names may have been removed since the robot was loaded (they are made again then)
            data.write_pybullet_urdf(self.files, self._urdf_dir, visual_cell=self._visual_cell, rigid_fingers=True)
            self._scene = MujocoEyes(self._urdf_dir / "icub_full_pybullet.urdf", self.culler.links, self.link_index,
                                     self.robot, width, height, fov_deg, world)  # fmt: skip
        except Exception as exc:  # no OpenGL for MuJoCo here (or it refused the meshes): TinyRenderer instead
            self._scene_warning = f"MuJoCo eye renderer unavailable ({type(exc).__name__}: {exc}); used TinyRenderer"
        return self._scene

    # -- scene ---------------------------------------------------------------------------------------------
    def _add_floor(self, height: float) -> int:
        c = self.client
        half = [5.0, 5.0, 0.01]
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=c)
        visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.55, 0.55, 0.6, 1], physicsClientId=c)
        return pb.createMultiBody(0, shape, visual, [0, 0, height - half[2]], physicsClientId=c)

    def _floor_height(self, retargeted: Retargeted) -> float:
        """Where the floor goes: the 5th percentile over frames of the robot's lowest surface point.

        The robot is bigger than the infant (it cannot be resized) but stands on the infant's hips, so the floor
        under the input would cut through it; instead it touches the robot's lowest mesh point in most frames.
        """
        if self.options["floor_height_m"] is not None:
            return float(self.options["floor_height_m"])
        c = self.client
        n = len(retargeted.joint_positions)
        probe_z = float(np.nanmin(retargeted.keypoints[..., 2])) - 2.0
        probe = self._add_floor(probe_z)
        lowest = []
        for t in np.unique(np.linspace(0, n - 1, min(n, 60)).round().astype(int)):
            self._set_pose(retargeted.root_poses[t], retargeted.joint_positions[t])
            points = pb.getClosestPoints(self.robot, probe, distance=10.0, physicsClientId=c)
            if points:
                lowest.append(min(p[5][2] for p in points))
        pb.removeBody(probe, physicsClientId=c)
        if not lowest:
            return float(np.nanmin(retargeted.keypoints[..., 2]))
        return float(np.percentile(lowest, 5) - 0.002)

    def _rest_on_mattress(self, retargeted: Retargeted, fps: float):
        """(Resting, sampler): the mattress placed from the motion (or at `floor_height_m`) and each frame's lift."""
        if self._sampler is None:  # reads the collision meshes once (~1 s)
            self._sampler = UndersideSampler(pb, self.client, self.robot, self._urdf_dir / "icub_full_pybullet.urdf",
                                             self.link_index)  # fmt: skip
        given = self.options["floor_height_m"]

        def pose(t: int) -> None:
            self._set_pose(retargeted.root_poses[t], retargeted.joint_positions[t])

        resting = rest_on_mattress(pose, self._sampler, len(retargeted.joint_positions), fps,
                                   still_frames(retargeted.keypoints, BODY_25, fps),
                                   None if given is None else float(given))  # fmt: skip
        return resting, self._sampler

    def _world(self, retargeted: Retargeted, top: float | None, roots: np.ndarray) -> World | None:
        """The world the eyes see (egosim.world, option `world`) on the support's top `top` (None: no floor, no
        world), around the root's path; the mobile above the highest the robot's nose gets (+ 10 cm)."""
        name = str(self.options.get("world", DEFAULT_WORLD))
        if top is None or name == "none":
            return None
        lift = (roots[:, 2] - retargeted.root_poses[:, 2])[:, None]  # the rest on the mattress lifts the root
        kp = retargeted.keypoints
        hips, heads = kp[:, BODY_25.index("MidHip")].copy(), kp[:, BODY_25.index("Nose")].copy()
        hips[:, 2:] += lift
        heads[:, 2:] += lift
        z = heads[:, 2][np.isfinite(heads[:, 2])]
        return place_world(name, float(top), roots[:, :2], head_top_z=float(z.max()) + 0.10 if len(z) else None,
                           yaw_rad=body_yaw(hips, heads))  # fmt: skip

    def _set_pose(self, root: np.ndarray, q: np.ndarray, eyes: np.ndarray | None = None) -> None:
        c = self.client
        pb.resetBasePositionAndOrientation(
            self.robot, root[:3].tolist(), root[[4, 5, 6, 3]].tolist(), physicsClientId=c
        )
        for jid, value in zip(self.body_ids, q):
            pb.resetJointState(self.robot, jid, float(value), physicsClientId=c)
        if eyes is not None:
            for name, value in zip(EYE_JOINTS, eyes):
                pb.resetJointState(self.robot, self.joint_index[name], float(value), physicsClientId=c)

    def _targets(self, q: np.ndarray) -> list[float]:
        target = dict.fromkeys(self.movable, 0.0)
        for jid, value in zip(self.body_ids, q):
            target[jid] = float(value)
        for name in EYE_JOINTS:  # eyes hold whatever fixation (or zero) set them to
            jid = self.joint_index[name]
            target[jid] = pb.getJointState(self.robot, jid, physicsClientId=self.client)[0]
        return [target[j] for j in self.movable]

    # -- replay --------------------------------------------------------------------------------------------
    def run(
        self, retargeted: Retargeted, modalities: Sequence[str], sink: StreamSink, progress: Progress
    ) -> dict[str, Any]:
        o, c = self.options, self.client
        ts = np.asarray(retargeted.state.get("timestamps"), dtype=float)
        fps = float(retargeted.state.get("fps", 30.0))
        q_traj = retargeted.joint_positions
        roots = retargeted.root_poses
        n = len(q_traj)
        if ts.shape != (n,):
            ts = np.arange(n) / fps
        substeps = max(1, int(round(float(o["physics_hz"]) / fps)))
        pb.setTimeStep(1.0 / (fps * substeps), physicsClientId=c)
        pb.setPhysicsEngineParameter(numSolverIterations=int(o["solver_iterations"]), physicsClientId=c)
        want = set(modalities)
        floor_h = None
        resting = sampler = None
        t_support = 0.0
        if self.floor is not None:
            pb.removeBody(self.floor, physicsClientId=c)
            self.floor = None
        while self._world_bodies:  # the last replay's world for TinyRenderer / EGL
            pb.removeBody(self._world_bodies.pop(), physicsClientId=c)
        if o["floor"] and o["mattress"]:
            t6 = time.perf_counter()
            resting, sampler = self._rest_on_mattress(retargeted, fps)
            t_support = time.perf_counter() - t6
            floor_h = resting.height
            roots = roots.copy()
            roots[:, 2] += resting.lift
            self.floor = self._add_floor(floor_h)
            # the mattress is modelled (`mattress`), and the base is kinematic: no solver contact with the floor
            for link in [-1, *range(pb.getNumJoints(self.robot, physicsClientId=c))]:
                pb.setCollisionFilterPair(self.robot, self.floor, link, -1, 0, physicsClientId=c)
        elif o["floor"]:
            floor_h = self._floor_height(retargeted)
            self.floor = self._add_floor(floor_h)
        weight = robot_weight(pb, c, self.robot)
        still = still_frames(retargeted.keypoints, BODY_25, fps)
        support = np.full(n, np.nan)  # mattress load / weight per frame where it was measured
        self._set_pose(roots[0], q_traj[0], eyes=np.zeros(len(EYE_JOINTS)))
        skin = None
        if "touch" in want:
            skin = Skin(pb, c, self.robot, self.link_index, self.files.skin_clouds, float(o["skin_radius"]),
                        bool(o["self_touch_only"]), other_bodies=(self.floor,) if self.floor is not None else (),
                        surface=(self.floor, floor_h) if self.floor is not None else None)  # fmt: skip
        cams = scene = world = None
        if want & {"vision", "touch"} or o["fixate"] != "none":  # touch too: hand regard needs the eyes' poses
            if "vision" in want or o["fixate"] != "none":
                world = self._world(retargeted, floor_h, roots)
                scene = self._eye_scene(int(o["vision_width"]), int(o["vision_height"]), float(o["vision_fov_deg"]),
                                        world)  # fmt: skip
            if scene is not None:
                scene.set_floor(self.floor, floor_h)
            elif world is not None and "vision" in want:  # TinyRenderer / EGL: the world as visual-only bodies
                self._world_bodies = pybullet_world(pb, c, world, self._urdf_dir)
            cams = EyeCameras(pb, c, self.robot, self.link_index, self.joint_index, int(o["vision_width"]),
                              int(o["vision_height"]), float(o["vision_fov_deg"]), self.limits,
                              renderer=self._renderer[0], culler=self.culler, scene=scene)  # fmt: skip
        hand_views = (
            HandViews(pb, c, self.robot, self.link_index, cams)
            if cams is not None and want & {"vision", "touch"}
            else None
        )
        fix_link = FIXATE_LINK.get(o["fixate"])
        anaglyph_at = int(o["anaglyph_frame"]) if int(o["anaglyph_frame"]) >= 0 else n // 2
        anaglyph_at = min(anaglyph_at, n - 1)
        slices = skin.part_slices() if skin else {}
        gains = [float(o["position_gain"])] * len(self.movable)
        stats = {"tracking_error_deg": [], "touch_frames": 0, "active_taxels_max": 0, "hand_visible_frames": 0}
        touch_parts: dict[str, int] = {}
        head_poses = []
        t_sim = t_skin = t_vis = t_contacts = t_hands = 0.0
        contact_frames = 0
        for t in range(n):
            t_ns = int(round(ts[t] * 1e9))
            t0 = time.perf_counter()
            pb.resetBasePositionAndOrientation(
                self.robot, roots[t, :3].tolist(), roots[t, [4, 5, 6, 3]].tolist(), physicsClientId=c
            )
            if cams is not None and fix_link is not None:
                hand = np.array(
                    pb.getLinkState(
                        self.robot, self.link_index[fix_link], computeForwardKinematics=1, physicsClientId=c
                    )[0]
                )
                cams.fixate(hand)
            pb.setJointMotorControlArray(self.robot, self.movable, pb.POSITION_CONTROL, targetPositions=self._targets(q_traj[t]),
                                         forces=self.max_force, positionGains=gains, physicsClientId=c)  # fmt: skip
            for _ in range(substeps):
                pb.stepSimulation(physicsClientId=c)
            t1 = time.perf_counter()
            t_sim += t1 - t0
            states = pb.getJointStates(self.robot, self.body_ids, physicsClientId=c)
            pos = np.array([s[0] for s in states])
            stats["tracking_error_deg"].append(float(np.degrees(np.abs(pos - q_traj[t])).mean()))
            link_states = pb.getLinkStates(self.robot, [self.link_index[k] for k in self.tf_links[1:]],
                                           computeForwardKinematics=1, physicsClientId=c)  # fmt: skip
            base = pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)
            trans = np.array([base[0]] + [s[4] for s in link_states])
            quat_xyzw = np.array([base[1]] + [s[5] for s in link_states])
            sink.write_transforms(
                t_ns, ["world"] * len(self.tf_links), self.tf_links, trans, quat_xyzw[:, [3, 0, 1, 2]]
            )
            head_poses.append((trans[self.tf_links.index("head")], quat_xyzw[self.tf_links.index("head")]))
            mattress_forces = None
            if sampler is not None and (skin is not None or still[t]):
                t6 = time.perf_counter()
                load, mattress_forces = link_loads(sampler.underside(), floor_h)
                support[t] = load.force_n / weight
                t_support += time.perf_counter() - t6
            if "proprioception" in want:
                vel = np.array([s[1] for s in states])
                torque = np.array([s[3] for s in states])
                sink.write_joint_states("/proprioception/joints", t_ns, list(BODY_JOINTS), pos, vel, torque)
                lo = np.array([self.limits[j][0] for j in BODY_JOINTS])
                hi = np.array([self.limits[j][1] for j in BODY_JOINTS])
                margin = np.minimum(pos - lo, hi - pos)
                sink.write_json(
                    "/proprioception/limit_margin",
                    t_ns,
                    {"name": list(BODY_JOINTS), "margin_rad": margin.round(5).tolist()},
                )
            if skin is not None:
                t2 = time.perf_counter()
                act = skin.compute()
                t_skin += time.perf_counter() - t2
                totals, active = {}, {}
                for link, sl in slices.items():
                    part = act[sl]
                    ids = np.flatnonzero(part)
                    totals[link] = round(float(part.sum()), 4)
                    if len(ids):
                        active[link] = {"ids": ids.tolist(), "values": part[ids].round(3).tolist()}
                        touch_parts[link] = touch_parts.get(link, 0) + 1
                n_active = int(np.count_nonzero(act))
                stats["touch_frames"] += n_active > 0
                stats["active_taxels_max"] = max(stats["active_taxels_max"], n_active)
                sink.write_json("/touch/taxels", t_ns, {"totals": totals, "active": active, "n_active": n_active})
                t4 = time.perf_counter()
                contacts = self.contacts.compute(skin, self.floor, floor_forces=mattress_forces)
                t_contacts += time.perf_counter() - t4
                contact_frames += bool(contacts)
                sink.write_json(CONTACTS_TOPIC, t_ns, {"contacts": contacts})
            if hand_views is not None:
                t5 = time.perf_counter()
                sink.write_json(HAND_VIEW_TOPIC, t_ns, hand_views.compute())
                t_hands += time.perf_counter() - t5
            if cams is not None and "vision" in want and (t % int(o["vision_every"]) == 0 or t == anaglyph_at):
                t3 = time.perf_counter()
                # the segmentation mask only counts the frames that show the fixated hand
                left, right = cams.render(0, fix_link is not None), cams.render(1)
                t_vis += time.perf_counter() - t3
                if fix_link is not None:
                    left, seg_l = left
                    hand_id = self.robot + ((self.link_index[fix_link] + 1) << 24)
                    stats["hand_visible_frames"] += bool(np.any(seg_l == hand_id))
                sink.write_image("/vision/left", t_ns, left, "l_eye_pupil")
                sink.write_image("/vision/right", t_ns, right, "r_eye_pupil")
                if t == anaglyph_at:
                    sink.write_image("/vision/anaglyph", t_ns, anaglyph(left, right), "head")
            if t % 25 == 0 or t == n - 1:
                progress((t + 1) / n, f"replaying frame {t + 1}/{n}")
        if "vestibular" in want:
            self._write_imu(sink, ts, head_poses)
        tracking = np.array(stats["tracking_error_deg"])
        measured = still & np.isfinite(support)
        details: dict[str, Any] = {
            "physics_substeps": substeps,
            "solver_iterations": int(o["solver_iterations"]),
            "floor_height_m": floor_h,
            "tracking_error_deg_mean": float(tracking.mean()) if n else 0.0,
            "tracking_error_deg_max": float(tracking.max()) if n else 0.0,
            "simulation_seconds": round(t_sim, 3),
            # parts of the report's "replay" step
            "timings": {
                "simulation": round(t_sim, 4),
                **({"touch": round(t_skin, 4), "contacts": round(t_contacts, 4)} if skin is not None else {}),
                **({"hand_view": round(t_hands, 4)} if hand_views is not None else {}),
                **({"vision": round(t_vis, 4)} if cams is not None and "vision" in want else {}),
                **({"support": round(t_support, 4)} if sampler is not None else {}),
            },
            "plausibility": {
                "helper_force_bw": 0.0,  # a kinematic replay: the base follows the retargeted root
                "support_fraction": float(np.median(support[measured])) if measured.any() else None,
            },
        }
        if resting is not None:
            details["support"] = {
                "surface": "crib mattress (egosim.support)", "placement": resting.method,
                "placed_from_frames": resting.rest_frames, "frames_on_mattress": resting.frames_on,
                "lift_mm_median": round(float(np.median(resting.lift)) * 1000, 2),
                "robot_weight_n": round(weight, 2), "still_frames": int(still.sum()),
                "support_fraction_all_frames": float(np.nanmedian(support)) if np.isfinite(support).any() else None,
            }  # fmt: skip
        if skin is not None:
            details.update({
                "taxels": skin.n_taxels, "touch_frames": int(stats["touch_frames"]),
                "active_taxels_max": int(stats["active_taxels_max"]), "touch_frames_per_part": touch_parts,
                "skin_seconds": round(t_skin, 3), "self_touch_only": bool(o["self_touch_only"]),
                "contact_frames": contact_frames, "contact_distance_m": float(o["contact_distance"]),
            })  # fmt: skip
        if cams is not None and "vision" in want:
            renderer_name = "mujoco" if scene is not None else "egl" if self._renderer[1] is not None else "tiny"
            details.update(
                {
                    "vision_resolution": [int(o["vision_width"]), int(o["vision_height"])],
                    "vision_seconds": round(t_vis, 3),
                    "vision_renderer": renderer_name,
                    "vision_mesh_mm": float(o["vision_mesh_mm"]),
                    "world": world.summary() if world is not None else {"world": "none"},
                }
            )
            if self._renderer[2] or self._scene_warning:
                details["vision_renderer_warning"] = self._renderer[2] or self._scene_warning
            if fix_link is not None:
                details["hand_visible_frames"] = int(stats["hand_visible_frames"])
        return details

    def _write_imu(self, sink: StreamSink, ts: np.ndarray, head_poses: list) -> None:
        """Head IMU from the head link's trajectory: specific force and angular rate in the head frame."""
        pos = np.array([p for p, _ in head_poses])
        rot = Rotation.from_quat(np.array([q for _, q in head_poses]))
        n = len(pos)
        dt = np.gradient(ts) if n > 1 else np.ones(n)
        vel = np.gradient(pos, ts, axis=0) if n > 2 else np.zeros_like(pos)
        acc = np.gradient(vel, ts, axis=0) if n > 2 else np.zeros_like(pos)
        gyro = np.zeros((n, 3))
        if n > 1:
            rel = (rot[:-1].inv() * rot[1:]).as_rotvec() / dt[:-1, None]
            gyro[:-1], gyro[-1] = rel, rel[-1]
        specific = rot.inv().apply(acc - GRAVITY)
        for t in range(n):
            sink.write_json("/vestibular/imu", int(round(ts[t] * 1e9)), {
                "frame_id": "head", "linear_acceleration": specific[t].round(5).tolist(),
                "angular_velocity": gyro[t].round(5).tolist(),
            })  # fmt: skip

    def close(self) -> None:
        if self._scene is not None:
            self._scene.close()
            self._scene = None
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None
        shutil.rmtree(self._urdf_dir, ignore_errors=True)


def _world_key(world: World | None) -> tuple | None:
    """What identifies a placed world (its geoms follow from these)."""
    if world is None:
        return None
    return (world.kind, tuple((g.name, g.pos) for g in world.geoms))
