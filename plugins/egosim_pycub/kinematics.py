"""Pinocchio kinematics of pyCub's iCub (`full.urdf`, fixed base) and where the BODY_25 keypoints sit on it.

Frames follow the iCub root convention: x backward, y to the robot's right, z up. Joint keypoints are joint
centres, found once at load time as the least-squares intersection of the joint axes that meet there (shoulder:
pitch/roll/yaw; elbow: shoulder yaw + elbow; wrist: pro-supination/pitch/yaw; hip: pitch/roll/yaw; knee: hip yaw
+ knee; ankle: ankle pitch/roll). Face and foot keypoints are fixed points on the head and foot meshes (chosen
from the mesh bounding boxes; see docs/embodiments/pycub.md). `Neck` and `MidHip` are the shoulder and hip midpoints,
as in the canonical skeleton.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from egosim.keypoints import BODY_25, INDEX

SIDES = ("l", "r")
#: the joints egosim drives, grouped by chain (names as in full.urdf)
CHAINS: dict[str, tuple[str, ...]] = {
    "torso": ("torso_pitch", "torso_roll", "torso_yaw"),
    "head": ("neck_pitch", "neck_roll", "neck_yaw"),
    **{
        f"{s}_arm": tuple(
            f"{s}_{j}"
            for j in (
                "shoulder_pitch",
                "shoulder_roll",
                "shoulder_yaw",
                "elbow",
                "wrist_prosup",
                "wrist_pitch",
                "wrist_yaw",
            )
        )
        for s in SIDES
    },
    **{
        f"{s}_leg": tuple(f"{s}_{j}" for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll"))
        for s in SIDES
    },
}
BODY_JOINTS: tuple[str, ...] = tuple(j for chain in CHAINS.values() for j in chain)
#: joints no BODY_25 keypoint constrains (no hand keypoints): held at their rest angle, not optimised
UNOBSERVED: frozenset[str] = frozenset(f"{s}_wrist_{j}" for s in SIDES for j in ("prosup", "pitch", "yaw"))
EYE_JOINTS = ("eyes_tilt", "l_eye_pan_joint", "r_eye_pan_joint")

#: joint-centre keypoints: (joint the point moves with, joints whose axes meet there)
_CENTRES: dict[str, tuple[str, tuple[str, ...]]] = {}
#: surface keypoints: (joint the point moves with, position in the root frame at the zero pose, metres)
_SURFACE: dict[str, tuple[str, tuple[float, float, float]]] = {}
for _s, _S, _y in (("l", "L", -1.0), ("r", "R", 1.0)):
    _CENTRES[f"{_S}Shoulder"] = ("torso_yaw", (f"{_s}_shoulder_pitch", f"{_s}_shoulder_roll", f"{_s}_shoulder_yaw"))
    _CENTRES[f"{_S}Elbow"] = (f"{_s}_shoulder_yaw", (f"{_s}_shoulder_yaw", f"{_s}_elbow"))
    _CENTRES[f"{_S}Wrist"] = (f"{_s}_wrist_prosup", (f"{_s}_wrist_prosup", f"{_s}_wrist_pitch", f"{_s}_wrist_yaw"))
    _CENTRES[f"{_S}Hip"] = ("universe", (f"{_s}_hip_pitch", f"{_s}_hip_roll", f"{_s}_hip_yaw"))
    _CENTRES[f"{_S}Knee"] = (f"{_s}_hip_yaw", (f"{_s}_hip_yaw", f"{_s}_knee"))
    _CENTRES[f"{_S}Ankle"] = (f"{_s}_knee", (f"{_s}_ankle_pitch", f"{_s}_ankle_roll"))
    # Foot (sole at z = -0.62 m; toes forward = -x): heel 5.5 cm behind the ankle axis, big toe 11 cm in front
    # on the inner side, small toe 10 cm in front on the outer side.
    _SURFACE[f"{_S}Heel"] = (f"{_s}_ankle_roll", (0.055, _y * 0.070, -0.620))
    _SURFACE[f"{_S}BigToe"] = (f"{_s}_ankle_roll", (-0.110, _y * 0.055, -0.620))
    _SURFACE[f"{_S}SmallToe"] = (f"{_s}_ankle_roll", (-0.100, _y * 0.095, -0.620))
    # Face: the eye keypoints are the eyeball centres; ears on the sides of the head at eye height.
    _SURFACE[f"{_S}Eye"] = ("neck_yaw", (-0.0564, _y * 0.034, 0.3468))
    _SURFACE[f"{_S}Ear"] = ("neck_yaw", (0.000, _y * 0.072, 0.340))
_SURFACE["Nose"] = ("neck_yaw", (-0.085, 0.0, 0.320))
_MIDPOINTS = {"Neck": ("torso_yaw", ("LShoulder", "RShoulder")), "MidHip": ("universe", ("LHip", "RHip"))}


def closest_point_to_lines(points: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Least-squares point nearest to the lines p_i + t a_i (their intersection when they meet)."""
    a = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    proj = np.eye(3)[None] - a[:, :, None] * a[:, None, :]
    return np.linalg.solve(proj.sum(0), np.einsum("nij,nj->i", proj, points))


@dataclass
class JointInfo:
    names: tuple[str, ...]
    lower: np.ndarray  # rad
    upper: np.ndarray  # rad
    max_force: np.ndarray
    max_velocity: np.ndarray


