"""Near-contacts of the touching limbs, measured as geom distances rather than read from MuJoCo's margin contacts.

The replay reports every contact out to the annotation's reach (`REPORTED_DISTANCE_M`) so that a touch held at a
few millimetres is seen. MuJoCo's margin contacts are not a distance query, though: its box–box routine drops a
pair whose gap is inside the margin in some poses (a mitten 2.2 mm from the sole vanished for three frames of
the scripted session and came back, splitting one touch into two). Overlaps (dist < 0) are what the collision
routines are built for and stay as MuJoCo reports them; gaps between a limb and any other body part are taken
from `mj_geomDistance` instead, which is continuous in the pose.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class Gap:
    geom1: int
    geom2: int
    distance: float  # m, > 0
    point1: np.ndarray  # nearest point on geom1 (world)
    point2: np.ndarray  # nearest point on geom2 (world)


def _collidable(m: mujoco.MjModel, g1: int, g2: int) -> bool:
    """MuJoCo's own pair filter: different bodies, not parent and child, not excluded, matching bit masks."""
    b1, b2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
    if b1 == b2 or 0 in (b1, b2):
        return False
    w1, w2 = int(m.body_weldid[b1]), int(m.body_weldid[b2])
    if w1 == w2:
        return False
    filter_parent = not (m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
    parent1, parent2 = int(m.body_weldid[m.body_parentid[w1]]), int(m.body_weldid[m.body_parentid[w2]])
    if filter_parent and w1 and w2 and (parent1 == w2 or parent2 == w1):
        return False
    excluded = {int(s) for s in m.exclude_signature}
    if ((min(b1, b2) << 16) + max(b1, b2)) in excluded:
        return False
    return bool((m.geom_contype[g1] & m.geom_conaffinity[g2]) or (m.geom_contype[g2] & m.geom_conaffinity[g1]))


class LimbGaps:
    """Every pair of a limb geom and a geom of another body part that MuJoCo would collide, and their gaps."""

    def __init__(self, m: mujoco.MjModel, limb_bodies: Iterable[int], reach: float) -> None:
        self.reach = reach
        limbs = set(limb_bodies)
        pairs = set()
        for g1 in range(m.ngeom):
            if int(m.geom_bodyid[g1]) not in limbs:
                continue
            for g2 in range(m.ngeom):
                if g2 != g1 and _collidable(m, g1, g2):
                    pairs.add((min(g1, g2), max(g1, g2)))
        self.pairs = np.array(sorted(pairs), dtype=int).reshape(-1, 2)
        self.body_pairs = {(int(m.geom_bodyid[a]), int(m.geom_bodyid[b])) for a, b in self.pairs}
        self.body_pairs |= {(b, a) for a, b in self.body_pairs}
        self._bound = m.geom_rbound[self.pairs].sum(axis=1) + reach if len(self.pairs) else np.zeros(0)
        self._fromto = np.zeros(6)

    def covers(self, body1: int, body2: int) -> bool:
        """Whether the gaps between these two bodies come from here (not from MuJoCo's margin contacts)."""
        return (body1, body2) in self.body_pairs

    def gaps(self, m: mujoco.MjModel, d: mujoco.MjData) -> list[Gap]:
        """This pose's pairs closer than the reach but not touching (kinematics must be current)."""
        if not len(self.pairs):
            return []
        centres = d.geom_xpos[self.pairs]
        near = np.flatnonzero(np.linalg.norm(centres[:, 0] - centres[:, 1], axis=1) <= self._bound)
        out = []
        for i in near:
            g1, g2 = (int(g) for g in self.pairs[i])
            dist = mujoco.mj_geomDistance(m, d, g1, g2, self.reach, self._fromto)
            if 0.0 < dist < self.reach:  # distmax itself means "farther"
                out.append(Gap(g1, g2, float(dist), self._fromto[:3].copy(), self._fromto[3:].copy()))
        return out
