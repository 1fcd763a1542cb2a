"""Per-frame bounded least-squares refinement on Pinocchio FK: keypoint directions and trunk-normalised positions.

Unknowns per frame: a root rotation increment ω (R = R0 · Exp(ω)) and the observed body joints. Residuals
(all scale-free, world frame):

* bone directions  w_b · (R u_ab(q) − û_ab) for the canonical bones and a few cross lines (hips, shoulders, feet),
  where u_ab = unit(FK_b − FK_a);
* root-to-effector directions (MidHip → wrists, ankles, nose), the quantities of the relative-orientation metric;
* head orientation  w_h · (same, for directions inside the face: the ear line, the eye line, ears → eyes and
  ears → nose, between keypoint midpoints): they turn with the head alone, whatever the body's proportions;
* trunk-normalised positions  w_x · (R (FK_i − FK_MidHip)/‖FK_Neck − FK_MidHip‖ − (p_i − p_MidHip)/‖p_Neck − p_MidHip‖),
  i.e. the keypoints after the hip-to-neck scaling of the accuracy metric (CONTRACT §4), done per frame, for
  every keypoint but the face's;
* smoothness  w_s · (x − x_prev)  (warm start: x_prev is the previous frame's solution);
* a weak posture prior  w_p · (q − q_rest)  that settles joints the data leave free (e.g. shoulder yaw of a straight arm).

Why the face is held by its own directions and not by positions, nor by Neck → Nose: an infant's neck is short and
its head large against its trunk (the sample's Neck → Nose is 0.40 trunk lengths, the iCub's 0.44 with its head
upright; the robot's ear line is 0.49 trunk lengths against the infant's 0.61). Matching the face's trunk-normalised
positions, or the Neck → Nose direction, pitched the iCub's head forward onto its −40° neck bound in 147 of 150
frames of the sample, 32–38° away from where the infant's face pointed. Directions inside the face do not depend on
those proportions: the iCub's face keypoints sit on its head as a child's do (ears → eyes 7° above the gaze for
the iCub, 8° for the MIMo-like infant; ears → nose 13° and 12° below it), so matching them turns the head as the
infant's is turned (see `head.py` for how this is checked).

Bounds are the URDF joint limits shrunk by a safety margin; a bounded Levenberg-Marquardt (`bounded_lm`; the
clearance stage: `scipy.optimize.least_squares`, trust-region reflective) keeps every iterate inside them, with
analytic Jacobians from Pinocchio.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from egosim.keypoints import BONES, EFFECTORS, INDEX
from scipy.optimize import least_squares

from . import clearance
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
#: directions inside the face, between keypoint midpoints (from, to): they fix the head's orientation
HEAD_DIRECTIONS: tuple[tuple[tuple[str, ...], tuple[str, ...]], ...] = (
    (("LEar",), ("REar",)),
    (("LEye",), ("REye",)),
    (("LEar", "REar"), ("LEye", "REye")),
    (("LEar", "REar"), ("Nose",)),
)
#: keypoints left out of the trunk-normalised position term (their positions carry the head's size, see above)
FACE: frozenset[str] = frozenset({"Nose", "LEye", "REye", "LEar", "REar"})
#: relative weights of pairs whose direction depends more on where a dataset puts the keypoint than on the pose
#: (short face and foot segments); every other pair weighs 1
PAIR_WEIGHTS: dict[tuple[str, str], float] = {
    # where the nose sits against the neck and hips depends on the head's size and the neck's length: a weak hint
    # of the head's pitch where the face's own directions are missing (HEAD_DIRECTIONS hold it otherwise)
    ("Neck", "Nose"): 0.1,
    ("MidHip", "Nose"): 0.1,
    # the eye and ear lines are head directions (HEAD_DIRECTIONS), weighed there
    ("LEye", "REye"): 0.0,
    ("LEar", "REar"): 0.0,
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
    #: head orientation: the directions inside the face (HEAD_DIRECTIONS)
    head: float = 1.0
    #: forearm–thigh clearance (`clearance`), where the refiner is given the input's limb radii
    clearance: float = 20.0


def _skew(v: np.ndarray) -> np.ndarray:
    """(N, 3, 3) cross-product matrices of (N, 3) vectors."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    out[:, 1, 0], out[:, 2, 0], out[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return out


