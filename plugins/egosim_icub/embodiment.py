"""The `icub` embodiment: pyCub's retargeter under the real robot's limits, and the command stream it would send.

Retargeting is the pycub plugin's (`egosim_pycub.retarget.retarget_frames`, one implementation) on pyCub's
kinematics with the joint limits narrowed to the robot's table (`limits`) minus the safety margin. "Replay" runs
the safety layer (`safety.plan_stream`) and records the stream: `/proprioception/icub/commands` (one message per
command, as in commands.jsonl), `/proprioception/icub/joint_states` (the commanded pose per sample) and `/tf` of
the commanded robot. Log times are session time: a clip sample at the session time it plays (a slowed-down clip
has several samples per frame), the approach at 0 and the way home at the session's end; each command carries its
stream time in "t". A job never talks to a robot: only `egosim robot play` (the CLI, on the lab's machine) does.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np
import pinocchio as pin
from egosim.errors import InputError
from egosim.plugin import Embodiment, Motion, Progress, Retargeted, StreamSink, no_progress
from egosim_pycub import data
from egosim_pycub.kinematics import BODY_JOINTS, IcubKinematics, JointInfo
from egosim_pycub.retarget import require_placement, retarget_frames, weights_from_options
from scipy.spatial.transform import Rotation

from .collision import SelfCollision
from .commands import COMMANDS_FILE, COMMANDS_TOPIC, iter_commands, part_columns, to_jsonl
from .limits import BY_NAME, HOME_DEG, limits_fingerprint, limits_table
from .manifest import MANIFEST
from .safety import JointLimits, SafetyConfig, SafetyError, plan_stream, violations

JOINT_STATES_TOPIC = "/proprioception/icub/joint_states"
TF_LINKS = ("root_link", "chest", "head", "l_upper_arm", "l_forearm", "l_hand", "r_upper_arm", "r_forearm", "r_hand",
            "l_upper_leg", "l_lower_leg", "l_foot", "r_upper_leg", "r_lower_leg", "r_foot")  # fmt: skip


def robot_kinematics(files: data.ModelFiles) -> IcubKinematics:
    """pyCub's kinematics with each body joint's range narrowed to the real robot's (the tighter of the two)."""
    kin = IcubKinematics(files.urdf)
    lo = np.array([max(kin.joints.lower[i], np.deg2rad(BY_NAME[n].min_deg)) for i, n in enumerate(BODY_JOINTS)])
    hi = np.array([min(kin.joints.upper[i], np.deg2rad(BY_NAME[n].max_deg)) for i, n in enumerate(BODY_JOINTS)])
    j = kin.joints
    kin.joints = JointInfo(names=j.names, lower=lo, upper=hi, max_force=j.max_force, max_velocity=j.max_velocity)
    kin.rest = np.clip(np.zeros(len(BODY_JOINTS)), lo, hi)
    return kin


@lru_cache(maxsize=2)
def _model(clearance_m: float) -> tuple[data.ModelFiles, IcubKinematics, SelfCollision]:
    files = data.locate()
    kin = robot_kinematics(files)
    return files, kin, SelfCollision(kin, files, clearance_m)


def home_pose(config: SafetyConfig, names: Sequence[str] = BODY_JOINTS) -> np.ndarray:
    """`limits.HOME_DEG` inside the limits minus the margin (degrees)."""
    lim = JointLimits.for_joints(names, config)
    return np.clip(np.array([HOME_DEG.get(n, 0.0) for n in names]), lim.lower, lim.upper)


def safety_config(options: Mapping[str, Any]) -> SafetyConfig:
    """The safety layer's settings from a job's options (the option `limit_margin_deg` is its `margin_deg`)."""
    named = {**options, "margin_deg": options["limit_margin_deg"]} if "limit_margin_deg" in options else options
    config = SafetyConfig(**{k: named[k] for k in SafetyConfig.__dataclass_fields__ if k in named})
    config.validate()
    return config


