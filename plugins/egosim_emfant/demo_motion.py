"""An anatomically valid supine test motion made by this body itself (forward kinematics of smooth joint paths).

For tests and the benchmark when no recorded infant session is at hand: every keypoint is reachable by the model,
so IK residuals measure the solver and the dynamics, not a model/data mismatch. Not a substitute for real data.
"""

from __future__ import annotations

import mujoco
import numpy as np
from egosim.calibration import BodyCalibration
from egosim.keypoints import BODY_25
from egosim.session import Session, Subject

from egosim_emfant.model import InfantModel, build_model

#: Supine: body up (+z) along world +x, body front (+x) up, body left (+y) along world -y.
SUPINE_QUAT = np.array([0.0, np.sqrt(0.5), 0.0, np.sqrt(0.5)])
POSTURE_DEG = {"hip_flexion": 60, "knee_flexion": 70, "hip_abduction": 15, "shoulder_flexion": 40,
               "shoulder_abduction": 35, "elbow_flexion": 60}  # fmt: skip


def supine_joint_motion(im: InfantModel, n_frames: int, fps: float, seed: int = 0) -> np.ndarray:
    """(T, nq) joint trajectories: relaxed supine posture plus smooth 0.3–1.5 Hz movement within the ROM."""
    rng = np.random.default_rng(seed)
    m = im.model
    t = np.arange(n_frames) / fps
    q = np.tile(m.qpos0, (n_frames, 1))
    ranges = im.hinge_ranges()
    for i, name in enumerate(im.joint_names):
        base = next((np.radians(v) for k, v in POSTURE_DEG.items() if name.endswith(k)), 0.0)
        lo, hi = ranges[i]
        amp = 0.15 * (hi - lo) if not name.split("_", 1)[-1].startswith(("wrist", "forearm")) else 0.05 * (hi - lo)
        f1, f2 = rng.uniform(0.3, 1.5, size=2)
        p1, p2 = rng.uniform(0, 2 * np.pi, size=2)
        path = base + amp * (0.7 * np.sin(2 * np.pi * f1 * t + p1) + 0.3 * np.sin(2 * np.pi * f2 * t + p2))
        q[:, im.qpos_adr[i]] = np.clip(path, lo + 0.02, hi - 0.02)
    q[:, im.qpos_adr] = im.coupled_hinges(q[:, im.qpos_adr])
    q[:, 3:7] = SUPINE_QUAT
    # rest the back on z = 0: lift the root so the lowest body point of the whole motion touches the floor
    d = mujoco.MjData(m)
    low = np.inf
    for row in q[:: max(1, n_frames // 20)]:
        d.qpos[:] = row
        mujoco.mj_kinematics(m, d)
        low = min(low, lowest_point(m, d))
    q[:, 2] = -low
    return q


def lowest_point(m: mujoco.MjModel, d: mujoco.MjData, bodies: set[int] | None = None) -> float:
    """Lowest z of the body's collision geoms (capsules, spheres, boxes) in the current kinematics, optionally
    only those of the given body ids."""
    low = np.inf
    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b == 0 or m.body_mocapid[b] >= 0 or m.geom_contype[g] == 0 or (bodies is not None and b not in bodies):
            continue  # world and mocap geoms are the surroundings
        size, pos, mat = m.geom_size[g], d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)
        kind = m.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            z = pos[2] - size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            z = pos[2] - abs(mat[2, 2]) * size[1] - size[0]
        else:
            z = pos[2] - float(np.abs(mat[2, :]) @ size)
        low = min(low, z)
    return float(low)


def demo_session(
    cal: BodyCalibration, n_frames: int = 90, fps: float = 30.0, seed: int = 0, noise_mm: float = 0.0
) -> tuple[Session, np.ndarray]:
    """A BODY_25 session from the model's own keypoint sites, and the joint trajectory that made it."""
    im = build_model(cal, muscles=False)
    q = supine_joint_motion(im, n_frames, fps, seed)
    d = mujoco.MjData(im.model)
    pos = np.zeros((n_frames, len(BODY_25), 3))
    for i, row in enumerate(q):
        d.qpos[:] = row
        mujoco.mj_kinematics(im.model, d)
        pos[i] = d.site_xpos[im.keypoint_site]
    if noise_mm > 0:
        pos += np.random.default_rng(seed + 1).normal(0.0, noise_mm / 1000.0, pos.shape)
    session = Session(positions=pos, confidence=np.ones(pos.shape[:2]), fps=fps, source_format="emfant-demo",
                      subject=Subject(age_months=cal.age_months))  # fmt: skip
    return session, q


def posed_session(
    calibration: BodyCalibration,
    start_deg: dict[str, float],
    end_deg: dict[str, float],
    *,
    n_frames: int,
    ramp_frames: int = 15,
    fps: float = 30.0,
) -> Session:
    """Keypoints of the body standing on a floor at z = 0 (soles 1 mm into it) while its hinges move from
    `start_deg` to `end_deg` (degrees by joint name, others 0) along a half cosine over `ramp_frames`, then hold:
    hand-made poses for checks such as a hand resting on the trunk."""
    im = build_model(calibration, muscles=False)
    m = im.model
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    mujoco.mj_kinematics(m, d)
    stand = -lowest_point(m, d) - 0.001
    pos = np.zeros((n_frames, len(BODY_25), 3))
    for i in range(n_frames):
        u = 0.5 - 0.5 * np.cos(np.pi * min(1.0, i / ramp_frames))
        h = np.zeros(len(im.joint_names))
        for name in set(start_deg) | set(end_deg):
            a, b = start_deg.get(name, 0.0), end_deg.get(name, 0.0)
            h[im.joint_names.index(name)] = np.radians(a + u * (b - a))
        q = m.qpos0.copy()
        q[2] = stand
        q[im.qpos_adr] = im.coupled_hinges(h)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pos[i] = d.site_xpos[im.keypoint_site]
    return Session(pos, np.ones((n_frames, len(BODY_25))), fps=fps, subject=Subject(age_months=calibration.age_months))
