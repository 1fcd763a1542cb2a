"""The `pycub` embodiment: pyCub's iCub retargeted geometrically (Pinocchio) and replayed in PyBullet."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from egosim.errors import InputError
from egosim.keypoints import INDEX
from egosim.plugin import BodyMap, Embodiment, Motion, Progress, Retargeted, StreamSink, no_progress
from scipy.spatial.transform import Rotation

from . import data
from .bodymap import icub_body_map
from .head import NECK, head_report
from .kinematics import BODY_JOINTS, UNOBSERVED, IcubKinematics
from .manifest import MANIFEST
from .retarget import require_placement, retarget_frames, weights_from_options
from .vision import RENDERERS

FIXATE_CHOICES = ("none", "left_hand", "right_hand")


class PyCubEmbodiment(Embodiment):
    manifest = MANIFEST

    def __init__(self, calibration, options: Mapping[str, Any] | None = None) -> None:
        super().__init__(calibration, options)
        o = self.options
        if o["fixate"] not in FIXATE_CHOICES:
            raise InputError(f"pycub option fixate={o['fixate']!r} is not one of {FIXATE_CHOICES}")
        if o["vision_renderer"] not in RENDERERS:
            raise InputError(f"pycub option vision_renderer={o['vision_renderer']!r} is not one of {RENDERERS}")
        if not 0 <= float(o["vision_mesh_mm"]) <= 50:
            raise InputError(f"pycub option vision_mesh_mm must be in [0, 50] mm, got {o['vision_mesh_mm']!r}")
        for key in ("vision_width", "vision_height", "vision_every", "max_iterations", "solver_iterations"):
            if not (isinstance(o[key], int) and o[key] > 0):
                raise InputError(f"pycub option {key} must be a positive integer, got {o[key]!r}")
        if not 0 < float(o["contact_distance"]) <= 0.05:
            raise InputError(f"pycub option contact_distance must be in (0, 0.05] m, got {o['contact_distance']!r}")
        for key in ("head_weight", "clearance_weight"):
            if not (isinstance(o[key], (int, float)) and 0 <= float(o[key]) < 1e6):
                raise InputError(f"pycub option {key} must be a number >= 0, got {o[key]!r}")
        if not 0 <= float(o["limit_margin_deg"]) < 10:
            raise InputError(f"pycub option limit_margin_deg must be in [0, 10), got {o['limit_margin_deg']!r}")
        self.files = data.locate()
        self.kin = IcubKinematics(self.files.urdf)
        self._replayer = None

    # -- retargeting -------------------------------------------------------------------------------------
    def retarget(self, motion: Motion, progress: Progress = no_progress) -> Retargeted:
        o = self.options
        positions = np.asarray(motion.positions, dtype=float)
        valid = require_placement(motion, "pycub")
        weights = weights_from_options(o, clearance=float(o["clearance_weight"]))
        cal = self.calibration
        radii = (float(cal.forearm_radius), float(cal.thigh_radius))
        margin = np.deg2rad(float(o["limit_margin_deg"]))
        traj = retarget_frames(
            self.kin,
            positions,
            valid,
            margin,
            weights,
            max_nfev=int(o["max_iterations"]),
            progress=progress,
            input_radii=radii,
        )
        quat_xyzw = Rotation.from_matrix(traj.root_rot).as_quat()
        root_poses = np.hstack([traj.root_pos, quat_xyzw[:, [3, 0, 1, 2]]])
        scale = _hip_neck_ratio(positions, valid, traj.keypoints)
        lo, hi = self.kin.joints.lower, self.kin.joints.upper
        outside = int(np.sum((traj.joints < lo - 1e-9) | (traj.joints > hi + 1e-9)))
        neck = [BODY_JOINTS.index(j) for j in NECK]
        near = (traj.joints - lo <= margin + 1e-3) | (hi - traj.joints <= margin + 1e-3)  # as `limit_hits` counts
        head = head_report(np.where(valid[..., None], positions, np.nan), traj.keypoints, near[:, neck].any(axis=1))
        details = {
            "method": "analytic (Paden-Kahan subproblems) + bounded least squares on Pinocchio FK (directions, head "
            "orientation from the face, trunk-normalised positions; forearm-thigh clearance)",
            "joints": len(BODY_JOINTS),
            "joints_optimised": len(BODY_JOINTS) - len(UNOBSERVED),
            "limit_margin_deg": float(o["limit_margin_deg"]),
            "frames_with_limit_hits": int(np.count_nonzero(traj.limit_hits)),
            "limit_hit_frames_per_joint": traj.limit_hit_joints,
            "joint_values_outside_limits": outside,
            "analytic_starts": traj.analytic_starts,
            "mean_direction_cost": traj.mean_cost,
            "hip_neck_scale": scale,
            **head,
        }
        return Retargeted(
            keypoints=traj.keypoints,
            joint_names=list(BODY_JOINTS),
            joint_positions=traj.joints,
            root_poses=root_poses,
            limit_hits=traj.limit_hits,
            details=details,
            state={"timestamps": np.asarray(motion.timestamps, float), "fps": float(motion.fps), "scale": scale},
        )

    # -- annotation --------------------------------------------------------------------------------------
    def body_map(self) -> BodyMap:
        """iCub's links cut into TinyTouch's locations (`bodymap`); contacts on /touch/contacts use these names."""
        return icub_body_map()

    def scene(self, retargeted: Retargeted) -> list[dict[str, Any]] | None:
        """The robot's visual meshes in their links' /tf frames (``/scene/body``), from the replayed URDF."""
        if self._replayer is None:
            return None
        from .scene import urdf_entities

        return urdf_entities(self._replayer._urdf_dir / "icub_full_pybullet.urdf", set(self._replayer.tf_links))

    # -- replay ------------------------------------------------------------------------------------------
    def replay(
        self,
        retargeted: Retargeted,
        modalities: Sequence[str],
        sink: StreamSink,
        progress: Progress = no_progress,
    ) -> dict[str, Any]:
        from .replay import Replayer  # PyBullet is imported only when a replay runs

        if self._replayer is None:
            self._replayer = Replayer(self.files, self.kin, self.options)
        return self._replayer.run(retargeted, modalities, sink, progress)

    def close(self) -> None:
        if self._replayer is not None:
            self._replayer.close()
            self._replayer = None


def _hip_neck_ratio(positions: np.ndarray, valid: np.ndarray, robot: np.ndarray) -> float:
    """CONTRACT §4's s = mean‖Neck − MidHip‖ input / robot (reported; the pipeline's metrics recompute it)."""
    n, h = INDEX["Neck"], INDEX["MidHip"]
    both = valid[:, n] & valid[:, h]
    if not both.any():
        return float("nan")
    ref = np.linalg.norm(positions[both, n] - positions[both, h], axis=-1).mean()
    emb = np.linalg.norm(robot[both, n] - robot[both, h], axis=-1).mean()
    return float(ref / emb)
