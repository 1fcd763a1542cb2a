"""Per-frame bounded least-squares refinement on Pinocchio FK: keypoint directions and trunk-normalised positions.

Unknowns per frame: a root rotation increment ω (R = R0 · Exp(ω)) and the observed body joints. Residuals
(all scale-free, world frame):

* bone directions  w_b · (R u_ab(q) − û_ab) for the canonical bones and a few cross lines (hips, shoulders, eyes,
  ears, feet), where u_ab = unit(FK_b − FK_a);
* root-to-effector directions (MidHip → wrists, ankles, nose), the quantities of the relative-orientation metric;
* trunk-normalised positions  w_x · (R (FK_i − FK_MidHip)/‖FK_Neck − FK_MidHip‖ − (p_i − p_MidHip)/‖p_Neck − p_MidHip‖),
  i.e. the keypoints after the hip-to-neck scaling of the accuracy metric (CONTRACT §4), done per frame;
* smoothness  w_s · (x − x_prev)  (warm start: x_prev is the previous frame's solution);
* a weak posture prior  w_p · (q − q_rest)  that settles joints the data leave free (e.g. shoulder yaw of a straight arm).

Bounds are the URDF joint limits shrunk by a safety margin; `scipy.optimize.least_squares` (trust-region
reflective) keeps every iterate inside them, with analytic Jacobians from Pinocchio.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from egosim.keypoints import BONES, EFFECTORS, INDEX
from scipy.optimize import least_squares

from .kinematics import UNOBSERVED, IcubKinematics

#: direction pairs beyond the canonical bones: cross lines that fix roll/yaw, and the metric's root vectors
EXTRA_PAIRS: tuple[tuple[str, str], ...] = (
    ("LHip", "RHip"),
    ("LShoulder", "RShoulder"),
    ("LEye", "REye"),
    ("LEar", "REar"),
    ("LHeel", "LBigToe"),
    ("RHeel", "RBigToe"),
)
ROOT_PAIRS: tuple[tuple[str, str], ...] = tuple(("MidHip", e) for e in EFFECTORS)
#: relative weights of pairs whose direction depends more on where a dataset puts the keypoint than on the pose
#: (short face and foot segments); every other pair weighs 1
PAIR_WEIGHTS: dict[tuple[str, str], float] = {
    ("Neck", "Nose"): 0.5,
    ("LEye", "REye"): 0.5,
    ("LEar", "REar"): 0.5,
    ("LHeel", "LBigToe"): 0.5,
    ("RHeel", "RBigToe"): 0.5,
    **{
        pair: 0.1
        for s in "LR"
        for pair in (("Nose", f"{s}Eye"), (f"{s}Eye", f"{s}Ear"), (f"{s}BigToe", f"{s}SmallToe"))
    },
    **{pair: 0.3 for s in "LR" for pair in ((f"{s}Ankle", f"{s}Heel"), (f"{s}Ankle", f"{s}BigToe"))},
}


@dataclass
class Weights:
    bone: float = 1.0
    root: float = 1.0
    smooth: float = 0.05
    prior: float = 0.01
    #: trunk-normalised positions: (FK_i − FK_MidHip)/‖FK_Neck − FK_MidHip‖ against the same ratio of the input
    position: float = 3.0


def _skew(v: np.ndarray) -> np.ndarray:
    """(N, 3, 3) cross-product matrices of (N, 3) vectors."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return out


