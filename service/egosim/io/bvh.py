"""BVH (Biovision hierarchy): parse the skeleton, run forward kinematics, map joints onto BODY_25.

Each joint's local rotation is the product of its rotation channels in the order the file lists them
(`Zrotation Xrotation Yrotation` -> Rz @ Rx @ Ry, degrees), so per-joint channel orders are honoured.
A joint with position channels takes them as its local translation (the root's world position); others use
their OFFSET. End Sites become points named `<parent>_end`. Joint names drop a `rig:` prefix and are matched
to keypoints by common rig names (Mixamo / CMU / MotionBuilder: `RightUpLeg` hip, `RightLeg` knee, `RightFoot`
ankle, `RightArm` shoulder, ...; where a rig has no `RightArm`, `RightShoulder` is the shoulder itself).
Units are unknown in BVH: `units` option, else guessed from the body size. Up axis: `up_axis`, else detected,
else Y (the BVH convention).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.io.common import check_frames, orient, read_text, resolve_fps, session3d
from egosim.io.markers import _side_variants, normalize
from egosim.io.skeletons import finalize
from egosim.io.units import guess_unit, unit_scale
from egosim.keypoints import BODY_25, INDEX
from egosim.session import Session

_SIDED_JOINTS: dict[str, tuple[str, ...]] = {
    "Hip": ("upleg", "upperleg", "thigh", "hip", "femur"),
    "Knee": ("leg", "lowerleg", "shin", "knee", "tibia", "calf"),
    "Ankle": ("foot", "ankle"),
    "BigToe": ("toeend", "toebaseend", "toebase", "toe", "toes", "footend"),
    "Shoulder": ("arm", "upperarm", "uparm", "shoulder", "humerus"),
    "Elbow": ("forearm", "lowerarm", "elbow", "radius"),
    "Wrist": ("hand", "wrist"),
    "Eye": ("eye",),
    "Ear": ("ear",),
}
_MIDLINE_JOINTS = {"Neck": ("neck", "neck1", "lowerneck"), "Nose": ("nose",)}
_ROOT_NAMES = ("hips", "hip", "pelvis", "root")


@dataclass
class Joint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str] = field(default_factory=list)
    first_channel: int = 0


def parse_bvh(text: str, name: str = "BVH") -> tuple[list[Joint], np.ndarray, float]:
    """(joints, motion (T, channels), frame time)."""
    tokens = text.split()
    if not tokens or tokens[0].upper() != "HIERARCHY":
        raise InputError(f"{name}: not a BVH file (it must start with HIERARCHY); check --format")
    joints: list[Joint] = []
    stack: list[int] = []
    pos, n_channels = 1, 0
    try:
        while pos < len(tokens) and tokens[pos].upper() != "MOTION":
            tok = tokens[pos]
            if tok.upper() in ("ROOT", "JOINT"):
                joints.append(Joint(tokens[pos + 1], stack[-1] if stack else -1, np.zeros(3)))
                pos += 2
            elif tok.upper() == "END":  # End Site
                parent = stack[-1] if stack else -1
                joints.append(Joint(f"{joints[parent].name}_end" if parent >= 0 else "end", parent, np.zeros(3)))
                pos += 2
            elif tok == "{":
                stack.append(len(joints) - 1)
                pos += 1
            elif tok == "}":
                stack.pop()
                pos += 1
            elif tok.upper() == "OFFSET":
                joints[stack[-1]].offset = np.array([float(v) for v in tokens[pos + 1 : pos + 4]])
                pos += 4
            elif tok.upper() == "CHANNELS":
                count = int(tokens[pos + 1])
                chans = tokens[pos + 2 : pos + 2 + count]
                if len(chans) != count or any(c.lower()[1:] not in ("position", "rotation") for c in chans):
                    raise ValueError(f"bad CHANNELS list {chans}")
                joints[stack[-1]].channels, joints[stack[-1]].first_channel = chans, n_channels
                n_channels += count
                pos += 2 + count
            else:
                raise ValueError(f"unexpected token {tok[:20]!r}")
        if not joints or stack:
            raise ValueError("unbalanced braces or no joints")
        pos += 1  # MOTION
        if tokens[pos].lower() != "frames:" or "".join(tokens[pos + 2 : pos + 4]).lower() != "frametime:":
            raise ValueError("MOTION must be followed by 'Frames:' and 'Frame Time:'")
        frames = int(tokens[pos + 1])
        frame_time = float(tokens[pos + 4])
        pos += 5
    except (IndexError, ValueError) as exc:
        raise InputError(f"{name}: the BVH header is damaged ({str(exc)[:100]})") from exc
    check_frames(frames, name)
    values = tokens[pos:]
    available = len(values) // n_channels if n_channels else 0
    if available < 1:
        raise InputError(f"{name}: the BVH declares {frames} frames but holds no motion rows")
    used = min(frames, available)
    try:
        motion = np.asarray(values[: used * n_channels], dtype=np.float64).reshape(used, n_channels)
    except ValueError as exc:
        raise InputError(f"{name}: the BVH motion block has non-numeric values; the file is damaged") from exc
    return joints, motion, frame_time


def _axis_rotation(axis: str, degrees: np.ndarray) -> np.ndarray:
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    r = np.zeros(a.shape + (3, 3))
    i = "xyz".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    r[..., i, i] = 1.0
    r[..., j, j], r[..., j, k], r[..., k, j], r[..., k, k] = c, -s, s, c
    return r


def forward_kinematics(joints: list[Joint], motion: np.ndarray) -> np.ndarray:
    """World positions (T, J, 3) of every joint and end site."""
    t = motion.shape[0]
    rot = np.zeros((len(joints), t, 3, 3))
    pos = np.zeros((len(joints), t, 3))
    for j, joint in enumerate(joints):
        local_r = np.broadcast_to(np.eye(3), (t, 3, 3)).copy()
        local_t = np.broadcast_to(joint.offset, (t, 3)).copy()
        has_pos = False
        for n, chan in enumerate(joint.channels):
            value = motion[:, joint.first_channel + n]
            axis, kind = chan[0].lower(), chan[1:].lower()
            if kind == "rotation":
                local_r = local_r @ _axis_rotation(axis, value)
            else:
                if not has_pos:
                    local_t[:] = 0.0
                    has_pos = True
                local_t[:, "xyz".index(axis)] = value
        if joint.parent < 0:
            rot[j], pos[j] = local_r, local_t
        else:
            rot[j] = rot[joint.parent] @ local_r
            pos[j] = pos[joint.parent] + np.einsum("tij,tj->ti", rot[joint.parent], local_t)
    return np.transpose(pos, (1, 0, 2))


def map_joints(names: list[str]) -> dict[str, int]:
    """canonical keypoint -> joint index, by rig naming conventions."""
    lookup: dict[str, int] = {}
    for i, n in enumerate(names):
        lookup.setdefault(normalize(n), i)
    found: dict[str, int] = {}
    for concept, cores in _SIDED_JOINTS.items():
        for side in ("R", "L"):
            for core in cores:
                hit = next((lookup[s] for s in _side_variants(core, side) if s in lookup), None)
                if hit is not None:
                    found[side + concept] = hit
                    break
    for target, cores in _MIDLINE_JOINTS.items():
        hit = next((lookup[c] for c in cores if c in lookup), None)
        if hit is not None:
            found[target] = hit
    for name in BODY_25:
        if normalize(name) in lookup:
            found.setdefault(name, lookup[normalize(name)])
    if "RHip" not in found and "LHip" not in found:
        root = next((lookup[c] for c in _ROOT_NAMES if c in lookup), None)
        if root is not None:
            found["MidHip"] = root
    return found


def read_bvh(
    path: str | os.PathLike[str],
    fps: float | None = None,
    *,
    units: str | None = None,
    up_axis: str | None = None,
    **_: object,
) -> Session:
    name = Path(path).name
    joints, motion, frame_time = parse_bvh(read_text(path), name)
    notes: list[str] = []
    world = forward_kinematics(joints, motion)
    names = [j.name for j in joints]
    mapping = map_joints(names)
    if not mapping:
        raise InputError(
            f"{name}: none of the {len(names)} BVH joints ({', '.join(names[:5])}, ...) maps to a "
            "BODY_25 keypoint; rename the joints to Hips/LeftUpLeg/LeftLeg/... or convert the file"
        )
    unit = units or guess_unit(world)
    if not units:
        notes.append(f"BVH has no units: {unit} guessed from the body size")
    world = world * unit_scale(unit)
    positions = np.full((world.shape[0], len(BODY_25), 3), np.nan)
    for target, j in mapping.items():
        positions[:, INDEX[target]] = world[:, j]
    confidence = np.isfinite(positions).all(-1).astype(float)
    positions, confidence = finalize(positions, confidence)
    notes.append(
        f"{len(mapping)} keypoints from {len(names)} BVH joints: "
        + ", ".join(f"{k}<-{names[j]}" for k, j in mapping.items())
    )
    positions = orient(positions, up_axis, "y", notes=notes)
    file_fps = 1.0 / frame_time if frame_time > 0 else None
    rate = resolve_fps(fps, file_fps)
    return session3d(
        positions, confidence, fps=rate, fmt="bvh", path=path, notes=notes, options={"units": unit, "up_axis": up_axis}
    )
