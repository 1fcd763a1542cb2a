"""The stick figure: forward kinematics over a BODY_25 bone tree with one fixed length per bone."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from egosim.plugin import (
    BodyMap,
    Bound,
    Embodiment,
    Motion,
    Progress,
    Retargeted,
    StreamSink,
    SurfaceLabel,
    no_progress,
)

from egosim_example_stick.manifest import MANIFEST

#: child -> parent, in an order where every parent comes before its children; MidHip is the root
BONES: dict[str, str] = {
    "Neck": "MidHip", "Nose": "Neck", "REye": "Nose", "LEye": "Nose", "REar": "REye", "LEar": "LEye",
    "RShoulder": "Neck", "RElbow": "RShoulder", "RWrist": "RElbow",
    "LShoulder": "Neck", "LElbow": "LShoulder", "LWrist": "LElbow",
    "RHip": "MidHip", "RKnee": "RHip", "RAnkle": "RKnee", "RBigToe": "RAnkle", "RSmallToe": "RAnkle", "RHeel": "RAnkle",
    "LHip": "MidHip", "LKnee": "LHip", "LAnkle": "LKnee", "LBigToe": "LAnkle", "LSmallToe": "LAnkle", "LHeel": "LAnkle",
}
GRAVITY = np.array([0.0, 0.0, 9.81])


def _fill(values: np.ndarray, valid: np.ndarray, default: np.ndarray) -> np.ndarray:
    """Carry the last valid row forward (and the first one backward); `default` if none is valid."""
    if not valid.any():
        return np.broadcast_to(default, values.shape).copy()
    index = np.where(valid, np.arange(len(values)), 0)
    np.maximum.accumulate(index, out=index)
    first = int(np.argmax(valid))
    index[: first] = first
    return values[index]


def _segments(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges where `mask` is true."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _quat_z_to(direction: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz quaternions rotating +z onto each unit direction (N, 3)."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, direction)
    w = 1.0 + direction @ z
    quat = np.concatenate([w[:, None], axis], axis=1)
    flipped = w < 1e-9  # pointing straight down: rotate half a turn about x
    quat[flipped] = [0.0, 1.0, 0.0, 0.0]
    return quat / np.linalg.norm(quat, axis=1, keepdims=True)


class StickFigure(Embodiment):
    manifest = MANIFEST

    def body_map(self) -> BodyMap:
        """The bones labelled with TinyTouch's locations (API version 2; the stick has no touch of its own).

        A body is a bone's /tf frame ``stick/<child>``: origin at the child keypoint, +z along the bone, so a bone
        of length L spans z in [-L, 0]; ``stick/MidHip`` is the root (y = the body's left). A bone is cut at
        fractions of this infant's calibrated lengths, counted from its child end; the first label that holds wins.
        """
        c, k = self.calibration, float(self.options["bone_scale"])
        face = 0.8 * c.eye_distance  # nose-to-eye bone: the stick's lower face (it has no mouth)
        left = Bound((0.0, 1.0, 0.0), lower=0.0)
        labels = [SurfaceLabel("stick/MidHip", "5L", (left,)), SurfaceLabel("stick/MidHip", "5R")]
        for S in "LR":
            cuts = {  # bone: [(number, the length next to the bone's child end it covers; None: the rest)]
                "Eye": [("17", face / 3), ("13", 2 * face / 3), ("11", None)],
                "Ear": [("16", None)],
                "Shoulder": [("6", None)],
                "Elbow": [("9", 0.3 * c.upper_arm), ("10", None)],
                "Wrist": [("7", 0.15 * c.forearm), ("8", 0.7 * c.forearm), ("9", None)],
                "Hip": [("4", None)],
                "Knee": [("3", 0.4 * c.thigh), ("4", None)],
                "Ankle": [("2", 0.6 * c.shank), ("3", None)],
                **{toe: [("1", None)] for toe in ("Heel", "BigToe", "SmallToe")},
            }
            for bone, pieces in cuts.items():
                for number, near in pieces:
                    bounds = () if near is None else (Bound((0.0, 0.0, 1.0), lower=-near * k),)
                    labels.append(SurfaceLabel(f"stick/{S}{bone}", number + S, bounds))
        limbs = {f"{S}H": (f"stick/{S}Wrist",) for S in "LR"}  # no hand bones: the forearm's end is the hand
        limbs |= {f"{S}F": tuple(f"stick/{S}{toe}" for toe in ("Heel", "BigToe", "SmallToe")) for S in "LR"}
        return BodyMap(tuple(labels), limbs)

    def retarget(self, motion: Motion, progress: Progress = no_progress) -> Retargeted:
        names = list(motion.names)
        index = {n: i for i, n in enumerate(names)}
        positions = np.where((motion.confidence > motion.min_confidence)[..., None], motion.positions, np.nan)
        T = positions.shape[0]
        root = positions[:, index["MidHip"]]
        root_valid = np.isfinite(root).all(axis=1)
        root = _fill(root, root_valid, np.zeros(3))
        out = np.full_like(positions, np.nan)
        out[:, index["MidHip"]] = root
        lengths: dict[str, float] = {}
        angles = []
        for k, (child, parent) in enumerate(BONES.items()):
            vec = positions[:, index[child]] - positions[:, index[parent]]
            norm = np.linalg.norm(vec, axis=1)
            valid = np.isfinite(norm) & (norm > 1e-6)
            length = float(np.median(norm[valid])) if valid.any() else 0.0
            lengths[child] = length * float(self.options["bone_scale"])
            unit = np.divide(vec, norm[:, None], out=np.zeros_like(vec), where=valid[:, None])
            unit = _fill(unit, valid, np.array([0.0, 0.0, 1.0]))
            out[:, index[child]] = out[:, index[parent]] + lengths[child] * unit
            angles.append(np.arctan2(unit[:, 1], unit[:, 0]))
            angles.append(np.arcsin(np.clip(unit[:, 2], -1.0, 1.0)))
            progress((k + 1) / len(BONES), "posing segments")
        hips = out[:, index["LHip"]] - out[:, index["RHip"]]
        yaw = np.arctan2(hips[:, 1], hips[:, 0]) - np.pi / 2  # facing perpendicular to the hip line
        root_poses = np.zeros((T, 7))
        root_poses[:, :3] = root
        root_poses[:, 3] = np.cos(yaw / 2)
        root_poses[:, 6] = np.sin(yaw / 2)
        joint_names = [f"{child}_{axis}" for child in BONES for axis in ("azimuth", "elevation")]
        return Retargeted(
            keypoints=out,
            joint_names=joint_names,
            joint_positions=np.stack(angles, axis=1),
            root_poses=root_poses,
            limit_hits=np.zeros(T, dtype=int),
            details={"bone_lengths_m": {k: round(v, 5) for k, v in lengths.items()}},
            state={"names": names, "timestamps": np.asarray(motion.timestamps, dtype=float)},
        )

    def replay(
        self, retargeted: Retargeted, modalities: Sequence[str], sink: StreamSink, progress: Progress = no_progress
    ) -> dict[str, Any]:
        names = retargeted.state["names"]
        index = {n: i for i, n in enumerate(names)}
        points = retargeted.keypoints
        T = points.shape[0]
        t_s = retargeted.state["timestamps"]
        children = list(BONES)
        bone_dirs = np.stack([points[:, index[c]] - points[:, index[p]] for c, p in BONES.items()], axis=1)
        bone_dirs /= np.maximum(np.linalg.norm(bone_dirs, axis=2, keepdims=True), 1e-9)
        dt = np.gradient(t_s) if T > 1 else np.ones(T)
        joint_vel = np.gradient(retargeted.joint_positions, t_s, axis=0) if T > 1 else np.zeros_like(retargeted.joint_positions)
        head = points[:, index["Nose"]]
        accel = (np.gradient(np.gradient(head, t_s, axis=0), t_s, axis=0) if T > 2 else np.zeros_like(head)) + GRAVITY
        facing = points[:, index["Nose"]] - points[:, index["Neck"]]
        facing /= np.maximum(np.linalg.norm(facing, axis=1, keepdims=True), 1e-9)
        gyro = np.zeros_like(facing)
        if T > 1:  # rotation of the head direction between frames, as an angular velocity
            gyro[1:] = np.cross(facing[:-1], facing[1:]) / dt[1:, None]
        pace = float(self.options["pace"])
        hold = Path(self.options["hold_until"]) if self.options["hold_until"] else None
        started = time.monotonic()
        for t in range(T):
            if pace > 0:  # real-time (or slowed) playback: wait until this frame's session time
                time.sleep(max(0.0, started + pace * (t_s[t] - t_s[0]) - time.monotonic()))
            while hold is not None and t == T // 2 and not hold.exists():
                progress(t / T, "held")  # a cancel or a takeover ends the run here
                time.sleep(0.02)
            t_ns = int(round(t_s[t] * 1e9))
            quats = np.vstack([retargeted.root_poses[t, 3:], _quat_z_to(bone_dirs[t])])
            sink.write_transforms(t_ns, ["world"] * (1 + len(children)), ["stick/MidHip", *(f"stick/{c}" for c in children)],
                                  np.vstack([points[t, index["MidHip"]], points[t, [index[c] for c in children]]]), quats)
            if "proprioception" in modalities:
                sink.write_joint_states("/proprioception/joints", t_ns, retargeted.joint_names,
                                        retargeted.joint_positions[t], joint_vel[t])
            if "vestibular" in modalities:
                sink.write_json("/vestibular/imu", t_ns, {
                    "frame_id": "stick/Nose",
                    "linear_acceleration": dict(zip("xyz", map(float, accel[t]))),
                    "angular_velocity": dict(zip("xyz", map(float, gyro[t]))),
                })
            if t % 50 == 0 or pace > 0:
                progress(t / T, "replaying")
        events = self._hand_to_face(points, index, t_s, sink)
        progress(1.0, "replayed")
        return {"imu_peak_acceleration_m_s2": float(np.max(np.linalg.norm(accel - GRAVITY, axis=1))), "hand_to_face_events": events}

    def _hand_to_face(self, points: np.ndarray, index: dict[str, int], t_s: np.ndarray, sink: StreamSink) -> int:
        """Annotate each stretch of frames with a wrist near the nose (one message per event, at its start)."""
        count = 0
        for wrist in ("RWrist", "LWrist"):
            distance = np.linalg.norm(points[:, index[wrist]] - points[:, index["Nose"]], axis=1)
            for start, stop in _segments(distance < float(self.options["face_touch_m"])):
                sink.write_json("/annotations/hand_to_face", int(round(t_s[start] * 1e9)), {
                    "kind": "hand_to_face", "label": f"{wrist} near Nose", "start_s": float(t_s[start]),
                    "end_s": float(t_s[stop - 1]), "value": float(distance[start:stop].min()),
                })
                count += 1
        return count
