"""The best scaled keypoint MAE the iCub's proportions allow on a session: a diagnostic, not a retargeter.

CONTRACT §4 scores a non-resizable robot after scaling its keypoints about MidHip by one session-wide factor s
(the hip-to-neck ratio). What remains is set by the robot's segment proportions. This module minimises that
metric directly: the sum over frames and keypoints of ‖s·R_t·(FK_i(q_t) − FK_MidHip(q_t)) + c_t − p_ti‖ (the
metric's own per-keypoint Euclidean error, smoothed by ε so the gradient exists at zero) over every frame's root
rotation R_t, a free root position c_t (the scaled robot's MidHip need not sit on the input's) and the joints
q_t, inside the URDF limits or with the limits removed. There are no direction, smoothness or posture terms. How
s is tied to the robot's own trunk length is explained at `proportion_floor`.

The optimum is local (L-BFGS-B from the retargeter's solution); `restarts` adds random starts on a sample of
frames to check for better basins. Slow (~1 frame/s): for benchmarks and reports on demand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from egosim.keypoints import INDEX
from scipy.optimize import minimize

from .kinematics import UNOBSERVED, IcubKinematics
from .refine import _skew

MIDHIP = INDEX["MidHip"]


@dataclass
class Floor:
    keypoints: np.ndarray  # (T, 25, 3) unscaled robot keypoints, world (as the pipeline's metrics expect them)
    joints: np.ndarray  # (T, J)
    root_rot: np.ndarray  # (T, 3, 3)
    scale: float  # the metric's hip-to-neck ratio of `keypoints`
    trunk: float  # the robot's mean MidHip–Neck distance, metres
    iterations: int = 0  # of the joint refinement
    restart_gain_mm: float | None = None  # mean improvement per keypoint that random restarts found (sampled frames)


class FloorFit:
    """The metric's error of one frame, its gradient, and a per-frame minimiser at a fixed s."""

    def __init__(self, kin: IcubKinematics, limits: bool = True, eps: float = 0.002) -> None:
        self.kin = kin
        self.eps = eps  # metres: smoothing of the norm near zero
        self.free = np.array([i for i, n in enumerate(kin.joints.names) if n not in UNOBSERVED])
        lo, hi = kin.joints.lower[self.free], kin.joints.upper[self.free]
        if not limits:
            lo, hi = np.full(len(lo), -np.pi), np.full(len(hi), np.pi)
        self.lower, self.upper = lo, hi
        self.size = 6 + len(self.free)  # per-frame unknowns: ω, c, free joints

    def bounds(self) -> list[tuple[float | None, float | None]]:
        return [(-np.pi, np.pi)] * 3 + [(None, None)] * 3 + list(zip(self.lower, self.upper))

    def pack(self, q: np.ndarray, c: np.ndarray) -> np.ndarray:
        return np.concatenate([np.zeros(3), c, np.clip(q[self.free], self.lower, self.upper)])

    def unpack(self, x: np.ndarray, rot0: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q = q0.copy()
        q[self.free] = x[6:]
        return rot0 @ pin.exp3(x[:3]), x[3:6], q

    def terms(self, x: np.ndarray, target: np.ndarray, scale: float, rot0: np.ndarray, q0: np.ndarray, fk=None):
        """Σ‖e_i‖ over the present keypoints with its gradient in x, its derivative in s, and the robot's trunk
        length L with its gradient in x. `fk`: the (keypoints, Jacobians) of x's joints, when already computed."""
        idx = np.flatnonzero(np.isfinite(target).all(axis=1))
        fi, neck = self.free, INDEX["Neck"]
        rot, c, q = self.unpack(x, rot0, q0)
        pos, jac = fk if fk is not None else self.kin.keypoints_and_jacobians(q)
        local = pos[idx] - pos[MIDHIP]
        rotated = local @ rot.T
        err = scale * rotated + c - target[idx]
        norm = np.sqrt((err**2).sum(axis=1) + self.eps**2)
        unit = err / norm[:, None]  # d Σ‖e‖ / d e
        d_local = jac[idx][:, :, fi] - jac[MIDHIP][None, :, fi]
        grad_q = scale * np.einsum("ni,ij,njk->k", unit, rot, d_local)
        # d(R0 Exp(ω) v)/dω = −R [v]× Jr(ω)
        d_rot = -scale * np.einsum("ij,njk->nik", rot, _skew(local)) @ pin.Jexp3(x[:3])
        grad = np.concatenate([np.einsum("ni,nik->k", unit, d_rot), unit.sum(axis=0), grad_q])
        trunk_vec = pos[neck] - pos[MIDHIP]
        length = float(np.linalg.norm(trunk_vec))
        grad_length = np.zeros(self.size)
        grad_length[6:] = (trunk_vec / length) @ (jac[neck][:, fi] - jac[MIDHIP][:, fi])
        return float(norm.sum()), grad, float(np.einsum("ni,ni->", unit, rotated)), length, grad_length

    def frame(
        self, target: np.ndarray, scale: float, rot0: np.ndarray, q0: np.ndarray, c0: np.ndarray
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """Minimise one frame's Σ‖e_i‖ at a fixed s. Returns (Σ‖e_i‖ in metres, R, q, c)."""

        def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
            value, grad, *_ = self.terms(x, target, scale, rot0, q0)
            return value, grad

        res = minimize(objective, self.pack(q0, c0), jac=True, method="L-BFGS-B", bounds=self.bounds())
        rot, c, q = self.unpack(res.x, rot0, q0)
        return float(res.fun), rot, q, c


def proportion_floor(
    kin: IcubKinematics,
    positions: np.ndarray,
    valid: np.ndarray,
    start_joints: np.ndarray,
    start_rot: np.ndarray,
    *,
    limits: bool = True,
    max_iterations: int = 3000,
    restarts: int = 0,
    restart_every: int = 10,
    seed: int = 0,
) -> Floor:
    """Fit every frame of `positions` (T, 25, 3) from a retargeted start (joints (T, J), root rotations (T, 3, 3)).

    The metric's s = mean input trunk / mean robot trunk L̄ depends on the robot's posture: bending the torso
    forward shortens its MidHip–Neck distance L_t by up to 20 % (the pitch axis is above the hips), so frames are
    coupled through s. First every frame is fitted alone at the start's s; then all frames are refined together
    (L-BFGS-B over T × (6 + joints) unknowns) on the session's total error with s recomputed from the poses, whose
    exact gradient adds (∂E/∂s)(∂s/∂L_t)∇L_t to each frame's own."""
    fit = FloorFit(kin, limits=limits)
    target = np.where(valid[..., None], positions, np.nan)
    n, size, neck = len(target), fit.size, INDEX["Neck"]
    input_trunk = float(np.nanmean(np.linalg.norm(target[:, neck] - target[:, MIDHIP], axis=-1)))
    mid = target[:, MIDHIP]
    centres = np.where(np.isfinite(mid), mid, np.nanmean(target, axis=1))
    start_kp = np.array([kin.keypoints(q) for q in start_joints])
    scale0 = input_trunk / float(np.linalg.norm(start_kp[:, neck] - start_kp[:, MIDHIP], axis=-1).mean())
    rots, joints = start_rot.copy(), start_joints.copy()
    for t in range(n):
        _, rots[t], joints[t], centres[t] = fit.frame(target[t], scale0, rots[t], joints[t], centres[t])

    def session(x: np.ndarray) -> tuple[float, np.ndarray]:
        xs = x.reshape(n, size)
        # s from the poses first: it needs every frame's trunk length
        fks = [kin.keypoints_and_jacobians(fit.unpack(xt, rots[t], joints[t])[2]) for t, xt in enumerate(xs)]
        lengths = np.array([np.linalg.norm(pos[neck] - pos[MIDHIP]) for pos, _ in fks])
        scale = input_trunk / lengths.mean()
        total, grads, d_scale, grad_lengths = 0.0, np.empty_like(xs), 0.0, np.empty_like(xs)
        for t in range(n):
            value, grads[t], ds, _, grad_lengths[t] = fit.terms(xs[t], target[t], scale, rots[t], joints[t], fks[t])
            total += value
            d_scale += ds
        # ∂s/∂L_t = −s / (T L̄)
        grads += d_scale * (-scale / (n * lengths.mean())) * grad_lengths
        return total, grads.reshape(-1)

    x0 = np.concatenate([np.concatenate([np.zeros(3), centres[t], joints[t][fit.free]]) for t in range(n)])
    res = minimize(
        session,
        x0,
        jac=True,
        method="L-BFGS-B",
        bounds=fit.bounds() * n,
        options={"maxiter": max_iterations, "maxfun": 2 * max_iterations},
    )
    keypoints = np.empty_like(positions)
    for t, xt in enumerate(res.x.reshape(n, size)):
        rots[t], centres[t], joints[t] = fit.unpack(xt, rots[t], joints[t])
        local = kin.keypoints(joints[t])
        # unscaled pose whose scaling about its own MidHip lands where the fit put it
        keypoints[t] = (local - local[MIDHIP]) @ rots[t].T + centres[t]
    trunk = float(np.linalg.norm(keypoints[:, neck] - keypoints[:, MIDHIP], axis=-1).mean())
    floor = Floor(keypoints, joints, rots, input_trunk / trunk, trunk, iterations=int(res.nit))
    if restarts:
        floor.restart_gain_mm = _restart_gain(fit, target, floor, restarts, restart_every, seed)
    return floor


def _restart_gain(fit: FloorFit, target, floor: Floor, restarts: int, every: int, seed: int) -> float:
    """Mean per-keypoint improvement (mm) that random starts find over the kept fit at its s, on every
    `every`-th frame."""
    rng = np.random.default_rng(seed)
    gains = []
    for t in range(0, len(target), every):
        n_valid = max(int(np.isfinite(target[t]).all(axis=1).sum()), 1)
        centre = floor.keypoints[t, MIDHIP]
        start = fit.terms(
            fit.pack(floor.joints[t], centre), target[t], floor.scale, floor.root_rot[t], floor.joints[t]
        )[0]
        best = start
        for k in range(restarts):
            q0 = floor.joints[t].copy()
            if k % 2:  # near the solution, or anywhere inside the bounds
                q0[fit.free] = np.clip(q0[fit.free] + rng.normal(0, 0.4, len(fit.free)), fit.lower, fit.upper)
            else:
                q0[fit.free] = rng.uniform(fit.lower, fit.upper)
            r0 = floor.root_rot[t] @ pin.exp3(rng.normal(0, 0.2, 3))
            best = min(best, fit.frame(target[t], floor.scale, r0, q0, centre)[0])
        gains.append((start - best) / n_valid * 1000)
    return float(np.mean(gains))
