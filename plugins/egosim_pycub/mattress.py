"""The iCub on the shared crib mattress (`egosim.support`): its underside as support patches, the mattress placed
from the motion, and the root height per frame at which the posed robot rests on it.

The replay drives the base kinematically (the retargeted root pose, reset every frame), so nothing in the
simulation can let the robot sink onto a surface: as for MIMo (`egosim_mimo.resting`) the rest is solved
quasi-statically instead. The underside comes from the collision geometry the skin and the contacts use (pyCub's
convex decompositions): per GRID_M cell of the floor plan the lowest surface point of the posed robot is a patch
of GRID_M² facing down, on its link (`UndersideSampler`). That is the Winkler integral of `egosim.support` over
the projected underside (what a mattress under the body presses). Per frame (every `stride`-th, interpolated
between) the posed body rests on a top at z = 0 (`rest_on_surface`, height only: the keypoints fix the posture and
the tilt); that gives how deep its lowest point sinks; the top is placed from the lowest points at rest
(`place_surface`); each frame's lift is then its rest with the top there, kept only where it is small (MAX_LIFT_M:
the robot lies on this mattress), low-passed at SMOOTHING_HZ. The robot is bigger than the infant it follows (the
report's hip-to-neck scale), so it lies on its own mattress height, not the infant's.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from egosim.support import (
    CRIB_MATTRESS,
    Mattress,
    SupportLoad,
    place_surface,
    rest_on_surface,
    smooth_series,
    support_load,
)
from scipy.spatial.transform import Rotation

from .meshes import read_obj

GRAVITY = 9.81  # m/s²

#: cell of the floor plan (m): per cell the lowest surface point is a downward patch of GRID_M²
GRID_M = 0.015
#: only surface within this of the posed lowest point can reach the mattress (m)
REACH_M = 0.06
#: a frame is lifted onto the mattress only when that takes less than this (m): beyond, it does not lie on it
MAX_LIFT_M = 0.04
#: low-pass of the lifts (Hz), as MIMo's: slower would keep the body off its rest (at 0.5 Hz the mattress carried
#: a median 1.19 body weights in the sample's still frames, at 1.5 Hz 1.01); the lift's motion reaches the head's
#: accelerometer (sample, still frames: median | |a| − g | 1.49 m/s² on a rigid floor, 1.58 on the mattress)
SMOOTHING_HZ = 1.5
#: rest solves per second of motion (every stride-th frame; the lifts are interpolated between)
REST_RATE_HZ = 10.0


@dataclass
class Underside:
    """Downward patches of the posed robot: world `points` (N, 3), `links` (N,) PyBullet link index of each."""

    points: np.ndarray
    links: np.ndarray

    @property
    def normals(self) -> np.ndarray:
        return np.tile([0.0, 0.0, -1.0], (len(self.points), 1))

    @property
    def areas(self) -> np.ndarray:
        return np.full(len(self.points), GRID_M**2)


#: surface sample density of the collision meshes (m² per point): several points in every GRID_M cell
SAMPLE_AREA_M2 = 6e-5


class UndersideSampler:
    """Points on the robot's collision meshes (pyCub's convex decompositions, as the replay's URDF names them),
    sampled once in each link's frame; `underside()` poses them and keeps, per GRID_M cell of the floor plan, the
    lowest one within REACH_M of the body's lowest point: the projected underside, counted once where convex
    pieces or links overlap."""

    def __init__(self, pb, client: int, robot: int, urdf: Path, link_index: dict[str, int]) -> None:
        self.pb, self.client, self.robot = pb, client, robot
        rng = np.random.default_rng(0)  # fixed: the same samples in every run
        links, points = [], []
        for node in ET.parse(urdf).getroot().iter("link"):
            if node.get("name") not in link_index:
                continue
            for collision in node.findall("collision"):
                mesh = collision.find("geometry/mesh")
                if mesh is None:
                    continue
                v, f = read_obj(Path(mesh.get("filename", "")))
                if not len(f):
                    continue
                v = v * np.array([float(x) for x in (mesh.get("scale") or "1 1 1").split()])
                origin = collision.find("origin")
                xyz = np.array((origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split(), float)
                rpy = np.array((origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split(), float)
                v = Rotation.from_euler("xyz", rpy).apply(v) + xyz
                a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
                area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
                count = np.floor(area / SAMPLE_AREA_M2 + rng.random(len(area))).astype(int)  # unbiased in area
                tri = np.repeat(np.arange(len(f)), count)
                u, w = rng.random((2, len(tri)))
                flip = u + w > 1  # uniform on the triangle
                u, w = np.where(flip, 1 - u, u), np.where(flip, 1 - w, w)
                points.append(a[tri] + u[:, None] * (b - a)[tri] + w[:, None] * (c - a)[tri])
                links.append(np.full(len(tri), link_index[node.get("name")]))
        self.points = np.vstack(points)
        self.links = np.concatenate(links)
        self.order = np.unique(self.links)
        self._slot = np.searchsorted(self.order, self.links)  # each point's link, as an index into `order`
        info = pb.getDynamicsInfo(robot, -1, physicsClientId=client)
        self._base_inertial = pb.invertTransform(info[3], info[4])  # base inertial frame -> URDF frame

    def _frames(self) -> tuple[np.ndarray, np.ndarray]:
        """(L, 3, 3) rotations and (L, 3) origins of the sampled links' URDF frames, in `order`."""
        pb, c = self.pb, self.client
        rot, pos = np.zeros((len(self.order), 3, 3)), np.zeros((len(self.order), 3))
        moving = [int(i) for i in self.order if i >= 0]
        states = pb.getLinkStates(self.robot, moving, computeForwardKinematics=1, physicsClientId=c)
        for k, i in enumerate(self.order.tolist()):
            if i < 0:
                p, q = pb.getBasePositionAndOrientation(self.robot, physicsClientId=c)
                p, q = pb.multiplyTransforms(p, q, *self._base_inertial)
            else:
                p, q = states[moving.index(i)][4:6]
            rot[k], pos[k] = np.array(pb.getMatrixFromQuaternion(q)).reshape(3, 3), p
        return rot, pos

    def underside(self) -> Underside:
        pb, c = self.pb, self.client
        bottoms = np.array([pb.getAABB(self.robot, int(i), physicsClientId=c)[0][2] for i in self.order])
        near = bottoms < bottoms.min() + REACH_M  # links wholly above the band cannot press
        rot, pos = self._frames()
        pick = np.flatnonzero(near[self._slot])
        k = self._slot[pick]
        local = self.points[pick]
        # heights first, then the whole position only of the points in the band (the same arithmetic)
        z = np.einsum("nj,nj->n", rot[k, 2], local) + pos[k, 2]
        band = np.flatnonzero(z < z.min() + REACH_M)
        k = k[band]
        world = np.einsum("nij,nj->ni", rot[k], local[band]) + pos[k]
        links = self.links[pick[band]]
        cell = np.floor(world[:, :2] / GRID_M).astype(np.int64)
        key = cell[:, 0] * 1_000_003 + cell[:, 1]
        first = np.lexsort((world[:, 2], key))
        keep = first[np.r_[True, key[first][1:] != key[first][:-1]]]  # the lowest point of each cell
        return Underside(world[keep], links[keep])