class IcubEmbodiment(Embodiment):
    manifest = MANIFEST

    def __init__(self, calibration, options: Mapping[str, Any] | None = None) -> None:
        super().__init__(calibration, options)
        o = self.options
        self.safety = safety_config(o)
        if not (isinstance(o["max_iterations"], int) and o["max_iterations"] > 0):
            raise InputError(f"icub option max_iterations must be a positive integer, got {o['max_iterations']!r}")
        self.files, self.kin, self.collision = _model(float(self.safety.clearance_m))

    def retarget(self, motion: Motion, progress: Progress = no_progress) -> Retargeted:
        o = self.options
        positions = np.asarray(motion.positions, dtype=float)
        valid = require_placement(motion, "icub")
        weights = weights_from_options(o)
        margin = np.deg2rad(self.safety.margin_deg)
        traj = retarget_frames(
            self.kin, positions, valid, margin, weights, max_nfev=int(o["max_iterations"]), progress=progress
        )
        quat_xyzw = Rotation.from_matrix(traj.root_rot).as_quat()
        details = {
            "method": "pycub's retargeter (analytic start + bounded least squares) under the real iCub's joint limits",
            "joints": len(BODY_JOINTS),
            "limit_margin_deg": self.safety.margin_deg,
            "frames_with_limit_hits": int(np.count_nonzero(traj.limit_hits)),
            "limit_hit_frames_per_joint": traj.limit_hit_joints,
            "mean_direction_cost": traj.mean_cost,
            "hip_neck_scale": traj.scale,
        }
        return Retargeted(
            keypoints=traj.keypoints,
            joint_names=list(BODY_JOINTS),
            joint_positions=traj.joints,
            root_poses=np.hstack([traj.root_pos, quat_xyzw[:, [3, 0, 1, 2]]]),
            limit_hits=traj.limit_hits,
            details=details,
            state={"fps": float(motion.fps)},
        )

    def plan(self, retargeted: Retargeted, start_deg: np.ndarray | None = None):
        """The safety layer's stream for a retargeted clip; starts from home unless a measured pose is given."""
        clip = np.rad2deg(np.asarray(retargeted.joint_positions, float))
        fps = float(retargeted.state.get("fps", 30.0))
        home = home_pose(self.safety)
        start = home if start_deg is None else start_deg
        try:
            return plan_stream(clip, fps, BODY_JOINTS, self.safety, start, home, self.collision)
        except SafetyError as exc:
            raise InputError(f"icub safety: {exc}") from None

    def replay(
        self,
        retargeted: Retargeted,
        modalities: Sequence[str],
        sink: StreamSink,
        progress: Progress = no_progress,
    ) -> dict[str, Any]:
        t0 = time.perf_counter()
        stream = self.plan(retargeted)
        t_plan = time.perf_counter() - t0
        limits = JointLimits.for_joints(BODY_JOINTS, self.safety)
        broken = violations(stream.positions, stream.dt, limits, home_pose(self.safety))  # it starts at home
        if any(broken.values()):  # the planner's guarantee failed: never hand such a stream to anyone
            raise RuntimeError(f"icub safety layer produced an unsafe stream: {broken}")
        t1 = time.perf_counter()
        self._recorded = "proprioception" in modalities  # /tf too, so the body's geometry has frames
        if self._recorded:
            self._record(stream, sink, progress)
        t_record = time.perf_counter() - t1
        safety = {
            "joints": limits_table(),
            "margin_deg": self.safety.margin_deg,
            "config": self.safety.to_dict(),
            "limits_fingerprint": limits_fingerprint(self.safety.to_dict()),
            "commands_file": COMMANDS_FILE,
            "commands": len(stream.positions) * len({BY_NAME[n].part for n in BODY_JOINTS}),
            "violations": broken,
            "home_deg": dict(zip(BODY_JOINTS, home_pose(self.safety).tolist())),
            **stream.report,
            "plan_seconds": t_plan,
            "record_seconds": t_record,
        }
        return {
            "report_sections": {"safety": safety},
            "artifacts": {COMMANDS_FILE: to_jsonl(stream)},
            "timings": {"safety": t_plan, "record": t_record},
        }

    def scene(self, retargeted: Retargeted) -> list[dict[str, Any]] | None:
        """pyCub's visual meshes of the /tf links (``/scene/body``), vertex-clustered (`egosim_pycub.scene`)."""
        if not getattr(self, "_recorded", False):
            return None
        import shutil
        import tempfile
        from pathlib import Path

        from egosim_pycub.scene import urdf_entities

        folder = Path(tempfile.mkdtemp(prefix="egosim_icub_scene_"))
        try:
            return urdf_entities(data.write_pybullet_urdf(self.files, folder, visual_cell=0.005), set(TF_LINKS))
        finally:
            shutil.rmtree(folder, ignore_errors=True)

    def _record(self, stream, sink: StreamSink, progress: Progress) -> None:
        m = self.kin.model
        d = m.createData()
        frames = [m.getFrameId(link) for link in TF_LINKS]
        n = len(stream.positions)
        # Log times are session time (CONTRACT §7): the clip's samples at the session time they play, the approach
        # at the start and the way home at the end; every message keeps its stream time in "t".
        end = float(np.nanmax(stream.clip_time)) if np.isfinite(stream.clip_time).any() else 0.0
        log_s = np.where(stream.phases == 0, 0.0, np.where(stream.phases == 2, end, np.nan_to_num(stream.clip_time)))
        log_ns = np.round(log_s * 1e9).astype(np.int64)
        parts = len(part_columns(stream.names))
        for k, command in enumerate(iter_commands(stream)):
            sink.write_json(COMMANDS_TOPIC, int(log_ns[k // parts]), command, "egosim.icub.Command")
        trans = np.empty((n, len(frames), 3))
        rots = np.empty((n, len(frames), 3, 3))
        for k, row in enumerate(stream.positions):
            pin.forwardKinematics(m, d, self.kin.full_q(np.deg2rad(row)))
            for i, f in enumerate(frames):
                placement = pin.updateFramePlacement(m, d, f)
                trans[k, i], rots[k, i] = placement.translation, placement.rotation
        quat = Rotation.from_matrix(rots.reshape(-1, 3, 3)).as_quat().reshape(n, len(frames), 4)[..., [3, 0, 1, 2]]
        parents, links, names = ["world"] * len(TF_LINKS), list(TF_LINKS), list(BODY_JOINTS)
        for k, row in enumerate(stream.positions):
            sink.write_joint_states(JOINT_STATES_TOPIC, int(log_ns[k]), names, row)
            sink.write_transforms(int(log_ns[k]), parents, links, trans[k], quat[k])
            if k % 500 == 0:
                progress(k / n, f"recording sample {k}/{n}")
