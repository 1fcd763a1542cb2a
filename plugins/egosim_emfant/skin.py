"""The skin: ~5,000 receptor points over the body surface, and touch computed from MuJoCo contacts.

Receptors live outside the MJCF (shared/reference/emfant.md §5.3: 5,000 bare sites cost ~40 µs a step, native
`<touch>` sensors ~140 µs and stay sparse). They are per-body arrays in the body frame, spread over each collision
primitive in proportion to its area × a regional density (∝ 1/spacing² with MIMo's spacings: hands 7 mm, head 13,
feet 15, arms 24, pelvis/abdomen 25, thigh 27, thorax/neck 30, shank 38; mimo.md §3.1), scaled so the total is
the requested count whatever the body's size. Points that fall inside another geom in the reference pose are
dropped (overlaps at joints).

Touch follows MIMo's `spread_linear` response (mimo.md §3.2): a contact's normal force goes to the receptors of
the touched body within 3 × spacing, weighted by max(0, 1 − d / (2 × spacing)) and normalised so the force is
conserved; receptors facing away from the contact (normal · contact normal ≤ 0) get nothing, so a touch under the
arm does not light up its top.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial import cKDTree

SPACING_MM = {"hand": 7, "head": 13, "foot": 15, "upper_arm": 24, "forearm": 24, "pelvis": 25, "abdomen": 25,
              "thigh": 27, "thorax": 30, "neck": 30, "shank": 38}  # fmt: skip
GOLDEN = math.pi * (3.0 - math.sqrt(5.0))


def _group(body: str) -> str:
    return body[2:] if body[:2] in ("r_", "l_") else body


# -- sampling primitives (geom frame) ---------------------------------------------------------------------
def _sphere_points(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0))
    phi = i * GOLDEN
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def _capsule(n: int, radius: float, half: float) -> tuple[np.ndarray, np.ndarray]:
    a_cyl, a_cap = 4 * math.pi * radius * half, 4 * math.pi * radius**2
    n_cyl = int(round(n * a_cyl / (a_cyl + a_cap)))
    i = np.arange(n_cyl) + 0.5
    z = -half + 2 * half * i / max(n_cyl, 1)
    phi = i * GOLDEN * 7.0  # spiral around the axis
    side_n = np.column_stack([np.cos(phi), np.sin(phi), np.zeros(n_cyl)])
    side_p = side_n * radius + np.column_stack([np.zeros((n_cyl, 2)), z])
    caps_n = _sphere_points(n - n_cyl)
    caps_p = caps_n * radius + np.where(caps_n[:, 2:3] >= 0, half, -half) * np.array([0, 0, 1.0])
    return np.vstack([side_p, caps_p]), np.vstack([side_n, caps_n])


def _box(n: int, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    faces = []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        area = 4 * half[u] * half[v]
        for sign in (-1.0, 1.0):
            faces.append((axis, sign, u, v, area))
    total = sum(f[4] for f in faces)
    pts, nrm = [], []
    for axis, sign, u, v, area in faces:
        k = n * area / total
        nu = max(1, int(round(math.sqrt(k * half[u] / half[v]))))
        nv = max(1, int(round(k / nu)))
        gu = (np.arange(nu) + 0.5) / nu * 2 - 1
        gv = (np.arange(nv) + 0.5) / nv * 2 - 1
        uu, vv = np.meshgrid(gu, gv, indexing="ij")
        p = np.zeros((uu.size, 3))
        p[:, u], p[:, v], p[:, axis] = uu.ravel() * half[u], vv.ravel() * half[v], sign * half[axis]
        normal = np.zeros((uu.size, 3))
        normal[:, axis] = sign
        pts.append(p)
        nrm.append(normal)
    return np.vstack(pts), np.vstack(nrm)


def _area(m: mujoco.MjModel, g: int) -> float:
    s = m.geom_size[g]
    kind = m.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return 4 * math.pi * s[0] ** 2
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return 4 * math.pi * s[0] * s[1] + 4 * math.pi * s[0] ** 2
    return 8 * (s[0] * s[1] + s[1] * s[2] + s[0] * s[2])


def _sample_geom(m: mujoco.MjModel, g: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    s = m.geom_size[g]
    kind = m.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        nrm = _sphere_points(n)
        return nrm * s[0], nrm
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return _capsule(n, s[0], s[1])
    return _box(n, s[:3])


def _signed_distance(m: mujoco.MjModel, d: mujoco.MjData, g: int, p: np.ndarray) -> np.ndarray:
    """Signed distance of world points to geom g (negative inside)."""
    local = (p - d.geom_xpos[g]) @ d.geom_xmat[g].reshape(3, 3)
    s = m.geom_size[g]
    kind = m.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.linalg.norm(local, axis=1) - s[0]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        z = np.clip(local[:, 2], -s[1], s[1])
        return np.linalg.norm(local - np.column_stack([np.zeros((len(z), 2)), z]), axis=1) - s[0]
    q = np.abs(local) - s[:3]
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


@dataclass
class Skin:
    """Receptors: `body[i]` (body id), `pos[i]` / `normal[i]` in that body's frame; grouped per body for queries."""

    body: np.ndarray
    pos: np.ndarray
    normal: np.ndarray
    spacing: dict[int, float]  # body id -> mean receptor spacing (m)
    body_names: dict[int, str]

    def __post_init__(self) -> None:
        self._members = {b: np.flatnonzero(self.body == b) for b in np.unique(self.body)}
        self._trees = {b: cKDTree(self.pos[idx]) for b, idx in self._members.items()}
        self._skinned = np.array(sorted(self._trees), dtype=np.int64)

    @property
    def count(self) -> int:
        return len(self.body)

    def per_body(self) -> dict[str, int]:
        return {self.body_names[b]: len(idx) for b, idx in self._members.items()}

    def touch(
        self,
        m: mujoco.MjModel,
        d: mujoco.MjData,
        contacts: np.ndarray,
        self_touch_only: bool = False,
        counts: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
        """Spread contact normal forces onto receptors: (active ids, forces N, per-body totals N).

        `contacts` is `tracking.contact_table` output; `d` must hold the kinematics of that instant. `counts`,
        an int array (len(contacts), 2) when given, receives per contact the receptors it lit on each of its two
        bodies (−1 where that body has no skin: the floor, the mattress).
        """
        totals: dict[str, float] = {}
        if counts is not None and len(contacts):
            bodies = m.geom_bodyid[contacts[:, :2].astype(np.int64)]
            counts[:] = np.where(np.isin(bodies, self._skinned), 0, -1)
        if len(contacts) == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0), totals
        values = np.zeros(len(self.body))
        for k, row in enumerate(contacts):
            g1, g2 = int(row[0]), int(row[1])
            b1, b2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
            fn = float(row[9])
            if fn <= 1e-9 or (self_touch_only and (_environment(m, b1) or _environment(m, b2))):
                continue
            pos, n, dist = row[2:5], row[5:8], float(row[8])
            for j, (body, point, outward) in enumerate(((b1, pos - n * dist / 2, n), (b2, pos + n * dist / 2, -n))):
                if body not in self._trees:
                    continue
                rot = d.xmat[body].reshape(3, 3)
                p_local = (point - d.xpos[body]) @ rot
                n_local = outward @ rot
                lit = self._spread(body, p_local, n_local, fn, values)
                if counts is not None:
                    counts[k, j] = lit
                name = self.body_names[body]
                totals[name] = totals.get(name, 0.0) + fn
        ids = np.flatnonzero(values > 0)
        return ids, values[ids], totals

    def _spread(self, body: int, p: np.ndarray, n: np.ndarray, force: float, out: np.ndarray) -> int:
        """Add one contact's force to `out`; returns how many receptors got a share."""
        s = self.spacing[body]
        members = self._members[body]
        tree = self._trees[body]
        near = np.array(tree.query_ball_point(p, 3 * s), dtype=np.int64)
        if near.size:
            near = near[self.normal[members[near]] @ n > 0]
        if near.size == 0:
            near = np.array([tree.query(p)[1]])
        dist = np.linalg.norm(self.pos[members[near]] - p, axis=1)
        w = np.maximum(0.0, 1.0 - dist / (2 * s))
        if w.sum() <= 0:
            w = np.zeros(len(near))
            w[np.argmin(dist)] = 1.0
        w /= w.sum()
        np.add.at(out, members[near], force * w)
        return int(np.count_nonzero(w))