def bounded_lm(evaluate, x0: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_nfev: int, xtol: float = 1e-6,
               ftol: float = 1e-8, damping: float = 0.03) -> tuple[np.ndarray, float]:  # fmt: skip
    """Bounded Levenberg-Marquardt on `evaluate(x)` = (residuals, Jacobian); returns (x, ½‖r‖²).

    Each step solves (JᵀJ + λ diag(JᵀJ)) δ = −Jᵀr for the variables not held by a bound (a variable on a bound
    whose gradient points outwards stays there), clips x + δ into [lo, hi] and is kept only if the cost falls
    (then λ / 3, else λ · 4). Stops after `max_nfev` evaluations, or when a kept step moves x by less than `xtol`
    relative or lowers the cost by less than `ftol` relative. Per frame it reaches the cost scipy's TRF reaches
    in the same evaluations (on the sample's first 400 frames: 0.4911 vs 0.4916), at ~half the overhead: no SVD
    and no reflective scaling per step.
    """
    x = x0.copy()
    r, jac = evaluate(x)
    cost = 0.5 * float(r @ r)
    lam = damping
    nfev = 1
    while nfev < max_nfev:
        a = jac.T @ jac
        g = jac.T @ r
        # variables on a bound that the gradient pushes outwards stay there (the rest take the LM step)
        free = ~(((x <= lo + 1e-12) & (g > 0)) | ((x >= hi - 1e-12) & (g < 0)))
        af = a[np.ix_(free, free)]
        step = np.zeros_like(x)
        step[free] = np.linalg.solve(af + lam * np.diag(np.maximum(np.diag(af), 1e-9)), -g[free])
        x_new = np.clip(x + step, lo, hi)
        r_new, jac_new = evaluate(x_new)
        nfev += 1
        cost_new = 0.5 * float(r_new @ r_new)
        if cost_new < cost:
            moved = float(np.linalg.norm(x_new - x))
            done = moved < xtol * (xtol + float(np.linalg.norm(x))) or cost - cost_new < ftol * cost
            x, r, jac, cost = x_new, r_new, jac_new, cost_new
            lam = max(lam / 3.0, 1e-12)
            if done:
                break
        else:
            lam *= 4.0
    return x, cost