class Refiner:
    """Bounded least squares for one frame at a time; keeps the previous solution for warm starts."""

    def __init__(self, kin: IcubKinematics, margin_rad: float, weights: Weights | None = None) -> None:
        self.kin = kin
        self.w = weights or Weights()
        names = kin.joints.names
        self.free = np.array([n not in UNOBSERVED for n in names])
        self.free_idx = np.flatnonzero(self.free)
        lo, hi = kin.joints.lower + margin_rad, kin.joints.upper - margin_rad
        self.lower, self.upper = lo, hi
        self.pairs = tuple(dict.fromkeys(tuple(BONES) + EXTRA_PAIRS))
        self.pair_idx = np.array([(INDEX[a], INDEX[b]) for a, b in self.pairs + ROOT_PAIRS])
        self.pair_w = np.array(
            [self.w.bone * PAIR_WEIGHTS.get(p, 1.0) for p in self.pairs] + [self.w.root] * len(ROOT_PAIRS)
        )

    def clip(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.lower, self.upper)

    def _targets(self, kp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        vec = kp[self.pair_idx[:, 1]] - kp[self.pair_idx[:, 0]]
        n = np.linalg.norm(vec, axis=1)
        ok = np.isfinite(n) & (n > 1e-6)
        unit = np.zeros_like(vec)
        unit[ok] = vec[ok] / n[ok, None]
        return unit, ok

    def solve(
        self,
        kp: np.ndarray,
        rot0: np.ndarray,
        q0: np.ndarray,
        rot_prev: np.ndarray | None,
        q_prev: np.ndarray | None,
        max_nfev: int = 30,
        trunk: float = 1.0,
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Refine (root rotation, joints) for one frame of world keypoints. Returns (R, q, final cost).

        `trunk` is the input's ‖Neck − MidHip‖ in this frame (metres; the session mean when either is missing)."""
        targets, ok = self._targets(kp)
        mid = kp[INDEX["MidHip"]]
        rel = kp - mid
        pos_ok = np.isfinite(rel).all(axis=1) & np.isfinite(mid).all()
        pos_ok[INDEX["MidHip"]] = False
        pos_idx = np.flatnonzero(pos_ok) if self.w.position > 0 else np.zeros(0, dtype=int)
        w_pos = self.w.position
        rel_n = rel / max(trunk, 1e-6)
        w_pair = np.where(ok, self.pair_w, 0.0)
        fi = self.free_idx
        q_fixed = self.clip(q0)
        rest = self.clip(self.kin.rest)
        # Smoothness on the root: reference rotation expressed as an increment of rot0.
        w_prev = None if rot_prev is None else pin.log3(rot0.T @ rot_prev)
        qp = None if q_prev is None else q_prev[fi]
        ws, wp = self.w.smooth, self.w.prior
        pairs = self.pair_idx

        def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            q = q_fixed.copy()
            q[fi] = x[3:]
            return rot0 @ pin.exp3(x[:3]), q

        def fun_jac(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            rot, q = unpack(x)
            pos, jac = self.kin.keypoints_and_jacobians(q)
            vec = pos[pairs[:, 1]] - pos[pairs[:, 0]]
            length = np.maximum(np.linalg.norm(vec, axis=1), 1e-9)
            u = vec / length[:, None]
            res_dir = (u @ rot.T - targets) * w_pair[:, None]
            # d(R u)/dq = R (I - u u^T)/L (J_b - J_a);  d(R0 Exp(ω) u)/dω = -R [u]x Jr(ω)
            proj = (np.eye(3)[None] - u[:, :, None] * u[:, None, :]) / length[:, None, None]
            dj = jac[pairs[:, 1]][:, :, fi] - jac[pairs[:, 0]][:, :, fi]
            jq = np.einsum("ij,njk,nkl->nil", rot, proj, dj) * w_pair[:, None, None]
            jr = -np.einsum("ij,njk->nik", rot, _skew(u)) @ pin.Jexp3(x[:3])
            jr = jr * w_pair[:, None, None]
            rows = [res_dir.reshape(-1)]
            jac_rows = [np.concatenate([jr, jq], axis=2).reshape(-1, 3 + len(fi))]
            if len(pos_idx):
                # positions in trunk units on both sides: scale-free, and the hip-to-neck scaling of the metric
                mh, nk = INDEX["MidHip"], INDEX["Neck"]
                local = pos[pos_idx] - pos[mh]
                trunk_vec = pos[nk] - pos[mh]
                length_r = max(float(np.linalg.norm(trunk_vec)), 1e-9)
                rows.append((w_pos * (local @ rot.T / length_r - rel_n[pos_idx])).reshape(-1))
                d_len = trunk_vec @ (jac[nk][:, fi] - jac[mh][:, fi]) / length_r  # (F,)
                d_local = (jac[pos_idx][:, :, fi] - jac[mh][None, :, fi]) / length_r - local[
                    :, :, None
                ] * d_len / length_r**2
                jpq = w_pos * np.einsum("ij,njk->nik", rot, d_local)
                jpr = -(w_pos / length_r) * np.einsum("ij,njk->nik", rot, _skew(local)) @ pin.Jexp3(x[:3])
                jac_rows.append(np.concatenate([jpr, jpq], axis=2).reshape(-1, 3 + len(fi)))
            n = 3 + len(fi)
            if qp is not None:
                rows.append(ws * np.concatenate([x[:3] - w_prev, x[3:] - qp]))
                jac_rows.append(ws * np.eye(n))
            rows.append(wp * (x[3:] - rest[fi]))
            jac_rows.append(np.hstack([np.zeros((len(fi), 3)), wp * np.eye(len(fi))]))
            return np.concatenate(rows), np.vstack(jac_rows)

        cache: dict[str, tuple[bytes, tuple[np.ndarray, np.ndarray]]] = {}

        def evaluate(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = x.tobytes()
            if cache.get("x", (None,))[0] != key:
                cache["x"] = (key, fun_jac(x))
            return cache["x"][1]

        lo = np.concatenate([np.full(3, -np.pi), self.lower[fi]])
        hi = np.concatenate([np.full(3, np.pi), self.upper[fi]])
        x0 = np.concatenate([np.zeros(3), np.clip(q_fixed[fi], lo[3:] + 1e-9, hi[3:] - 1e-9)])
        result = least_squares(
            lambda x: evaluate(x)[0],
            x0,
            jac=lambda x: evaluate(x)[1],
            bounds=(lo, hi),
            method="trf",
            x_scale=1.0,
            max_nfev=max_nfev,
            xtol=1e-6,
            ftol=1e-8,
        )
        rot, q = unpack(result.x)
        return rot, q, float(result.cost)

    def cost(self, kp: np.ndarray, rot: np.ndarray, q: np.ndarray) -> float:
        """Data term only (the pair residuals), to compare starting points."""
        targets, ok = self._targets(kp)
        pos = self.kin.keypoints(q)
        vec = pos[self.pair_idx[:, 1]] - pos[self.pair_idx[:, 0]]
        u = vec / np.maximum(np.linalg.norm(vec, axis=1), 1e-9)[:, None]
        res = (u @ rot.T - targets) * np.where(ok, self.pair_w, 0.0)[:, None]
        return float(0.5 * np.sum(res**2))
