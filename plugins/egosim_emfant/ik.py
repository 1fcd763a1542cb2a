"""Keypoint inverse kinematics: damped least squares on the BODY_25 site Jacobians, warm-started frame to frame.

Couplings are handled by parametrisation: the solver's unknowns are the free root (6) and the 36 independent
hinges; each dependent hinge moves as `coef × master` (the chain rule folds it into the master's Jacobian column),
so every IK pose satisfies the `<equality>` constraints exactly. ROM is enforced by projecting the hinges onto
their ranges after every step (dependents follow their masters, whose ranges are chosen to keep them in range).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from egosim.keypoints import INDEX
from egosim.plugin import Progress, no_progress

from egosim_emfant.model import InfantModel

MIN_KEYPOINTS = 3
#: Largest angle change (rad) of any joint in one IK step.
MAX_STEP_RAD = 0.35
#: A frame's iterations stop when an accepted step moves no keypoint site more than this (m), as MIMo's IK.
TOLERANCE_M = 1e-4
#: A frame is refitted from a cold start when its residual exceeds both of these (the running mean over about
#: RECENT_FRAMES frames × RETRY_FACTOR, and RETRY_FLOOR_M), as MIMo's IK does.
RETRY_FLOOR_M = 0.002
RETRY_FACTOR = 2.5
RECENT_FRAMES = 30


@dataclass
class IKResult:
    qpos: np.ndarray  # (T, nq)
    residual_mm: np.ndarray  # (T,) weighted RMS keypoint residual after IK, mm (NaN where skipped)
    iterations: int


class KeypointIK:
    def __init__(self, im: InfantModel, damping: float = 1e-5) -> None:
        self.im = im
        self.m = im.model
        self.d = mujoco.MjData(self.m)
        self.damping = damping
        nv = self.m.nv
        ind = im.independent
        self.nz = 6 + len(ind)
        # B maps the solver's step (root 6 + independent hinges) to a full dof step
        self.B = np.zeros((nv, self.nz))
        self.B[:6, :6] = np.eye(6)
        col = {h: 6 + k for k, h in enumerate(ind)}
        for h in range(len(im.joint_names)):
            master, coef = im.master_of.get(h, (h, 1.0))
            self.B[im.dof_adr[h], col[master]] = coef
        self.ind = np.array(ind)
        ranges = im.hinge_ranges()
        self.lo, self.hi = ranges[:, 0], ranges[:, 1]
        self._jac = np.zeros((3, nv))

    # -- one frame ------------------------------------------------------------------------------------------
    def _project(self, q: np.ndarray) -> None:
        adr = self.im.qpos_adr
        hinges = np.clip(q[adr], self.lo, self.hi)
        q[adr] = self.im.coupled_hinges(hinges)
        q[3:7] /= np.linalg.norm(q[3:7])

    def _cost(self, q: np.ndarray, target: np.ndarray, sites: np.ndarray, w: np.ndarray) -> tuple[float, np.ndarray]:
        self.d.qpos[:] = q
        mujoco.mj_kinematics(self.m, self.d)
        err = (target - self.d.site_xpos[sites]).ravel()
        return float(np.sum(w * err**2)), err

    def solve_frame(self, q: np.ndarray, target: np.ndarray, weight: np.ndarray, iterations: int) -> float:
        """Refine `q` in place towards the (25, 3) targets; returns the weighted RMS residual in metres.

        Levenberg–Marquardt with step acceptance: a step that does not lower the cost is rejected and the
        damping raised, so a bad frame cannot throw the pose far from its warm start."""
        m, d = self.m, self.d
        use = np.flatnonzero(weight > 0)
        sites = self.im.keypoint_site[use]
        tgt = target[use]
        w = np.repeat(weight[use], 3)
        J = np.zeros((3 * len(use), m.nv))
        lam = 1e-3
        cost, err = self._cost(q, tgt, sites, w)
        trial = np.empty_like(q)
        fresh = True
        for _ in range(iterations):
            if fresh:
                mujoco.mj_comPos(m, d)  # d holds the kinematics of q
                for k, s in enumerate(sites):
                    mujoco.mj_jacSite(m, d, self._jac, None, int(s))
                    J[3 * k : 3 * k + 3] = self._jac
                JB = J @ self.B
                H0 = JB.T @ (w[:, None] * JB)
                g = JB.T @ (w * err)
            H = H0.copy()
            H[np.diag_indices_from(H)] += self.damping + lam * (np.diag(H0) + 1e-6)
            dz = np.linalg.solve(H, g)
            biggest = float(np.max(np.abs(dz[3:])))
            if biggest > MAX_STEP_RAD:  # trust region on the angles
                dz *= MAX_STEP_RAD / biggest
            trial[:] = q
            mujoco.mj_integratePos(m, trial, self.B @ dz, 1.0)
            self._project(trial)
            new_cost, new_err = self._cost(trial, tgt, sites, w)
            if new_cost < cost:
                q[:] = trial
                cost, err = new_cost, new_err
                lam = max(lam / 3.0, 1e-6)
                fresh = True
                if np.max(np.abs(JB @ dz)) < TOLERANCE_M:  # no keypoint moved more than this: converged
                    break
            else:
                lam *= 5.0
                fresh = False
                self._cost(q, tgt, sites, w)  # restore d to the kinematics of q
                if lam > 1e4:
                    break
        return float(np.sqrt(cost / np.sum(w) * 3))

    # -- whole motion ---------------------------------------------------------------------------------------
    def initial_pose(self, target: np.ndarray, weight: np.ndarray) -> np.ndarray:
        """Reference pose placed at MidHip and turned to face where the hips and trunk face."""
        q = self.m.qpos0.copy()
        ok = weight > 0
        mid = INDEX["MidHip"]
        q[:3] = target[mid] if ok[mid] else np.nanmean(target[ok], axis=0)
        lh, rh, neck = INDEX["LHip"], INDEX["RHip"], INDEX["Neck"]
        if ok[lh] and ok[rh] and ok[neck] and ok[mid]:
            y = target[lh] - target[rh]
            z = target[neck] - target[mid]
            z /= np.linalg.norm(z) + 1e-12
            y -= z * np.dot(y, z)
            y /= np.linalg.norm(y) + 1e-12
            x = np.cross(y, z)
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, np.column_stack([x, y, z]).ravel())
            q[3:7] = quat
        return q

    def cold_start(self, target: np.ndarray, weight: np.ndarray, iterations: int) -> tuple[np.ndarray, float]:
        """The best fit (pose, residual m) from two starts: the reference pose and every hinge at the middle of
        its range, both placed by `initial_pose`. From the reference pose alone (arms hanging straight) an
        adult's bent arm could end with the elbow pinned at full extension and the wrist 5 cm off."""
        best, best_fit = None, np.inf
        for middle in (False, True):
            q = self.initial_pose(target, weight)
            if middle:
                q[self.im.qpos_adr] = self.im.coupled_hinges((self.lo + self.hi) / 2)
            fit = self.solve_frame(q, target, weight, iterations)
            if fit < best_fit:
                best, best_fit = q, fit
        return best, best_fit

    def solve(
        self,
        targets: np.ndarray,
        weights: np.ndarray,
        iterations: int = 12,
        first_iterations: int = 150,
        progress: Progress = no_progress,
    ) -> IKResult:
        n = targets.shape[0]
        out = np.zeros((n, self.m.nq))
        residual = np.full(n, np.nan)
        q = None
        typical = None  # running mean of recent residuals (m)
        for t in range(n):
            weight = np.where(np.isfinite(targets[t]).all(axis=1), weights[t], 0.0)
            target = np.nan_to_num(targets[t])
            if (weight > 0).sum() < MIN_KEYPOINTS:
                out[t] = q if q is not None else self.m.qpos0
                continue
            if q is None:
                q, residual[t] = self.cold_start(target, weight, first_iterations)
            else:
                residual[t] = self.solve_frame(q, target, weight, iterations)
                if typical is not None and residual[t] > max(RETRY_FLOOR_M, RETRY_FACTOR * typical):
                    # a warm start can carry a limb into the wrong branch and keep it there: try a cold start
                    cold, fit = self.cold_start(target, weight, first_iterations)
                    if fit < residual[t]:
                        q, residual[t] = cold, fit
            typical = residual[t] if typical is None else typical + (residual[t] - typical) / RECENT_FRAMES
            out[t] = q
            if t % 50 == 0:
                progress(t / n, "inverse kinematics")
        # frames before the first solvable one take its pose
        first = int(np.argmax(np.isfinite(residual))) if np.isfinite(residual).any() else 0
        out[:first] = out[first]
        return IKResult(out, residual * 1000.0, iterations)