class Refiner:
    """Bounded least squares for one frame at a time; keeps the previous solution for warm starts."""

    def __init__(self, kin: IcubKinematics, margin_rad: float, weights: Weights | None = None,
                 input_radii: tuple[float, float] | None = None) -> None:  # fmt: skip
        """`input_radii`: the input's (forearm, thigh) radii in metres, for the clearance term (None: off)."""
        self.kin = kin
        self.input_radii = None if input_radii is None else float(sum(input_radii))
        self.w = weights or Weights()
        names = kin.joints.names
        self.free = np.array([n not in UNOBSERVED for n in names])
        self.free_idx = np.flatnonzero(self.free)
        lo, hi = kin.joints.lower + margin_rad, kin.joints.upper - margin_rad
        self.lower, self.upper = lo, hi
        self.pairs = tuple(dict.fromkeys(tuple(BONES) + EXTRA_PAIRS))
        self.pair_idx = np.array([(INDEX[a], INDEX[b]) for a, b in self.pairs + ROOT_PAIRS])
        # every direction term as a row of coefficients on the 25 keypoints: vec = coef @ positions
        heads = [([INDEX[n] for n in a], [INDEX[n] for n in b]) for a, b in HEAD_DIRECTIONS]
        self.coef = np.zeros((len(self.pair_idx) + len(heads), len(INDEX)))
        for row, (a, b) in enumerate(self.pair_idx):
            self.coef[row, a], self.coef[row, b] = -1.0, 1.0
        for row, (a, b) in enumerate(heads, start=len(self.pair_idx)):
            self.coef[row, a] -= 1.0 / len(a)
            self.coef[row, b] += 1.0 / len(b)
        self.pair_w = np.array(
            [self.w.bone * PAIR_WEIGHTS.get(p, 1.0) for p in self.pairs]
            + [self.w.root * PAIR_WEIGHTS.get(p, 1.0) for p in ROOT_PAIRS]
            + [self.w.head] * len(heads)
        )
        self.position_mask = np.array([n not in FACE for n in INDEX])  # keypoints the position term uses
        self.arm_mask = np.array([names[i].split("_", 1)[1].startswith(("shoulder", "elbow")) for i in self.free_idx])

    def clip(self, q: np.ndarray) -> np.ndarray:
        return np.clip(q, self.lower, self.upper)

    def _targets(self, kp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        seen = np.isfinite(kp).all(axis=1)
        vec = self.coef @ np.where(seen[:, None], kp, 0.0)
        n = np.linalg.norm(vec, axis=1)
        ok = (np.abs(self.coef[:, ~seen]).sum(axis=1) == 0) & (n > 1e-6)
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
        pos_ok = np.isfinite(rel).all(axis=1) & np.isfinite(mid).all() & self.position_mask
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
        coef = self.coef
        # clearance: the input's forearm–thigh surface gaps (trunk lengths, at least 0) the robot must keep
        g_min = None
        mh, nk = INDEX["MidHip"], INDEX["Neck"]
        if self.input_radii is not None and self.w.clearance > 0:
            g_in = clearance.gaps(kp, self.input_radii, trunk)
            g_min = np.where(np.isfinite(g_in), np.maximum(g_in, 0.0), np.nan)
            if not np.isfinite(g_min).any():
                g_min = None
        wc = self.w.clearance

        def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            q = q_fixed.copy()
            q[fi] = x[3:]
            return rot0 @ pin.exp3(x[:3]), q

        n = 3 + len(fi)
        # the rows that do not depend on x: smoothness and posture Jacobians
        static_jac = [ws * np.eye(n)] if qp is not None else []
        static_jac.append(np.hstack([np.zeros((len(fi), 3)), wp * np.eye(len(fi))]))
        w_col = w_pair[:, None, None]

        def fun_jac(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            rot, q = unpack(x)
            pos, jac = self.kin.keypoints_and_jacobians(q)
            jac = jac[:, :, fi]  # (25, 3, F)
            vec = coef @ pos
            length = np.maximum(np.sqrt(np.einsum("ni,ni->n", vec, vec)), 1e-9)
            u = vec / length[:, None]
            ur = u @ rot.T
            res_dir = (ur - targets) * w_pair[:, None]
            # d(R u)/dq = R (I - u u^T)/L (coef J);  d(R0 Exp(ω) u)/dω = -R [u]x Jr(ω) = -[R u]x R Jr(ω)
            dj = (coef @ jac.reshape(len(pos), -1)).reshape(len(coef), 3, -1)
            udj = np.einsum("ni,nik->nk", u, dj)
            jq = np.matmul(rot, (dj - u[:, :, None] * udj[:, None, :]) / length[:, None, None]) * w_col
            rj = rot @ pin.Jexp3(x[:3])
            jr = -np.matmul(_skew(ur), rj) * w_col
            rows = [res_dir.reshape(-1)]
            jac_rows = [np.concatenate([jr, jq], axis=2).reshape(-1, n)]
            if len(pos_idx):
                # positions in trunk units on both sides: scale-free, and the hip-to-neck scaling of the metric
                local = pos[pos_idx] - pos[mh]
                trunk_vec = pos[nk] - pos[mh]
                length_r = max(float(np.sqrt(trunk_vec @ trunk_vec)), 1e-9)
                local_r = local @ rot.T
                rows.append((w_pos * (local_r / length_r - rel_n[pos_idx])).reshape(-1))
                d_len = trunk_vec @ (jac[nk] - jac[mh]) / length_r  # (F,)
                d_local = (jac[pos_idx] - jac[mh][None]) / length_r - local[:, :, None] * d_len / length_r**2
                jpq = w_pos * np.matmul(rot, d_local)
                jpr = -(w_pos / length_r) * np.matmul(_skew(local_r), rj)
                jac_rows.append(np.concatenate([jpr, jpq], axis=2).reshape(-1, n))
            if stage["clear"]:
                gap, d_gap = clearance.gaps_and_jacobian(pos, jac, np.arange(len(fi)))
                short = np.isfinite(g_min) & (gap < g_min)
                rows.append(wc * np.where(short, g_min - gap, 0.0))
                jac_rows.append(np.hstack([np.zeros((len(gap), 3)), -wc * np.where(short[:, None], d_gap, 0.0)]))
            if qp is not None:
                rows.append(ws * np.concatenate([x[:3] - w_prev, x[3:] - qp]))
            rows.append(wp * (x[3:] - rest[fi]))
            return np.concatenate(rows), np.vstack(jac_rows + static_jac)

        cache: dict[str, tuple[bytes, tuple[np.ndarray, np.ndarray]]] = {}
        stage = {"clear": False}  # the clearance rows join in the second stage only

        def evaluate(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            key = x.tobytes()
            if cache.get("x", (None,))[0] != key:
                cache["x"] = (key, fun_jac(x))
            return cache["x"][1]

        lo = np.concatenate([np.full(3, -np.pi), self.lower[fi]])
        hi = np.concatenate([np.full(3, np.pi), self.upper[fi]])
        x0 = np.concatenate([np.zeros(3), np.clip(q_fixed[fi], lo[3:] + 1e-9, hi[3:] - 1e-9)])
        x, cost = bounded_lm(evaluate, x0, lo, hi, max_nfev)
        if g_min is not None:
            # Second stage, only where a forearm came closer to a thigh than the input's: the arm joints alone
            # move, from the first stage's solution, with the clearance rows added (the trunk, legs and head keep
            # what the data gave them; a hinge among all the residuals cost the others their convergence).
            fk = self.kin.keypoints(unpack(x)[1])
            gap = clearance.gaps(fk, clearance.ROBOT_RADII_M, float(np.linalg.norm(fk[nk] - fk[mh])))
            if np.any(np.isfinite(g_min) & (gap < g_min - 1e-3)):
                stage["clear"] = True
                cache.clear()
                arms = 3 + np.flatnonzero(self.arm_mask)
                base = x.copy()

                def full(xa: np.ndarray) -> np.ndarray:
                    out = base.copy()
                    out[arms] = xa
                    return out

                second = least_squares(lambda xa: evaluate(full(xa))[0], np.clip(x[arms], lo[arms], hi[arms]),
                                       jac=lambda xa: evaluate(full(xa))[1][:, arms], bounds=(lo[arms], hi[arms]),
                                       method="trf", x_scale=1.0, max_nfev=max_nfev, xtol=1e-6, ftol=1e-8)  # fmt: skip
                x, cost = full(second.x), float(second.cost)
        rot, q = unpack(x)
        return rot, q, cost

    def cost(self, kp: np.ndarray, rot: np.ndarray, q: np.ndarray) -> float:
        """Data term only (the pair residuals), to compare starting points."""
        targets, ok = self._targets(kp)
        pos = self.kin.keypoints(q)
        vec = self.coef @ pos
        u = vec / np.maximum(np.linalg.norm(vec, axis=1), 1e-9)[:, None]
        res = (u @ rot.T - targets) * np.where(ok, self.pair_w, 0.0)[:, None]
        return float(0.5 * np.sum(res**2))
