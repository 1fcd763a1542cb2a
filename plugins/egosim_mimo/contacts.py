"""Keeping a posed body out of itself: find overlapping body geoms and push the joints apart.

`ContactResolver.resolve` projects one pose onto "no geom overlaps another by more than `allowed_overlap`":
per iteration `mj_kinematics` + `mj_collision` list the overlapping pairs of geoms on different bodies (MuJoCo
already skips a body's parent and the model's `<exclude>` pairs, i.e. the trunk parts that overlap by design);
each overlap deeper than allowed becomes a row n · (J₂(p) − J₁(p)) Δq = need (the rate at which the contact
distance grows, from the translational Jacobians of the two bodies at the contact point), and the least-norm
Δq over the movable hinges is taken (damped, step-capped, inside the joint ranges) until every overlap is within
the allowance. Contacts with the floor (a world geom) are handled the same way when `floor_overlap` is given.
A negative allowance demands a gap (MuJoCo's geom margin then reports near misses too). Used by the synthetic-session generator (limbs must not pass through each other) and by the IK's optional
`resolve_contacts` mode.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

#: Least-squares damping of the contact rows (m², relative to rows of order 0.01–0.1 m per rad).
ROW_DAMPING = 1e-8
#: Largest hinge change per iteration (rad).
MAX_STEP = 0.2
#: Extra push beyond the allowance, so the linearised step lands inside it rather than on its edge.
OVERSHOOT_M = 5e-5
#: A run stops when the worst excess has not improved by STALL_M in STALL_ITERATIONS iterations, and is
#: restarted from where it got up to RESTARTS times (the contact set can switch back and forth).
STALL_M = 1e-6
STALL_ITERATIONS = 3
RESTARTS = 3
#: Self-touch (see `resolve`): overlap of a light touch (0.15 mm presses 1.5 N through the replay's 10 N/mm
#: skin model), how closely it is met, and the overlap any contact of a touching pair may have.
TOUCH_DEPTH_M = 1.5e-4
TOUCH_TOLERANCE_M = 3e-5
TOUCH_ALLOWANCE_M = 3e-4
#: Independent hinges that the resolver leaves alone: the trunk (it carries the root and rests on the floor).
TRUNK_JOINTS = ("hip_lean1", "hip_rot1", "hip_bend1", "chest_lean", "chest_rot")
#: Bodies whose floor contacts are not resolved: the trunk lies on the floor (its height comes with the root).
FLOOR_RESTING_BODIES = ("hip", "lower_body", "upper_body", "chest")


@dataclass
class Overlap:
    depth: float  # m, > 0 when the geoms overlap
    body1: int
    body2: int


def movable_mask(ind_names: list[str]) -> np.ndarray:
    """(n_independent,) True for the hinges the resolver may move (limbs and head, not the trunk)."""
    return np.array([n.removeprefix("robot:") not in TRUNK_JOINTS for n in ind_names])


class ContactResolver:
    """Pushes overlapping body parts apart by moving the movable independent hinges of a `KeypointIK`'s model.

    `ik` supplies the model, its data, the independent-hinge parametrisation (`coupling`, `lower`, `upper`)
    and the pose (`root_pos`, `root_quat`, `q`); `resolve` changes `ik.q` in place.
    """

    def __init__(
        self,
        ik,
        *,
        allowed_overlap: float = 3e-4,
        floor_overlap: float | None = None,
        movable: np.ndarray | None = None,
        max_iterations: int = 20,
    ) -> None:
        self.ik = ik
        m = ik.m
        self.allowed = float(allowed_overlap)
        self.floor_allowed = None if floor_overlap is None else float(floor_overlap)
        self.max_iterations = max_iterations
        if movable is None:  # joints that keypoints see, outside the trunk (wrists and fingers would flick)
            movable = movable_mask(ik.ind_names) & ~ik.unobserved
        self.movable = np.asarray(movable, dtype=bool)
        dof = m.jnt_dofadr[ik.hinge_ids]
        # columns of mj_jac's (3, nv) output that drive each independent hinge (slaves add to their master)
        self._jac_map = np.zeros((m.nv, len(ik.ind_names)))
        self._jac_map[dof, :] = ik.coupling
        self._jac_map = self._jac_map[:, self.movable]
        self._jp1 = np.zeros((3, m.nv))
        self._jp2 = np.zeros((3, m.nv))
        # bodies no movable hinge can move (the trunk): their contacts with each other or the floor are ignored
        moving_joints = set(ik.hinge_ids[ik.ind_hinge[self.movable]].tolist())
        self._moves = np.zeros(m.nbody, dtype=bool)
        for b in range(1, m.nbody):
            chain, a = [], b
            while a > 0:
                chain.extend(range(m.body_jntadr[a], m.body_jntadr[a] + m.body_jntnum[a]))
                a = m.body_parentid[a]
            self._moves[b] = bool(moving_joints.intersection(chain))
        self._body_geoms = m.geom_bodyid > 0
        # the trunk rests on the floor (its height comes with the root): only the limbs' and head's floor
        # contacts are resolved (the neck can only roll the head sphere, so those may stall: see STALL_M)
        self._resting = np.zeros(m.nbody, dtype=bool)
        for b in range(1, m.nbody):
            self._resting[b] = m.body(b).name in FLOOR_RESTING_BODIES
        # allowance per body pair (NaN: ignored), so contacts are filtered with array operations
        self._allow = np.full((m.nbody, m.nbody), np.nan)
        for b1 in range(m.nbody):
            for b2 in range(m.nbody):
                value = self._allowance(b1, b2)
                self._allow[b1, b2] = np.nan if value is None else value

    def _allowance(self, b1: int, b2: int) -> float | None:
        """Overlap allowed for a contact between bodies b1 and b2 (None: ignore it); negative = a gap."""
        if not (self._moves[b1] or self._moves[b2]):
            return None
        if b1 == 0 or b2 == 0:
            return None if self._resting[max(b1, b2)] else self.floor_allowed
        return self.allowed

    def _collide(self, reach: float = 0.0) -> None:
        """Contacts at the current pose; a negative allowance (a required gap) or a touch `reach` needs
        MuJoCo's margin to see geoms that are close but not yet touching."""
        m = self.ik.m
        self.ik._kinematics()
        margin = max(reach, -self.allowed)
        if margin > 0:
            saved = m.geom_margin.copy()
            m.geom_margin[self._body_geoms] = margin
            try:
                mujoco.mj_collision(m, self.ik.d)
            finally:
                m.geom_margin[:] = saved
        else:
            mujoco.mj_collision(m, self.ik.d)

    def overlaps(self) -> list[Overlap]:
        """Overlapping body-geom pairs at the IK's current pose (self-contacts; floor ones if enabled)."""
        ik = self.ik
        self._collide()
        out = []
        for c in ik.d.contact[: ik.d.ncon]:
            b1, b2 = int(ik.m.geom_bodyid[c.geom1]), int(ik.m.geom_bodyid[c.geom2])
            if self._allowance(b1, b2) is not None and c.dist < 0:
                out.append(Overlap(-float(c.dist), b1, b2))
        return out

    def worst_excess(self) -> float:
        """Largest overlap beyond its allowance at the current pose (m; ≤ 0 when all are within)."""
        excess = -np.inf
        for o in self.overlaps():
            excess = max(excess, o.depth - self._allowance(o.body1, o.body2))
        return float(excess)

    @staticmethod
    def _step(a: np.ndarray, need: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """Least-norm q + Δq with a Δq = need, over the hinges not pinned at a limit they would cross (a small
        active set: clipping alone would throw away the step of a limb at its range end)."""
        free = np.ones(len(q), dtype=bool)
        dq = np.zeros(len(q))
        for _ in range(4):
            af = a[:, free]
            gram = af @ af.T
            gram.flat[:: len(need) + 1] += ROW_DAMPING
            dq[:] = 0.0
            dq[free] = af.T @ np.linalg.solve(gram, need)
            biggest = np.abs(dq).max()
            if biggest > MAX_STEP:
                dq *= MAX_STEP / biggest
            crossing = free & (((q + dq < lower) & (dq < 0)) | ((q + dq > upper) & (dq > 0)))
            if not crossing.any():
                break
            free &= ~crossing
        return np.clip(q + dq, lower, upper)

    def resolve(self, touch_pairs: frozenset[tuple[int, int]] = frozenset(), reach: float = 0.0) -> tuple[int, float]:
        """Move `ik.q` until no overlap exceeds its allowance; returns (iterations, worst remaining excess m).

        Body pairs in `touch_pairs` (sorted id pairs) that are less than `reach` apart are brought into a light
        touch, TOUCH_DEPTH_M of overlap, instead (the synthetic generator's self-touch, see there). A run that
        stalls (contact sets that switch back and forth, e.g. a hand wedged between face and arm) is restarted
        from where it got, up to RESTARTS times."""
        total = 0
        for _ in range(RESTARTS + 1):
            it, excess = self._resolve_once(touch_pairs, reach)
            total += it
            if excess <= 0:
                break
        return total, excess

    def _resolve_once(self, touch_pairs: frozenset[tuple[int, int]], reach: float) -> tuple[int, float]:
        ik, m, d = self.ik, self.ik.m, self.ik.d
        cols = np.flatnonzero(self.movable)
        lower, upper = ik.lower[cols], ik.upper[cols]
        excess = 0.0
        last_excess = np.inf
        stalled = 0
        for it in range(self.max_iterations + 1):
            self._collide(reach if touch_pairs else 0.0)
            rows, need = [], []
            excess = -np.inf
            con = d.contact
            if d.ncon == 0:
                break
            bodies1, bodies2 = m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2]
            allow = self._allow[bodies1, bodies2]
            dists = con.dist
            known = ~np.isnan(allow)
            pulled = np.zeros(len(dists), dtype=bool)
            if touch_pairs:
                closest: dict[tuple[int, int], int] = {}  # per touching pair its deepest contact
                pairs = zip(np.minimum(bodies1, bodies2).tolist(), np.maximum(bodies1, bodies2).tolist())
                for i, pair in enumerate(pairs):
                    if pair in touch_pairs and known[i] and dists[i] < reach:
                        allow[i] = max(allow[i], TOUCH_ALLOWANCE_M)  # a touching pair may overlap, not keep a gap
                        if pair not in closest or dists[i] < dists[closest[pair]]:
                            closest[pair] = i
                for i in closest.values():  # its deepest contact goes to the touch depth
                    pulled[i] = abs(dists[i] + TOUCH_DEPTH_M) > TOUCH_TOLERANCE_M
            if known.any():
                excess = float(np.max(-dists[known] - allow[known]))
            for i in np.flatnonzero(known & ((-dists > allow) | pulled)):
                c = con[i]
                b1, b2, allowed, dist = int(bodies1[i]), int(bodies2[i]), float(allow[i]), float(dists[i])
                # a little beyond the allowance (the step is linearised), or onto the touch depth
                target = -TOUCH_DEPTH_M if pulled[i] else -allowed + OVERSHOOT_M
                if not rows:
                    mujoco.mj_comPos(m, d)  # mj_jac needs the com-based quantities
                normal = c.frame[:3]
                mujoco.mj_jac(m, d, self._jp1, None, c.pos, b1)
                mujoco.mj_jac(m, d, self._jp2, None, c.pos, b2)
                rows.append(normal @ (self._jp2 - self._jp1) @ self._jac_map)  # d(dist)/d(q_movable)
                need.append(target - dist)
            stalled = stalled + 1 if excess > last_excess - STALL_M else 0
            if not rows or it == self.max_iterations or (stalled >= STALL_ITERATIONS and not pulled.any()):
                break  # resolved, out of iterations, or no longer making progress
            last_excess = min(last_excess, excess)
            ik.q[cols] = self._step(np.array(rows), np.array(need), ik.q[cols], lower, upper)
        return it, float(max(excess, 0.0)) if np.isfinite(excess) else 0.0