def _environment(m: mujoco.MjModel, body: int) -> bool:
    """The floor and the movable mattress (a mocap body) are surroundings, not skin."""
    return body == 0 or int(m.body_mocapid[body]) >= 0


def build_skin(m: mujoco.MjModel, target: int = 5000, tolerance: float = 0.005) -> Skin:
    """Place about `target` receptors (within `tolerance`) over the body's collision geoms."""
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    geoms = [g for g in range(m.ngeom) if not _environment(m, int(m.geom_bodyid[g])) and m.geom_contype[g] != 0]
    names = {
        int(m.geom_bodyid[g]): mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])) for g in geoms
    }
    weight = {g: _area(m, g) / (SPACING_MM[_group(names[int(m.geom_bodyid[g])])] / 1000.0) ** 2 for g in geoms}
    total_w = sum(weight.values())
    request = float(target)
    for _ in range(6):
        bodies, pos, nrm = [], [], []
        for g in geoms:
            n = max(1, int(round(request * weight[g] / total_w)))
            p_geom, n_geom = _sample_geom(m, g, n)
            rot = d.geom_xmat[g].reshape(3, 3)
            world = d.geom_xpos[g] + p_geom @ rot.T
            keep = np.ones(len(world), bool)
            for other in geoms:
                if other != g:
                    keep &= _signed_distance(m, d, other, world) > -1e-4
            b = int(m.geom_bodyid[g])
            brot = d.xmat[b].reshape(3, 3)
            bodies.append(np.full(int(keep.sum()), b))
            pos.append((world[keep] - d.xpos[b]) @ brot)
            nrm.append((n_geom[keep] @ rot.T) @ brot)
        count = sum(len(x) for x in bodies)
        if abs(count - target) <= tolerance * target:
            break
        request *= target / count
    body = np.concatenate(bodies)
    areas: dict[int, float] = {}
    for g in geoms:
        areas[int(m.geom_bodyid[g])] = areas.get(int(m.geom_bodyid[g]), 0.0) + _area(m, g)
    spacing = {b: math.sqrt(areas[b] / max(1, int((body == b).sum()))) for b in areas}
    return Skin(body, np.vstack(pos), np.vstack(nrm), spacing, names)
