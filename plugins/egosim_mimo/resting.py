"""MIMo on its mattress: the body's skin as support patches, the mattress placed from the motion, and the root's
height (optionally tilt) per frame that lets the posed body rest on it (egosim.support).

Keypoints fix the posture but not the few millimetres that decide whether the back or only the head touches: a
supine infant whose head reaches further back than its trunk (MIMo's head sphere: 22–30 mm in the bundled
sample's posture) balances on its occiput over a hard floor. On a compliant mattress the body sinks until the
mattress carries its weight, so per frame the root is moved to that height (`egosim.support.rest_on_surface`;
with a tilt bound it may also roll and pitch towards moment balance), low-passed over time; frames far off the
mattress (held up, sitting on something else) are left as they are. The rest costs keypoint accuracy (reported as
`keypoint_shift_mm`); the report's `mae_position_mm` stays that of the IK result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from egosim.support import (
    CRIB_MATTRESS,
    Mattress,
    SupportLoad,
    place_surface,
    primitive_patches,
    rest_on_surface,
    smooth_series,
    support_load,
    tilt_matrix,
)

from egosim_mimo.geometry import lowest_point
from egosim_mimo.model import CONTACT_EXCLUDES

#: Skin patch spacing for the support (m): fine enough that the load is smooth in height and tilt (≈ 6,000
#: patches for a 4-month-old).
PATCH_SPACING_M = 0.006
#: Patches more than this above the posed body's lowest point cannot reach the mattress within the tilt bound.
REACH_M = 0.06
#: A frame is corrected only when its rest needs less than this change of height (m): beyond, the body is not
#: lying on this mattress (held up, sitting on something else).
MAX_LIFT_M = 0.04
#: Low-pass of the corrections (Hz), so tracking jitter does not become vertical acceleration.
SMOOTHING_HZ = 4.0
#: How often (Hz) the rest is solved; the corrections between are interpolated (then low-passed at SMOOTHING_HZ).
SOLVE_RATE_HZ = 10.0

_KINDS = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
}


def _inside(m: mujoco.MjModel, g: int, local: np.ndarray, margin: float = 1e-4) -> np.ndarray:
    """Which points (geom g's frame) lie inside geom g."""
    size, kind = m.geom_size[g], m.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.linalg.norm(local, axis=1) < size[0] - margin
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        z = np.clip(local[:, 2], -size[1], size[1])
        return np.linalg.norm(local - np.stack([0 * z, 0 * z, z], axis=1), axis=1) < size[0] - margin
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return (np.hypot(local[:, 0], local[:, 1]) < size[0] - margin) & (np.abs(local[:, 2]) < size[1] - margin)
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return (np.abs(local) < size[:3] - margin).all(axis=1)
    return np.zeros(len(local), dtype=bool)


def _overlap_by_design(m: mujoco.MjModel, g1: int, g2: int) -> bool:
    """Same body, parent and child (MuJoCo never collides them), or an excluded neighbour pair."""
    b1, b2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
    if b1 == b2 or m.body_parentid[b1] == b2 or m.body_parentid[b2] == b1:
        return True
    pair = {m.body(b1).name, m.body(b2).name}
    return any(pair == {a, b} for a, b in CONTACT_EXCLUDES)


class SkinPatches:
    """The body's outer skin as support patches (egosim.support's points, normals, areas): every collision
    geom's surface, less what lies inside another geom of the same body, its parent or child, or a neighbour that
    overlaps it by design (`model.CONTACT_EXCLUDES`: MIMo's trunk capsules), decided in the model's rest pose."""

    def __init__(self, m: mujoco.MjModel, spacing: float = PATCH_SPACING_M) -> None:
        self.m = m
        geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0 and int(m.geom_type[g]) in _KINDS
                 and (m.geom_contype[g] or m.geom_conaffinity[g])]  # fmt: skip
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        local_p, local_n, area, owner = [], [], [], []
        for g in geoms:
            p, n, a = primitive_patches(_KINDS[int(m.geom_type[g])], m.geom_size[g], spacing)
            rot, pos = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g]
            world = p @ rot.T + pos
            keep = np.ones(len(p), dtype=bool)
            for other in geoms:
                if other != g and _overlap_by_design(m, g, other):
                    orot = d.geom_xmat[other].reshape(3, 3)
                    keep &= ~_inside(m, other, (world - d.geom_xpos[other]) @ orot)
            local_p.append(p[keep])
            local_n.append(n[keep])
            area.append(a[keep])
            owner.append(np.full(int(keep.sum()), g))
        self.local_points = np.concatenate(local_p)
        self.local_normals = np.concatenate(local_n)
        self.areas = np.concatenate(area)
        self.geom = np.concatenate(owner)

    def reaching(self, d: mujoco.MjData, below: float) -> np.ndarray:
        """Indices of the patches whose geom reaches below `below` (its bounding sphere): only those can touch a
        top there."""
        low = d.geom_xpos[:, 2] - self.m.geom_rbound < below
        return np.flatnonzero(low[self.geom])

    def world(self, d: mujoco.MjData, idx: np.ndarray | slice = slice(None)) -> tuple[np.ndarray, ...]:
        """(points, normals, areas) of the patches `idx` (default all) in the world after kinematics."""
        geom = self.geom[idx]
        rot = d.geom_xmat[geom]  # (n, 9), row-major: element-wise products beat a batched matmul here
        p, q = self.local_points[idx], self.local_normals[idx]
        points = np.stack([rot[:, 3 * i] * p[:, 0] + rot[:, 3 * i + 1] * p[:, 1] + rot[:, 3 * i + 2] * p[:, 2]
                           for i in range(3)], axis=1) + d.geom_xpos[geom]  # fmt: skip
        normals = np.stack([rot[:, 3 * i] * q[:, 0] + rot[:, 3 * i + 1] * q[:, 1] + rot[:, 3 * i + 2] * q[:, 2]
                            for i in range(3)], axis=1)  # fmt: skip
        return points, normals, self.areas[idx]


