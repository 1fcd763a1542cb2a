"""pyCub's skin: 4,326 taxels from the real iCub calibration files, activated by short rays along their normals.

Semantics follow pyCub 1.3.1: each taxel (position + outward normal in its link frame; point clouds scaled by
1.05 about their centroid except the feet) casts a ray of `radius` metres along its normal; a hit on another body
(or another link of the robot) activates it with 1 − hitFraction (1 at the surface, → 0 at `radius`). Hits on
the taxel's own link are ignored; we also ignore its kinematic neighbours (pyCub's "allowed collisions"), which
pyCub only uses to decide whether to cast at all, so activations do not depend on that pre-filter. All rays of
all parts that pass the bounding-box pre-filter go into one `rayTestBatch` call.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: links a skin part never reports touching (itself and its neighbours), as in pyCub
NEIGHBOURS: dict[str, tuple[str, ...]] = {
    "r_hand": ("r_forearm",),
    "l_hand": ("l_forearm",),
    "r_forearm": ("r_hand", "r_upper_arm"),
    "l_forearm": ("l_hand", "l_upper_arm"),
    "r_upper_arm": ("r_forearm", "chest", "head"),
    "l_upper_arm": ("l_forearm", "chest", "head"),
    "chest": ("l_upper_arm", "r_upper_arm", "head"),
    "r_upper_leg": ("r_lower_leg", "r_foot"),
    "l_upper_leg": ("l_lower_leg", "l_foot"),
    "r_lower_leg": ("r_upper_leg", "r_foot"),
    "l_lower_leg": ("l_upper_leg", "l_foot"),
    "r_foot": ("r_upper_leg", "r_lower_leg"),
    "l_foot": ("l_upper_leg", "l_lower_leg"),
}


#: links whose boxes the pre-filter tests against (pyCub's list: the skin links plus the head)
TESTED_LINKS = tuple(NEIGHBOURS) + ("head",)


@dataclass
class SkinPart:
    name: str  # pyCub's file stem, e.g. "left_forearm"
    link: str  # URDF link, e.g. "l_forearm"
    points: np.ndarray  # (N, 3) link frame
    normals: np.ndarray  # (N, 3) unit, link frame


def read_pcd(path: Path) -> np.ndarray:
    """(N, 7) float32 rows x y z nx ny nz rgb of a binary PCD v0.7 file (the format pyCub ships)."""
    raw = path.read_bytes()
    end = raw.index(b"DATA binary\n") + len(b"DATA binary\n")
    header = raw[:end].decode("ascii").splitlines()
    fields = next(line.split()[1:] for line in header if line.startswith("FIELDS"))
    count = int(next(line.split()[1] for line in header if line.startswith("POINTS")))
    if fields[:6] != ["x", "y", "z", "normal_x", "normal_y", "normal_z"]:
        raise ValueError(f"{path}: unexpected PCD fields {fields}")
    return np.frombuffer(raw[end : end + 4 * len(fields) * count], dtype="<f4").reshape(count, len(fields))


def load_skin(cloud_dir: Path) -> list[SkinPart]:
    """All skin parts listed in pyCub's `config.txt` (part;link per line)."""
    parts = []
    for line in (cloud_dir / "config.txt").read_text().splitlines():
        if ";" not in line:
            continue
        name, link = (s.strip() for s in line.split(";", 1))
        rows = read_pcd(cloud_dir / f"{name}.pcd").astype(np.float64)
        points, normals = rows[:, :3], rows[:, 3:6]
        normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        if "foot" not in name:  # pyCub lifts the taxels slightly off the mesh (5 %) except on the soles
            centre = points.mean(axis=0)
            points = centre + 1.05 * (points - centre)
        parts.append(SkinPart(name, link, points, normals))
    return parts


def _overlap(a_min, a_max, b_min, b_max) -> bool:
    return bool(np.all(a_min <= b_max) and np.all(b_min <= a_max))


class Skin:
    """Taxel activations for one PyBullet robot; call `compute()` after each physics step."""

    def __init__(self, pb, client: int, robot: int, link_index: dict[str, int], cloud_dir: Path, radius: float,
                 self_touch_only: bool = False, other_bodies: tuple[int, ...] = ()) -> None:  # fmt: skip
        self.pb, self.client, self.robot = pb, client, robot
        self.parts = [p for p in load_skin(cloud_dir) if p.link in link_index]
        self.link_index = link_index
        self.radius = radius
        self.self_touch_only = self_touch_only
        self.other_bodies = other_bodies
        self.part_links = np.array([link_index[p.link] for p in self.parts])
        self.offsets = np.cumsum([0] + [len(p.points) for p in self.parts])
        self.n_taxels = int(self.offsets[-1])
        self.ignore = [
            {link_index[p.link]} | {link_index[n] for n in NEIGHBOURS.get(p.link, ()) if n in link_index}
            for p in self.parts
        ]
        self.tested = [link_index[n] for n in TESTED_LINKS if n in link_index]
        self.activations = np.zeros(self.n_taxels)
        self.rays_cast = 0

    def _world(self, part_i: int, state) -> tuple[np.ndarray, np.ndarray]:
        pos, quat = state[4], state[5]  # URDF link frame
        rot = np.array(self.pb.getMatrixFromQuaternion(quat)).reshape(3, 3)
        part = self.parts[part_i]
        return part.points @ rot.T + pos, part.normals @ rot.T

    def compute(self) -> np.ndarray:
        """(N,) activations in [0, 1] for all taxels, part after part (see `offsets`)."""
        pb, c = self.pb, self.client
        self.activations[:] = 0.0
        states = pb.getLinkStates(self.robot, self.part_links.tolist(), physicsClientId=c)
        boxes = {}
        for link in self.tested:
            lo, hi = pb.getAABB(self.robot, link, physicsClientId=c)
            boxes[link] = (np.array(lo), np.array(hi))
        others = []
        if not self.self_touch_only:
            for body in self.other_bodies:
                lo, hi = pb.getAABB(body, physicsClientId=c)
                others.append((np.array(lo), np.array(hi)))
        starts, ends, which = [], [], []
        for i in range(len(self.parts)):
            pts, nrm = self._world(i, states[i])
            lo, hi = pts.min(axis=0) - self.radius, pts.max(axis=0) + self.radius
            near = any(_overlap(lo, hi, *box) for link, box in boxes.items() if link not in self.ignore[i]) or any(
                _overlap(lo, hi, *box) for box in others
            )
            if near:
                starts.append(pts)
                ends.append(pts + self.radius * nrm)
                which.append(i)
        if not which:
            return self.activations
        froms, tos = np.vstack(starts), np.vstack(ends)
        hits = []
        for k in range(0, len(froms), 16000):  # PyBullet's per-call ray limit
            hits.extend(pb.rayTestBatch(froms[k : k + 16000], tos[k : k + 16000], numThreads=0, physicsClientId=c))
        self.rays_cast += len(froms)
        row = 0
        for i in which:
            n = len(self.parts[i].points)
            base = self.offsets[i]
            for j, hit in enumerate(hits[row : row + n]):
                body, link, fraction = hit[0], hit[1], hit[2]
                if body < 0:
                    continue
                if body == self.robot:
                    if link in self.ignore[i]:
                        continue
                elif self.self_touch_only:
                    continue
                self.activations[base + j] = 1.0 - fraction
            row += n
        return self.activations

    def part_slices(self) -> dict[str, slice]:
        return {p.link: slice(int(self.offsets[i]), int(self.offsets[i + 1])) for i, p in enumerate(self.parts)}
