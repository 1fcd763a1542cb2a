"""Closed-form initial joint angles from keypoint vectors (product-of-exponentials subproblems).

Every chain is solved in its base frame at the zero pose: a rotation about joint axes a_1..a_k (root-frame
axes at q = 0) maps the segment's zero-pose direction d0 to the target direction v. Two intersecting axes are
Paden-Kahan subproblem 2, one axis is subproblem 1. The order follows the kinematic tree:
root (pelvis frame from hips and trunk), torso (trunk direction, then shoulder line), arms (upper arm, then
forearm), legs (thigh, shank, foot), neck (head up, then ear line). See docs/embodiments/pycub.md.
"""

from __future__ import annotations

import math

import numpy as np
from egosim.keypoints import INDEX

from .kinematics import IcubKinematics


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross of two 3-vectors, term for term the same arithmetic, without np.cross's ~15 µs of set-up."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _norm(v: np.ndarray) -> float:
    """np.linalg.norm of a 3-vector (the same sqrt(v·v)), without its dispatch overhead."""
    return math.sqrt(float(v @ v))


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation matrix about a unit axis."""
    x, y, z = axis
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def subproblem1(axis: np.ndarray, p: np.ndarray, q: np.ndarray) -> float:
    """θ with rot(axis, θ) p as close as possible to q (angle between their projections on the axis plane)."""
    pp = p - axis * (axis @ p)
    qq = q - axis * (axis @ q)
    if _norm(pp) < 1e-9 or _norm(qq) < 1e-9:
        return 0.0
    return float(np.arctan2(axis @ _cross(pp, qq), pp @ qq))


def subproblem2(a1: np.ndarray, a2: np.ndarray, p: np.ndarray, q: np.ndarray) -> list[tuple[float, float]]:
    """(θ1, θ2) with rot(a1, θ1) rot(a2, θ2) p = q for unit p, q; both solutions (or the nearest when none)."""
    c12 = float(a1 @ a2)
    den = c12 * c12 - 1.0
    if abs(den) < 1e-9:  # parallel axes: one rotation does it all
        return [(subproblem1(a1, p, q), 0.0)]
    alpha = (c12 * (a2 @ p) - a1 @ q) / den
    beta = (c12 * (a1 @ q) - a2 @ p) / den
    cross = _cross(a1, a2)
    gamma_sq = (p @ p - alpha**2 - beta**2 - 2 * alpha * beta * c12) / (cross @ cross)
    gammas = [0.0] if gamma_sq <= 0 else [np.sqrt(gamma_sq), -np.sqrt(gamma_sq)]
    out = []
    for gamma in gammas:
        c = alpha * a1 + beta * a2 + gamma * cross
        out.append((subproblem1(a1, c, q), subproblem1(a2, p, c)))
    return out


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = _norm(v)
    return v / n if np.isfinite(n) and n > 1e-9 else None


def frame_from(right: np.ndarray, up: np.ndarray) -> np.ndarray | None:
    """Orthonormal frame [right, up', right x up'] with `up` orthogonalised against `right`."""
    r = _unit(right)
    if r is None:
        return None
    u = _unit(up - r * (r @ up))
    if u is None:
        return None
    return np.column_stack([r, u, _cross(r, u)])


class AnalyticSolver:
    """Initial angles for one frame of world keypoints (NaN = missing); joints without data keep `fallback`."""

    def __init__(self, kin: IcubKinematics) -> None:
        self.kin = kin
        self.zero = {name: kin.zero_keypoints[name] for name in kin.zero_keypoints}
        self.axes = {j: kin.axis(j) for j in kin.joints.names}
        self.lower, self.upper = kin.joints.lower, kin.joints.upper
        z = self.zero
        self.root_zero = frame_from(z["RHip"] - z["LHip"], z["Neck"] - z["MidHip"])

    def root_rotation(self, kp: np.ndarray) -> np.ndarray | None:
        """Pelvis frame: the robot's zero-pose hip line and trunk turned onto the input's."""
        g = lambda n: kp[INDEX[n]]  # noqa: E731
        f = frame_from(g("RHip") - g("LHip"), g("Neck") - g("MidHip"))
        if f is None:
            f = frame_from(g("RShoulder") - g("LShoulder"), g("Neck") - g("MidHip"))
        return None if f is None else f @ self.root_zero.T

    def _pick(self, joints: tuple[str, str], solutions: list[tuple[float, float]], prev: np.ndarray) -> None:
        """Choose the subproblem solution with the least limit violation, then nearest the previous angles."""
        idx = [self.kin.index(j) for j in joints]
        lo, hi = self.lower[idx], self.upper[idx]

        def wrap(th: np.ndarray) -> np.ndarray:  # the 2π-equivalent angle nearest the middle of the range
            mid = 0.5 * (lo + hi)
            return th - 2 * np.pi * np.round((th - mid) / (2 * np.pi))

        def score(th: np.ndarray) -> tuple[float, float]:
            violation = float(np.sum(np.maximum(lo - th, 0) + np.maximum(th - hi, 0)))
            return violation, float(np.sum((th - prev[idx]) ** 2))

        best = min((wrap(np.array(s)) for s in solutions), key=score)
        prev[idx] = best

    def solve(self, kp: np.ndarray, root: np.ndarray, fallback: np.ndarray) -> np.ndarray:
        """Joint angles (J,) for world keypoints `kp` (25, 3) given the root rotation."""
        q = fallback.copy()
        z, ax = self.zero, self.axes
        g = lambda n: kp[INDEX[n]]  # noqa: E731

        def target(a: str, b: str, frame: np.ndarray) -> np.ndarray | None:
            return _unit(frame.T @ (g(b) - g(a)))

        def zero_dir(a: str, b: str) -> np.ndarray:
            return _unit(z[b] - z[a])

        def rot_of(joints: tuple[str, ...]) -> np.ndarray:
            out = np.eye(3)
            for j in joints:
                out = out @ rotation(ax[j], q[self.kin.index(j)])
            return out

        def pair(joints: tuple[str, str], a: str, b: str, frame: np.ndarray, before: tuple[str, ...] = ()) -> bool:
            """Rotate segment a→b onto its target with two joints (subproblem 2), in `frame` after the joints
            `before` it; False when the target is missing."""
            v = target(a, b, frame)
            if v is None:
                return False
            w = rot_of(before).T @ v
            self._pick(joints, subproblem2(ax[joints[0]], ax[joints[1]], zero_dir(a, b), w), q)
            return True

        # torso: trunk direction (pitch, roll), then the shoulder line (yaw)
        pair(("torso_pitch", "torso_roll"), "MidHip", "Neck", root)
        v = target("LShoulder", "RShoulder", root)
        if v is not None:
            w = rot_of(("torso_pitch", "torso_roll")).T @ v
            self._pick(
                ("torso_yaw", "torso_yaw"),
                [(subproblem1(ax["torso_yaw"], zero_dir("LShoulder", "RShoulder"), w),) * 2],
                q,
            )
        chest = root @ rot_of(("torso_pitch", "torso_roll", "torso_yaw"))

        for s, S in (("l", "L"), ("r", "R")):
            # arm: upper arm (shoulder pitch, roll), then forearm (shoulder yaw, elbow)
            upper = (f"{s}_shoulder_pitch", f"{s}_shoulder_roll")
            if pair(upper, f"{S}Shoulder", f"{S}Elbow", chest):
                pair((f"{s}_shoulder_yaw", f"{s}_elbow"), f"{S}Elbow", f"{S}Wrist", chest, upper)
            # leg: thigh (hip pitch, roll), shank (hip yaw, knee), foot (ankle pitch, roll)
            thigh = (f"{s}_hip_pitch", f"{s}_hip_roll")
            shank = (f"{s}_hip_yaw", f"{s}_knee")
            if pair(thigh, f"{S}Hip", f"{S}Knee", root) and pair(shank, f"{S}Knee", f"{S}Ankle", root, thigh):
                pair((f"{s}_ankle_pitch", f"{s}_ankle_roll"), f"{S}Heel", f"{S}BigToe", root, thigh + shank)

        # neck: head "up" (pitch, roll) from the ear (or eye) line and the nose, then the lateral line (yaw)
        for a, b in (("LEar", "REar"), ("LEye", "REye")):
            lateral = _unit(chest.T @ (g(b) - g(a)))
            forward = _unit(chest.T @ (g("Nose") - 0.5 * (g(a) + g(b))))
            if lateral is None or forward is None:
                continue
            lat0 = zero_dir(a, b)
            fwd0 = _unit(z["Nose"] - 0.5 * (z[a] + z[b]))
            up, up0 = _unit(_cross(forward, lateral)), _unit(_cross(fwd0, lat0))
            if up is None or up0 is None:
                continue
            self._pick(("neck_pitch", "neck_roll"), subproblem2(ax["neck_pitch"], ax["neck_roll"], up0, up), q)
            w = rot_of(("neck_pitch", "neck_roll")).T @ lateral
            self._pick(("neck_yaw", "neck_yaw"), [(subproblem1(ax["neck_yaw"], lat0, w),) * 2], q)
            break
        return q