def robot_weight(pb, client: int, robot: int) -> float:
    """N: the robot's total mass (base and links) times g."""
    n = pb.getNumJoints(robot, physicsClientId=client)
    return GRAVITY * sum(pb.getDynamicsInfo(robot, i, physicsClientId=client)[0] for i in range(-1, n))


def centre_of_mass(pb, client: int, robot: int) -> np.ndarray:
    n = pb.getNumJoints(robot, physicsClientId=client)
    masses = np.array([pb.getDynamicsInfo(robot, i, physicsClientId=client)[0] for i in range(-1, n)])
    states = pb.getLinkStates(robot, list(range(n)), computeForwardKinematics=1, physicsClientId=client)
    centres = np.array([pb.getBasePositionAndOrientation(robot, physicsClientId=client)[0]] + [s[0] for s in states])
    return masses @ centres / masses.sum()


@dataclass
class Resting:
    """Where the mattress's top is (`height`, world z; `method` as `place_surface` says, or "given") and the lift
    of the root per frame (`lift`, (T,) m) that brings the posed robot to rest on it; `frames_on`: frames lying on
    it (lift within MAX_LIFT_M), `rest_frames`: frames it was placed from."""

    height: float
    lift: np.ndarray
    method: str
    rest_frames: int
    frames_on: int


