"""Body parts out of each other in the reference (#22): where retargeting puts an arm into the head, the PD would
push it there with the full stiffness of the tracker (103 N against a 3.2 N arm on the bundled sample).

Per frame MuJoCo's collision detection lists the pairs of body parts that overlap by more than
ALLOWED_OVERLAP_M; damped least squares on their contact-distance Jacobians moves the limb and neck hinges by
the least change that brings every such pair to light touch at once (the trunk and the root stay: they carry
the data's posture and the support). "Least" is measured on the keypoints first: a step's cost is how far it
moves the session's keypoint sites, plus a small cost per joint angle (COST, KEYPOINT_SCALE_M), so a pair is
parted by the joints no keypoint sees (two clasped hands turn at the wrists and forearms) before the wrists move
(bvh-mocapbank: separation added 2.5 mm to EMFANT's position MAE when every hinge cost the same whatever it moved). The corrections are then low-passed so the fix leaves no kinks in the
reference (the feed-forward would turn them into acceleration spikes), and a last unsmoothed pass trims what the
low-pass gave back.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np
from egosim.support import smooth_series

from egosim_emfant.model import InfantModel

#: Light touch: the deepest one body part may be inside another in the reference (m).
ALLOWED_OVERLAP_M = 0.5e-3
#: Bodies whose joints are left alone (the posture of the trunk and its support come from the data).
FIXED_BODIES = ("pelvis", "abdomen", "thorax")
#: Joint costs relative to the shoulder, elbow, hip and knee: the neck and head move the face's keypoints, and
#: forearm pronation and the wrists, which no keypoint sees, would otherwise turn the hand away by tens of degrees.
COST = {"neck": 4.0, "head": 4.0, "pronation": 4.0, "wrist": 4.0}
#: A step that moves the keypoint sites by this much (m, root of the summed squares) costs as much as turning a
#: cost-1 joint by one radian.
KEYPOINT_SCALE_M = 0.01
#: Pairs are seen by the collision pass this far apart, so a pair pushed out is held at light touch, not lost.
SEEN_WITHIN_M = 0.005
#: Gauss–Newton steps per frame and their damping.
ITERATIONS = 12
DAMPING = 1e-6
#: Corrections are low-passed at this cutoff (Hz); touch and release of infant limbs are slower.
CORRECTION_CUTOFF_HZ = 3.0


@dataclass(frozen=True)
class Separation:
    """The separated reference `qpos` and what it took: `frames` with a correction, deepest overlap before and
    after (m), largest hinge change (rad)."""

    qpos: np.ndarray
    frames: int
    deepest_before_m: float
    deepest_after_m: float
    max_change_rad: float


class BodySeparator:
    def __init__(
        self,
        im: InfantModel,
        allowed_overlap_m: float = ALLOWED_OVERLAP_M,
        keypoints: np.ndarray | None = None,
        keypoint_scale_m: float = KEYPOINT_SCALE_M,
    ) -> None:
        """`keypoints`: which of the 25 keypoint sites the session has (default none: joint costs alone)."""
        self.im = im
        # a copy with a collision margin: pairs near each other are listed too (positive distance)
        self.m = m = copy.deepcopy(im.model)
        m.geom_margin[:] = SEEN_WITHIN_M
        self.d = mujoco.MjData(m)
        self.allowed = float(allowed_overlap_m)
        fixed = {m.body(b).id for b in FIXED_BODIES}
        jnt = np.array([m.dof_jntid[a] for a in im.dof_adr])
        body = m.jnt_bodyid[jnt]
        self.movable = np.flatnonzero(~np.isin(body, list(fixed)))  # hinge indices (model order)
        names = [im.joint_names[i] for i in self.movable]
        self.cost = np.array([max([c for k, c in COST.items() if k in n], default=1.0) for n in names])
        self.dofs = im.dof_adr[self.movable]
        self.adr = im.qpos_adr[self.movable]
        self.ranges = im.hinge_ranges()
        self._jp1, self._jp2 = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        seen = np.zeros(len(im.keypoint_site), bool) if keypoints is None else np.asarray(keypoints, bool)
        self.sites = im.keypoint_site[seen]
        self.keypoint_scale = float(keypoint_scale_m)

    def _metric(self) -> np.ndarray:
        """The step metric at the pose in `d`: keypoint-site motion (Jacobians) plus the joint costs."""
        m, d = self.m, self.d
        metric = np.diag(self.cost**2)
        if len(self.sites):
            jac = np.zeros((3 * len(self.sites), len(self.dofs)))
            for k, site in enumerate(self.sites):
                mujoco.mj_jacSite(m, d, self._jp1, None, int(site))
                jac[3 * k : 3 * k + 3] = self._jp1[:, self.dofs]
            metric += jac.T @ jac / self.keypoint_scale**2
        return metric

    def overlaps(self, q: np.ndarray) -> list[tuple[int, int, float, np.ndarray, np.ndarray]]:
        """(body1, body2, distance, point, normal 1 → 2) of every self-contact at pose q (distance < 0: overlap)."""
        m, d = self.m, self.d
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)  # the Jacobians need cdof
        mujoco.mj_collision(m, d)
        out = []
        for c in d.contact[: d.ncon]:
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            if b1 == 0 or b2 == 0 or m.body_mocapid[b1] >= 0 or m.body_mocapid[b2] >= 0:
                continue  # floor and mattress are support, not another body part
            out.append((b1, b2, float(c.dist), c.pos.copy(), c.frame[:3].copy()))
        return out

    def deepest(self, q: np.ndarray) -> float:
        """The deepest overlap between two body parts at pose q (m, ≥ 0; pairs merely near count 0)."""
        return max([-c[2] for c in self.overlaps(q)] + [0.0])

    def project(self, q: np.ndarray) -> np.ndarray:
        """Pose q with every pair that overlaps deeper than the allowed overlap brought to light touch (its
        deepest point at half the allowed overlap), by damped Gauss–Newton on those distances."""
        m, d = self.m, self.d
        q = q.copy()
        targets = {(b1, b2) for b1, b2, dist, _p, _n in self.overlaps(q) if dist < -self.allowed}
        for _ in range(ITERATIONS):
            deepest: dict[tuple[int, int], tuple[float, np.ndarray, np.ndarray]] = {}
            for b1, b2, dist, point, normal in self.overlaps(q):
                if ((b1, b2) in targets or dist < -self.allowed) and dist < deepest.get((b1, b2), (np.inf,))[0]:
                    deepest[(b1, b2)] = (dist, point, normal)
            need = np.array([-0.5 * self.allowed - dist for dist, _p, _n in deepest.values()])
            if not len(need) or np.abs(need).max() < 0.5 * self.allowed:
                break
            rows = []
            for (b1, b2), (_dist, point, normal) in deepest.items():
                mujoco.mj_jac(m, d, self._jp1, None, point, b1)
                mujoco.mj_jac(m, d, self._jp2, None, point, b2)
                rows.append(normal @ (self._jp2 - self._jp1)[:, self.dofs])  # d(distance)/d(hinge)
            jac = np.array(rows)
            # the least step in the metric W that meets the distances: W⁻¹Jᵀ(J W⁻¹ Jᵀ)⁻¹ need
            w_inv_jt = np.linalg.solve(self._metric(), jac.T)
            step = w_inv_jt @ np.linalg.solve(jac @ w_inv_jt + DAMPING * np.eye(len(need)), need)
            hinges = q[self.im.qpos_adr]
            hinges[self.movable] += step
            q[self.im.qpos_adr] = self.im.coupled_hinges(np.clip(hinges, self.ranges[:, 0], self.ranges[:, 1]))
        return q


def separate_body_parts(
    im: InfantModel, qpos: np.ndarray, fps: float, keypoints: np.ndarray | None = None
) -> Separation:
    """The reference `qpos` (T, nq) with body parts out of each other (module docstring); `keypoints`: the (25,)
    keypoint sites the session has, whose motion the separation keeps least."""
    sep = BodySeparator(im, keypoints=keypoints)
    q = np.array(qpos, dtype=np.float64, copy=True)
    before = np.array([sep.deepest(x) for x in q])
    hit = np.flatnonzero(before > sep.allowed)
    if not len(hit):
        return Separation(q, 0, float(before.max(initial=0.0)), float(before.max(initial=0.0)), 0.0)
    delta = np.zeros((len(q), len(im.qpos_adr)))
    for i in hit:
        delta[i] = sep.project(q[i])[im.qpos_adr] - q[i, im.qpos_adr]
    # low-pass the corrections (bumps, not steps), keep them at least as large where they were needed
    smooth = smooth_series(delta, fps, CORRECTION_CUTOFF_HZ)
    out = q.copy()
    out[:, im.qpos_adr] = im.coupled_hinges(np.clip(q[:, im.qpos_adr] + smooth, *im.hinge_ranges().T))
    after = np.array([sep.deepest(x) for x in out])
    for i in np.flatnonzero(after > sep.allowed):  # the trim
        out[i] = sep.project(out[i])
    final = np.array([sep.deepest(x) for x in out])
    change = np.abs(out[:, im.qpos_adr] - q[:, im.qpos_adr]).max()
    return Separation(out, int((np.abs(out - q).max(axis=1) > 1e-9).sum()), float(before.max()), float(final.max()),
                      float(change))  # fmt: skip