@dataclass
class Resting:
    """How the replay rests on its mattress: the top's `height`, the per-frame root corrections
    (`corrections`: (T, 3) dz m, roll, pitch rad about the centre of mass, already low-passed), and what placing
    it saw."""

    height: float
    corrections: np.ndarray
    placement: str
    rest_frames: int
    corrected_frames: int

    def details(self) -> dict[str, Any]:
        c = self.corrections
        return {
            "surface_height_m": round(self.height, 5),
            "placement": self.placement,
            "rest_frames": self.rest_frames,
            "corrected_frames": self.corrected_frames,
            "median_lift_mm": round(float(np.median(np.abs(c[:, 0]))) * 1000, 3) if len(c) else 0.0,
            "median_tilt_deg": round(float(np.degrees(np.median(np.hypot(c[:, 1], c[:, 2])))), 3) if len(c) else 0.0,
        }


def correct_root(qpos: np.ndarray, com: np.ndarray, correction: np.ndarray) -> None:
    """Apply one (dz, roll, pitch) correction about `com` to a free root's qpos[0:7] (in place)."""
    dz, roll, pitch = correction
    rot = tilt_matrix(roll, pitch)
    qpos[0:3] = rot @ (qpos[0:3] - com) + com + np.array([0.0, 0.0, dz])
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, rot.ravel())
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, q, qpos[3:7])
    qpos[3:7] = out / np.linalg.norm(out)