class IcubKinematics:
    """Fixed-base Pinocchio model with one frame per BODY_25 keypoint; body joints addressed by name."""

    def __init__(self, urdf: Path) -> None:
        self.model = pin.buildModelFromUrdf(str(urdf))
        self.data = self.model.createData()
        m = self.model
        self.joint_ids = {m.names[j]: j for j in range(m.njoints)}
        missing = [j for j in BODY_JOINTS + EYE_JOINTS if j not in self.joint_ids]
        if missing:
            raise ValueError(f"URDF {urdf} lacks iCub joints {missing}")
        self.q_index = np.array([m.joints[self.joint_ids[j]].idx_q for j in BODY_JOINTS])
        self.v_index = np.array([m.joints[self.joint_ids[j]].idx_v for j in BODY_JOINTS])
        self.joints = JointInfo(
            names=BODY_JOINTS,
            lower=m.lowerPositionLimit[self.q_index].copy(),
            upper=m.upperPositionLimit[self.q_index].copy(),
            max_force=m.effortLimit[self.v_index].copy(),
            max_velocity=m.velocityLimit[self.v_index].copy(),
        )
        #: rest pose: zero clipped into the limits (elbows 15 degrees)
        self.rest = np.clip(np.zeros(len(BODY_JOINTS)), self.joints.lower, self.joints.upper)
        self.q_full = pin.neutral(m)
        self._add_keypoint_frames()

    # -- keypoint frames ------------------------------------------------------------------------------------
    def _axis_line(self, joint: str) -> tuple[np.ndarray, np.ndarray]:
        """World point and direction of a revolute joint's axis at the zero pose."""
        jid = self.joint_ids[joint]
        placement = self.data.oMi[jid]
        # The joint's local Jacobian column gives its axis whatever the Pinocchio joint type (RX, unaligned, ...).
        axis_local = self._local_axis(jid)
        return placement.translation.copy(), placement.rotation @ axis_local

    def _local_axis(self, jid: int) -> np.ndarray:
        if not hasattr(self, "_axis_data"):  # joint Jacobians at the zero pose, computed once
            self._axis_data = self.model.createData()
            pin.computeJointJacobians(self.model, self._axis_data, pin.neutral(self.model))
        idx_v = self.model.joints[jid].idx_v
        jac = pin.getJointJacobian(self.model, self._axis_data, jid, pin.ReferenceFrame.LOCAL)
        return jac[3:, idx_v].copy()

    def _add_keypoint_frames(self) -> None:
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, pin.neutral(m))
        world: dict[str, np.ndarray] = {}
        attach: dict[str, str] = {}
        for name, (joint, axes_of) in _CENTRES.items():
            lines = [self._axis_line(j) for j in axes_of]
            world[name] = closest_point_to_lines(np.array([p for p, _ in lines]), np.array([a for _, a in lines]))
            attach[name] = joint
        for name, (joint, xyz) in _SURFACE.items():
            world[name] = np.array(xyz, dtype=float)
            attach[name] = joint
        for name, (joint, (a, b)) in _MIDPOINTS.items():
            world[name] = 0.5 * (world[a] + world[b])
            attach[name] = joint
        self.keypoint_frames: list[int] = []
        self.keypoint_joint: list[int] = []
        for name in BODY_25:
            jid = self.joint_ids[attach[name]] if attach[name] != "universe" else 0
            local = d.oMi[jid].inverse().act(world[name])
            frame = pin.Frame(f"kp_{name}", jid, pin.SE3(np.eye(3), local), pin.FrameType.OP_FRAME)
            self.keypoint_frames.append(m.addFrame(frame))
            self.keypoint_joint.append(jid)
        self.data = m.createData()
        self.zero_keypoints = world  # root-frame keypoints at the zero pose

    # -- evaluation -----------------------------------------------------------------------------------------
    def full_q(self, q_body: np.ndarray) -> np.ndarray:
        q = self.q_full.copy()
        q[self.q_index] = q_body
        return q

    def keypoints(self, q_body: np.ndarray) -> np.ndarray:
        """(25, 3) keypoints in the root frame."""
        pin.framesForwardKinematics(self.model, self.data, self.full_q(q_body))
        return np.array([self.data.oMf[f].translation for f in self.keypoint_frames])

    def keypoints_and_jacobians(self, q_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(25, 3) root-frame keypoints and (25, 3, J) their position Jacobians w.r.t. the body joints."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, self.full_q(q_body))
        pin.updateFramePlacements(m, d)
        pos = np.empty((len(BODY_25), 3))
        jac = np.empty((len(BODY_25), 3, len(BODY_JOINTS)))
        for k, f in enumerate(self.keypoint_frames):
            pos[k] = d.oMf[f].translation
            jac[k] = pin.getFrameJacobian(m, d, f, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3, self.v_index]
        return pos, jac

    def trajectory_keypoints(self, q_body: np.ndarray, root_rot: np.ndarray, root_pos: np.ndarray) -> np.ndarray:
        """(T, 25, 3) world keypoints for a joint trajectory (T, J) and root poses (T, 3, 3), (T, 3)."""
        out = np.empty((len(q_body), len(BODY_25), 3))
        for t in range(len(q_body)):
            out[t] = self.keypoints(q_body[t]) @ root_rot[t].T + root_pos[t]
        return out

    def axis(self, joint: str) -> np.ndarray:
        """Unit axis of a body joint in the root frame at the zero pose (for the analytic initialiser)."""
        pin.forwardKinematics(self.model, self.data, pin.neutral(self.model))
        jid = self.joint_ids[joint]
        a = self.data.oMi[jid].rotation @ self._local_axis(jid)
        return a / np.linalg.norm(a)

    def index(self, joint: str) -> int:
        return BODY_JOINTS.index(joint)


MIDHIP = INDEX["MidHip"]