def rest_on_mattress(pose, sampler: UndersideSampler, n_frames: int, fps: float, still: np.ndarray | None = None,
                     height: float | None = None, mattress: Mattress = CRIB_MATTRESS) -> Resting:  # fmt: skip
    """`pose(t)` puts the robot in frame t's retargeted pose. Places the mattress (unless `height` is given) and
    solves each frame's lift (see the module docstring)."""
    pb, client, robot = sampler.pb, sampler.client, sampler.robot
    weight = robot_weight(pb, client, robot)
    stride = max(1, int(round(fps / REST_RATE_HZ)))
    solved = np.unique(np.r_[np.arange(0, n_frames, stride), n_frames - 1])
    lowest = np.full(len(solved), np.nan)
    sink = np.full(len(solved), np.nan)  # how deep the lowest point sinks at rest
    raw = np.full(len(solved), np.nan)  # lift onto a top at z = 0
    dz = 0.0
    for k, t in enumerate(solved):
        pose(int(t))
        patches = sampler.underside()
        if not len(patches.points):
            continue
        low = float(patches.points[:, 2].min())
        rest = rest_on_surface(patches.points, patches.normals, patches.areas, centre_of_mass(pb, client, robot),
                               weight, 0.0, mattress, tilt=False, start=(dz - low, 0.0, 0.0))  # fmt: skip
        lowest[k], raw[k], sink[k] = low, rest.dz, -rest.dz - low
        dz = rest.dz + low  # warm start: the same depth below the next frame's lowest point
    if not np.isfinite(raw).any():
        return Resting(float(height or 0.0), np.zeros(n_frames), "none", 0, 0)
    if height is None:
        placed = place_surface(lowest, fps / stride, sink, None if still is None else np.asarray(still)[solved])
        height, method, at_rest = placed.height, placed.method, int(placed.rest_frames.sum())
    else:
        method, at_rest = "given", 0
    lift = raw + height  # the rest is the same with the top moved: translation invariance
    on = np.isfinite(lift) & (np.abs(lift) < MAX_LIFT_M)
    lift = np.where(on, lift, 0.0)
    # smoothed after the frames off the mattress are zeroed: the lift stays continuous into and out of them
    per_frame = smooth_series(np.interp(np.arange(n_frames), solved, lift), fps, SMOOTHING_HZ)
    on_frames = np.interp(np.arange(n_frames), solved, on.astype(float)) > 0.5
    return Resting(float(height), per_frame, method, at_rest, int(on_frames.sum()))


def link_loads(patches: Underside, height: float, mattress: Mattress = CRIB_MATTRESS) -> tuple[SupportLoad, dict]:
    """The mattress's quasi-static load on the posed robot and the upward force (N) on each link it presses."""
    load = support_load(patches.points, patches.normals, patches.areas, height, mattress)
    per_link: dict[int, float] = {}
    for link, force in zip(patches.links.tolist(), load.patch_forces.tolist()):
        if force > 0:
            per_link[link] = per_link.get(link, 0.0) + force
    return load, per_link
