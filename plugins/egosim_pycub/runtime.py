"""The `pycub` embodiment: pyCub's iCub retargeted geometrically (Pinocchio) and replayed in PyBullet."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from egosim.keypoints import INDEX
from egosim.plugin import BodyMap, Embodiment, Motion, Progress, Retargeted, StreamSink, no_progress
from scipy.spatial.transform import Rotation

from . import data
from .bodymap import icub_body_map
from .head import NECK, head_report
from .kinematics import BODY_JOINTS, UNOBSERVED, IcubKinematics
from .manifest import MANIFEST
from .retarget import require_placement, retarget_frames, weights_from_options


class PyCubEmbodiment(Embodiment):
    manifest = MANIFEST

    def __init__(self, calibration, options: Mapping[str, Any] | None = None) -> None:
        super().__init__(calibration, options)  # options checked against the manifest's declarations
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