def rest_on_mattress(
    m: mujoco.MjModel,
    qpos: np.ndarray,
    fps: float,
    still: np.ndarray | None = None,
    mattress: Mattress = CRIB_MATTRESS,
    height: float | None = None,
    patches: SkinPatches | None = None,
    tilt_deg: float = 0.0,
    smoothing_hz: float = SMOOTHING_HZ,
) -> Resting:
    """Place the mattress from the motion (unless `height` is given) and find each frame's rest correction.

    At SOLVE_RATE_HZ the posed body is brought to rest on a top at z = 0 (`rest_on_surface`, warm-started from the
    previous frame): that gives the depth its lowest point sinks to at rest. The top is then placed from the
    lowest points at rest (`place_surface`: lowest point + that depth, over the frames where it does not move
    vertically and the trunk is still), and each frame's correction is its rest with the top there, kept only
    where it is small (MAX_LIFT_M: the body lies on this mattress), then low-passed at `smoothing_hz`.

    `tilt_deg` 0 (the default) solves the height alone: the weight is carried, but not necessarily with the
    centre of pressure under the centre of mass (keypoints fix the tilt); above 0 the root may also roll and
    pitch up to that many degrees towards moment balance, at a cost in keypoint accuracy."""
    patches = patches or SkinPatches(m)
    d = mujoco.MjData(m)
    root = m.body("hip").id
    weight = float(m.body_subtreemass[root]) * -float(m.opt.gravity[2])
    n = len(qpos)
    lowest = np.full(n, np.nan)
    for t in range(n):
        d.qpos[:] = qpos[t]
        mujoco.mj_kinematics(m, d)
        lowest[t] = lowest_point(m, d)
    # the rest at SOLVE_RATE_HZ, interpolated between: it follows the posture, which is smooth at that rate
    solved = np.unique(np.r_[np.arange(0, n, max(1, int(round(fps / SOLVE_RATE_HZ)))), n - 1]) if n else []
    raw = np.zeros((len(solved), 3))
    sink = np.full(len(solved), np.nan)  # (top at rest, in the posed frame's coordinates) − its lowest point
    start = (0.0, 0.0, 0.0)
    for i, t in enumerate(solved):
        d.qpos[:] = qpos[t]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        points, normals, areas = patches.world(d)
        low = float(points[:, 2].min())
        near = points[:, 2] < low + REACH_M
        com = d.subtree_com[root].copy()
        # warm start: last frame's tilt and depth below its lowest point, shifted to this frame's lowest point
        guess = (start[0] - low, start[1], start[2])
        rest = rest_on_surface(points[near], normals[near], areas[near], com, weight, 0.0, mattress,
                               max_tilt_rad=math.radians(tilt_deg), start=guess)  # fmt: skip
        raw[i] = (rest.dz, rest.roll, rest.pitch)
        # how far below its posed lowest point the top at rest lies: with the top there the rest needs no lift
        sink[i] = -rest.dz - lowest[t]
        start = (rest.dz + low, rest.roll, rest.pitch)
    frames = np.arange(n)
    raw = np.stack([np.interp(frames, solved, raw[:, k]) for k in range(3)], axis=1) if n else np.zeros((0, 3))
    sink = np.interp(frames, solved, sink) if n else sink
    if height is None:
        placed = place_surface(lowest, fps, sink, still)
        height, how, at_rest = placed.height, placed.method, int(placed.rest_frames.sum())
    else:
        how, at_rest = "given", 0
    corrections = raw.copy()
    corrections[:, 0] += height  # the rest is the same with the top moved: translation invariance
    on = np.abs(corrections[:, 0]) < MAX_LIFT_M
    corrections[~on] = 0.0
    if smoothing_hz > 0:
        corrections = smooth_series(corrections, fps, smoothing_hz)
    return Resting(float(height), corrections, how, at_rest, int(on.sum()))


def mattress_load(
    patches: SkinPatches, d: mujoco.MjData, height: float, mattress: Mattress = CRIB_MATTRESS
) -> tuple[SupportLoad, np.ndarray]:
    """The mattress's load on the posed body (quasi-static) and the upward force on each geom (N, by geom id)."""
    idx = patches.reaching(d, height)
    # only patches below the top press (`Mattress.pressure` is 0 above it): their heights first, with the same
    # arithmetic as `world`, then the whole patches of those alone
    geom = patches.geom[idx]
    rot, p = d.geom_xmat[geom], patches.local_points[idx]
    z = rot[:, 6] * p[:, 0] + rot[:, 7] * p[:, 1] + rot[:, 8] * p[:, 2] + d.geom_xpos[geom, 2]
    idx = idx[z < height]
    points, normals, areas = patches.world(d, idx)
    load = support_load(points, normals, areas, height, mattress)
    per_geom = np.bincount(patches.geom[idx], weights=load.patch_forces, minlength=patches.m.ngeom)
    return load, per_geom
