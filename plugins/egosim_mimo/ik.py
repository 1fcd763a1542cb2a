"""Per-frame position IK of all keypoint sites: damped Gauss-Newton with joint limits, warm-started.

Unknowns z: root translation (world), root rotation increment (axis-angle in the root frame, as MuJoCo's
free joint) and the independent hinges (MIMo's slaved trunk joints follow their masters; eye joints are not
observable from body keypoints and stay out). Each frame minimises

    Σ_k ‖p_k(z) − t_k‖² + λ_post ‖q − q_rest‖² + λ_smooth ‖q − q_prev‖²   (+ tiny Levenberg damping)

over the keypoints seen in that frame. Every iteration runs one `mj_kinematics` for the residual; the
Jacobian (`mj_comPos` + one `mj_jacSite` per seen site, written straight into one buffer — cheaper here than
any numpy construction, whose per-call overhead dominates at this size) and the Cholesky factor of the normal
equations are refreshed every `REFRESH_EVERY` iterations or after a failed step (chord Gauss-Newton). Steps
are capped (`MAX_STEP`), halved when the cost rises, and kept inside the joint ranges by a small active-set
loop. Iterations stop when no keypoint moves more than `tolerance` (not a fixed count). `solve_sequence`
warm-starts each frame by extrapolating the two previous ones and retries frames that fell into a local
minimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from egosim.keypoints import BODY_25
from scipy.linalg.lapack import dposv as _dposv
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs

from egosim_mimo.model import BodyModel

#: BODY_25 keypoints of the trunk (pelvis and shoulder girdle), which place the root at a cold start.
TRUNK_KEYPOINTS = np.isin(np.array(BODY_25), ("MidHip", "RHip", "LHip", "Neck", "RShoulder", "LShoulder"))
#: Levenberg damping added to the normal equations (relative to their scale, which is ~1e-2 for hinges).
DAMPING = 1e-9
#: Posture weight of hinges that move no keypoint site (their Jacobian column is zero in every pose).
UNOBSERVED_POSTURE_WEIGHT = 1e-3
#: Posture weight of the trunk's hinges (TRUNK_HINGES), as strong as the default pull towards the previous
#: frame: their split settles within a few frames, and it stays small against any keypoint's pull (10° of
#: trunk bend costs what 1.7 mm of one keypoint's error does).
TRUNK_POSTURE_WEIGHT = 1e-4
TRUNK_HINGES = ("hip_lean1", "hip_rot1", "hip_bend1", "hip_lean2", "hip_rot2", "hip_bend2", "chest_lean", "chest_rot")
#: Largest hinge or root-rotation change per iteration (rad): a trust region against wild Gauss-Newton steps.
MAX_STEP = 0.35
#: Step halvings tried when an iteration increases the cost.
MAX_HALVINGS = 4
#: When a step fails after MAX_HALVINGS, damping of each of these × the mean curvature is added in turn and
#: the step retried from a fresh Jacobian, before the frame stops.
BOOST_DAMPING = (1e-6, 1e-3, 1.0)
#: Iterations between Jacobian refreshes (chord Gauss-Newton); a failed step refreshes it at once.
REFRESH_EVERY = 3
#: A joint within this many radians of a limit counts as a limit hit (MIMo's proprioceptive margin).
LIMIT_MARGIN = 0.035


@dataclass
class FrameResult:
    iterations: int
    converged: bool
    residual_m: float  # RMS keypoint distance to the (valid) targets


def _moved(
    pos: np.ndarray, quat: np.ndarray, q: np.ndarray, dz: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State after step dz (root angular velocity is in the root frame, as in MuJoCo)."""
    new_quat = quat.copy()
    mujoco.mju_quatIntegrate(new_quat, dz[3:6], 1.0)
    mujoco.mju_normalize4(new_quat)
    return pos + dz[0:3], new_quat, q + dz[6:]


def _spd_solve(h: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Solve the symmetric positive definite normal equations (Cholesky; far less overhead than numpy's LU)."""
    _, x, info = _dposv(h, g)
    if info != 0:
        return np.linalg.lstsq(h, g, rcond=None)[0]
    return x


def kabsch_quat(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Rotation (wxyz) that best maps centred `src` points onto centred `dst` points."""
    h = (src - src.mean(0)).T @ (dst - dst.mean(0))
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, rot.ravel())
    return q


class KeypointIK:
    """Fits the model's keypoint sites to targets frame by frame."""

    def __init__(
        self,
        model: mujoco.MjModel,
        body: BodyModel,
        *,
        posture_weight: float = 1e-7,
        smoothness_weight: float = 1e-4,
        trunk_posture_weight: float = TRUNK_POSTURE_WEIGHT,
        tolerance: float = 1e-4,
        max_iterations: int = 30,
    ) -> None:
        self.m = model
        self.d = mujoco.MjData(model)
        self.smoothness_weight = smoothness_weight
        self.tolerance = tolerance  # metres
        self.max_iterations = max_iterations
        self.site_ids = np.array([model.site(n).id for n in body.keypoint_sites])
        self.root_jnt = model.joint("root").id
        # hinges in model order: their qpos is the contiguous block after the free root
        self.hinge_names = sorted(body.joint_names, key=lambda n: model.joint(n).qposadr[0])
        self.hinge_ids = np.array([model.joint(n).id for n in self.hinge_names])
        self.hinge_qadr = model.jnt_qposadr[self.hinge_ids]
        if not np.array_equal(self.hinge_qadr, np.arange(7, 7 + len(self.hinge_ids))):
            raise ValueError("expected a free root followed by hinges only")
        eyes = {n for trio in body.eye_joints.values() for n in trio}
        self.ind_names = [n for n in self.hinge_names if n not in body.slaved and n not in eyes]
        index = {n: i for i, n in enumerate(self.hinge_names)}
        self.ind_hinge = np.array([index[n] for n in self.ind_names])
        # hinge angles = coupling @ independent angles (slaves follow masters, eyes stay 0 here)
        n_h, n_i = len(self.hinge_names), len(self.ind_names)
        self.coupling = np.zeros((n_h, n_i))
        ind_index = {n: i for i, n in enumerate(self.ind_names)}
        for n, i in ind_index.items():
            self.coupling[index[n], i] = 1.0
        for slave, (master, coef) in body.slaved.items():
            self.coupling[index[slave], ind_index[master]] = coef
        self.lower = model.jnt_range[self.hinge_ids[self.ind_hinge], 0].copy()
        self.upper = model.jnt_range[self.hinge_ids[self.ind_hinge], 1].copy()
        self.rest = np.clip(model.qpos_spring[self.hinge_qadr[self.ind_hinge]], self.lower, self.upper)
        # IK works on all model sites in model order (one slice, no gather); BODY_25 targets are scattered in
        self.n_all_sites = model.nsite
        self._full = np.zeros((3 * model.nsite, model.nv))
        self._tgt = np.zeros((model.nsite, 3))
        self._keypoint_sites = [int(i) for i in self.site_ids]
        self._pattern = b""
        self._site_valid = np.zeros(model.nsite, dtype=bool)
        dof = model.jnt_dofadr[self.hinge_ids]
        self._cols = np.concatenate([np.arange(6), dof[self.ind_hinge]])
        self._slaves = [(int(dof[index[s]]), 6 + ind_index[mst], coef) for s, (mst, coef) in body.slaved.items()]
        self.n = 6 + n_i
        self.reset()
        self.unobserved = self._unobserved_hinges()
        # joints no keypoint can see (wrist rotations, mitten fingers) are held firmly at the relaxed pose
        self.posture = np.where(self.unobserved, UNOBSERVED_POSTURE_WEIGHT, posture_weight)
        # the trunk's hinges lie in series along the spine: the pelvis and shoulder keypoints see their sum, not
        # how it is split, and against the smoothness prior alone the split drifts (lumbar twist -15° against
        # chest twist +11° on the scripted session, turning the belly a centimetre under a touching hand)
        trunk = np.isin(np.array(self.ind_names), [f"robot:{n}" for n in TRUNK_HINGES])
        self.posture = np.where(trunk & ~self.unobserved, max(trunk_posture_weight, posture_weight), self.posture)
        self.posture_weight = posture_weight
        self.secondary = np.isin(np.array(self.ind_names), body.secondary)

    # -- state ----------------------------------------------------------------------------------------
    def reset(self) -> None:
        self.root_pos = np.array(self.m.qpos0[0:3])
        self.root_quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.q = self.rest.copy()
        self.q_prev: np.ndarray | None = None

    def hinge_angles(self, q: np.ndarray | None = None) -> np.ndarray:
        return self.coupling @ (self.q if q is None else q)

    def set_state(self, root_pos: np.ndarray, root_quat: np.ndarray, hinges: np.ndarray) -> None:
        """Set the pose from all hinge angles (model order); independent ones are taken from them."""
        self.root_pos = np.asarray(root_pos, dtype=float).copy()
        self.root_quat = np.asarray(root_quat, dtype=float) / np.linalg.norm(root_quat)
        self.q = np.asarray(hinges, dtype=float)[self.ind_hinge].copy()

    def qpos(self) -> np.ndarray:
        qpos = self.m.qpos0.copy()
        qpos[0:3] = self.root_pos
        qpos[3:7] = self.root_quat
        qpos[self.hinge_qadr] = self.hinge_angles()
        return qpos

    def sites(self) -> np.ndarray:
        """(25, 3) keypoint site positions at the current state."""
        self._kinematics()
        return self.d.site_xpos[self.site_ids]

    def _unobserved_hinges(self) -> np.ndarray:
        """(n_independent,) True for hinges whose Jacobian column is zero in a few random poses."""
        rng = np.random.default_rng(0)
        norms = np.zeros(len(self.ind_names))
        saved = self.q.copy()
        for _ in range(3):
            self.q = rng.uniform(self.lower, self.upper)
            self._kinematics()
            jac = self.jacobian()
            norms = np.maximum(norms, np.abs(jac[:, 6:]).max(0))
        self.q = saved
        return norms < 1e-9

    def _kinematics(self) -> None:
        d = self.d
        d.qpos[0:3] = self.root_pos
        d.qpos[3:7] = self.root_quat
        d.qpos[7:] = self.coupling @ self.q
        mujoco.mj_kinematics(self.m, d)

    def jacobian(self, sites: list[int] | None = None) -> np.ndarray:
        """The (3 · nsite, n) Jacobian in z at the current state (after `_kinematics`); rows of sites not in
        `sites` (default: the keypoint sites) are zero.

        `mj_jacSite` writes each site's rows straight into one buffer (root rotation columns are in the root's
        own frame, as MuJoCo's free-joint velocity is); we keep the independent columns and add each slaved
        hinge's column to its master's.
        """
        m, d = self.m, self.d
        mujoco.mj_comPos(m, d)
        full = self._full
        for sid in self._keypoint_sites if sites is None else sites:
            mujoco.mj_jacSite(m, d, full[3 * sid : 3 * sid + 3], None, sid)
        jac = full[:, self._cols]
        for slave, master, coef in self._slaves:
            jac[:, master] += coef * full[:, slave]
        return jac

    # -- solving --------------------------------------------------------------------------------------
    def initialise(
        self, targets: np.ndarray, valid: np.ndarray, whole_body: bool = False, posture: np.ndarray | None = None
    ) -> None:
        """Cold start: the rest pose (or `posture`), root placed by a rigid fit of the trunk keypoints (of all
        when `whole_body`, or when fewer than three trunk keypoints are seen)."""
        self.q = (self.rest if posture is None else posture).copy()
        self.root_quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.root_pos = np.zeros(3)
        rest_sites = self.sites()
        # the trunk is rigid enough to place the root; limbs in the rest pose (stretched out) would tilt it
        trunk = valid & TRUNK_KEYPOINTS
        ok = trunk if trunk.sum() >= 3 and not whole_body else valid.copy()
        if ok.sum() >= 3:
            q = kabsch_quat(rest_sites[ok], targets[ok])
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, q)
            rot = rot.reshape(3, 3)
            self.root_quat = q
            self.root_pos = targets[ok].mean(0) - rot @ rest_sites[ok].mean(0)
        elif ok.any():
            self.root_pos = targets[ok].mean(0) - rest_sites[ok].mean(0)
        self.q_prev = None

    def solve(
        self,
        targets: np.ndarray,
        valid: np.ndarray,
        max_iterations: int | None = None,
        weights: np.ndarray | None = None,
    ) -> FrameResult:
        """Fit the keypoint sites to `targets` (25, 3, BODY_25 order) where `valid` (25,), each weighted by
        `weights` (25,) (default 1), starting from the current state."""
        m, d, n = self.m, self.d, self.n
        max_it = self.max_iterations if max_iterations is None else max_iterations
        # scatter the targets onto model sites; rows of missing keypoints have zero Jacobian and zero error
        key = valid.tobytes()
        if key != self._pattern:  # the per-pattern bookkeeping is reused while the same keypoints are seen
            self._pattern = key
            self._site_valid[:] = False
            self._site_valid[self.site_ids] = valid
            self._mask = np.repeat(self._site_valid, 3).astype(np.float64)
            self._used = [int(i) for i in self.site_ids[valid]]
            self._full.fill(0.0)
        mask, used = self._mask, self._used
        self._tgt[self.site_ids] = np.where(valid[:, None], targets, 0.0)
        tgt = self._tgt.ravel()
        sqrt_w = None
        if weights is not None:
            site_w = np.zeros(self.n_all_sites)
            site_w[self.site_ids] = np.sqrt(np.clip(weights, 0.0, None))
            sqrt_w = np.repeat(site_w, 3)[:, None]
        # posture (towards rest) and smoothness (towards the previous frame) combine into one quadratic prior
        smooth = self.smoothness_weight if self.q_prev is not None else 0.0
        prior = self.posture + smooth
        previous = self.q if self.q_prev is None else self.q_prev
        centre = np.divide(self.posture * self.rest + smooth * previous, prior, out=previous.copy(), where=prior > 0)
        diag = np.concatenate([np.full(6, DAMPING), prior + DAMPING])
        lower, upper, tol = self.lower, self.upper, self.tolerance
        acc_pos, acc_quat, acc_q = self.root_pos, self.root_quat.copy(), self.q  # last accepted state
        root_pos, root_quat, q = acc_pos, acc_quat, acc_q
        best = np.inf
        dz = np.zeros(n)
        halvings = boosts = 0
        since_refresh = REFRESH_EVERY  # force a Jacobian on the first iteration
        converged = False
        qpos = d.qpos
        jac = h = factor = e_best = None
        it = 0
        for it in range(1, max_it + 1):  # noqa: B007 - `it` is reported after the loop
            qpos[0:3] = root_pos
            qpos[3:7] = root_quat
            qpos[7:] = self.coupling @ q
            mujoco.mj_kinematics(m, d)
            e = (tgt - d.site_xpos.ravel()) * mask
            if sqrt_w is not None:
                e *= sqrt_w[:, 0]
            dq = q - centre
            cost = e @ e + dq @ (prior * dq)
            if cost > best:
                if halvings < MAX_HALVINGS:
                    # overshot (noisy targets, nonlinear chain, or a stale Jacobian): back off along the step
                    halvings += 1
                    dz *= 0.5
                    root_pos, root_quat, q = _moved(acc_pos, acc_quat, acc_q, dz)
                    since_refresh = REFRESH_EVERY
                    continue
                root_pos, root_quat, q = acc_pos, acc_quat, acc_q
                if boosts == len(BOOST_DAMPING):
                    break  # no progress even along a strongly damped step: stop here
                # stalled (redundant joints make the normal equations near-singular, and Gauss-Newton steps
                # along the redundancy overshoot): a fresh Jacobian with stronger damping (Levenberg-Marquardt)
                diag[:] += BOOST_DAMPING[boosts] * np.trace(h) / n
                boosts += 1
                halvings, since_refresh = 0, REFRESH_EVERY
                continue
            acc_pos, acc_quat, acc_q, best, halvings, e_best = root_pos, root_quat, q, cost, 0, e
            if since_refresh >= REFRESH_EVERY:
                # Gauss-Newton with a Jacobian refreshed only every few steps (a chord method): the pose moves
                # little within a frame, and a residual costs one mj_kinematics while a Jacobian costs 25 calls
                jac = self.jacobian(used)
                if sqrt_w is not None:
                    jac *= sqrt_w
                h = jac.T @ jac
                h.flat[:: n + 1] += diag
                factor, info = _dpotrf(h, lower=0)
                if info != 0:
                    factor = None
                since_refresh = 0
            since_refresh += 1
            g = jac.T @ e
            g[6:] -= prior * dq
            dz = _dpotrs(factor, g, lower=0)[0] if factor is not None else _spd_solve(h, g)
            biggest = np.abs(dz[3:]).max()
            if biggest > MAX_STEP:
                dz *= MAX_STEP / biggest
            new = q + dz[6:]
            if (new < lower).any() or (new > upper).any():
                dz = self._limit_step(h, g, dz, q, new)
            root_pos, root_quat, q = _moved(acc_pos, acc_quat, acc_q, dz)
            if np.abs(jac @ dz).max() < tol:
                acc_pos, acc_quat, acc_q = root_pos, root_quat, q  # a step this small cannot overshoot
                converged = True
                break
        self.q, self.root_pos, self.root_quat = acc_q, acc_pos, acc_quat
        self.q_prev = acc_q.copy()
        # the residual of the accepted state: `best` holds its weighted squared error plus the prior
        residual = e_best if e_best is not None else e
        n_valid = len(used)
        rms = float(np.sqrt((residual @ residual) / n_valid)) if n_valid else float("nan")
        return FrameResult(it, converged, rms)

    def _limit_step(self, h: np.ndarray, g: np.ndarray, dz: np.ndarray, q: np.ndarray, new: np.ndarray) -> np.ndarray:
        """Box-constrained step by a small active-set loop: hinges that would cross a limit are held at it,
        the others re-solved, and a held hinge is released when the model gradient pulls it back inside."""
        lo, hi = self.lower - q, self.upper - q  # allowed hinge steps
        at_lo = new < self.lower
        at_hi = new > self.upper
        out = dz
        for _ in range(6):
            fixed = np.zeros(self.n, dtype=bool)
            fixed[6:] = at_lo | at_hi
            free = ~fixed
            fixed_val = np.where(at_lo, lo, hi)[fixed[6:]]
            out = np.empty(self.n)
            out[fixed] = fixed_val
            rhs = g[free] - h[np.ix_(free, fixed)] @ fixed_val
            out[free] = _spd_solve(h[np.ix_(free, free)], rhs)
            step = out[6:]
            mu = (g - h @ out)[6:]  # minus the model gradient: > 0 means "increase this hinge"
            release = (at_lo & (mu > 0)) | (at_hi & (mu < 0))
            add_lo, add_hi = ~fixed[6:] & (step < lo), ~fixed[6:] & (step > hi)
            if not (release.any() or add_lo.any() or add_hi.any()):
                break
            at_lo = (at_lo & ~release) | add_lo
            at_hi = (at_hi & ~release) | add_hi
        out[6:] = np.clip(out[6:], lo, hi)
        return out

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        prev = None if self.q_prev is None else self.q_prev.copy()
        return self.root_pos.copy(), self.root_quat.copy(), self.q.copy(), prev

    def restore(self, state: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]) -> None:
        self.root_pos, self.root_quat, self.q = state[0].copy(), state[1].copy(), state[2].copy()
        self.q_prev = None if state[3] is None else state[3].copy()

    def extrapolate(self, previous: tuple[np.ndarray, np.ndarray] | None) -> None:
        """Warm start one step ahead: q_t ≈ 2 q_{t-1} − q_{t-2} for the hinges and the root position."""
        if previous is None:
            return
        root_pos, q = previous
        self.root_pos = 2 * self.root_pos - root_pos
        self.q = np.clip(2 * self.q - q, self.lower, self.upper)

    def limit_hits(self) -> int:
        angles = self.hinge_angles()
        lo = self.m.jnt_range[self.hinge_ids, 0]
        hi = self.m.jnt_range[self.hinge_ids, 1]
        return int(((angles - lo < LIMIT_MARGIN) | (hi - angles < LIMIT_MARGIN)).sum())


#: A frame is retried (from the previous solution, then cold) when its residual exceeds both of these.
RETRY_FLOOR_M = 0.001
RETRY_FACTOR = 2.5
RECENT_FRAMES = 30


def _retry(
    ik: KeypointIK, targets: np.ndarray, ok: np.ndarray, start: tuple, first: FrameResult, weights: np.ndarray | None
) -> FrameResult:
    """Escape a local minimum (typically joints pinned at limits): restart from the previous frame's pose and
    from a cold start, keep whichever fits best."""
    best, best_state = first, ik.state()
    for attempt in ("previous", "cold"):
        if attempt == "previous":
            ik.restore(start)
            res = ik.solve(targets, ok, max_iterations=max(100, ik.max_iterations), weights=weights)
        else:
            ik.initialise(targets, ok)
            res = _staged_solve(ik, targets, ok, max(100, ik.max_iterations), weights)
        if res.residual_m < best.residual_m:
            best, best_state = res, ik.state()
    ik.restore(best_state)
    ik.q_prev = ik.q.copy()
    return FrameResult(first.iterations + best.iterations, best.converged, best.residual_m)


def _staged_solve(
    ik: KeypointIK, targets: np.ndarray, ok: np.ndarray, max_iterations: int, weights: np.ndarray | None
) -> FrameResult:
    """Solve from a cold start with the secondary joints held at rest, then with them free (see _cold_start)."""
    iterations = 0
    if ik.secondary.any():
        free = ik.posture
        ik.posture = np.where(ik.secondary, UNOBSERVED_POSTURE_WEIGHT, free)
        try:
            iterations = ik.solve(targets, ok, max_iterations=max_iterations, weights=weights).iterations
        finally:
            ik.posture = free
    res = ik.solve(targets, ok, max_iterations=max_iterations, weights=weights)
    return FrameResult(iterations + res.iterations, res.converged, res.residual_m)


def _cold_start(ik: KeypointIK, targets: np.ndarray, ok: np.ndarray, weights: np.ndarray | None) -> FrameResult:
    """The first frame has no previous pose to start from: three starts (the rest pose with the root placed by
    the trunk and by the whole body, and the middle of every joint's range), whichever fits best. A single start
    from the stretched-out rest pose can end 70 mm off on a supine infant with flexed limbs, or with an arm
    folded the wrong way. Each start first holds the secondary joints (a shoulder girdle, a freed upper trunk)
    at rest and frees them from where that ends: freed from the start, their extra redundancy let a cold start
    settle 30–70 mm off on real frames that MIMo's joints alone fit to a few millimetres."""
    best, best_state = None, None
    middle = np.where(ik.unobserved | ik.secondary, ik.rest, (ik.lower + ik.upper) / 2)
    for whole_body, posture in ((False, None), (True, None), (False, middle)):
        ik.initialise(targets, ok, whole_body=whole_body, posture=posture)
        res = _staged_solve(ik, targets, ok, max(200, ik.max_iterations), weights)
        if best is None or res.residual_m < best.residual_m:
            best, best_state = res, ik.state()
    ik.restore(best_state)
    ik.q_prev = ik.q.copy()
    return best


def solve_sequence(
    ik: KeypointIK,
    targets: np.ndarray,
    valid: np.ndarray,
    progress=None,
    reinit_mm: float = 30.0,
    weights: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """IK over a whole (T, K, 3) sequence; returns per-frame sites, hinges, root poses and diagnostics.
    `weights` (T, K) scale each keypoint's pull (e.g. detector confidence); default 1."""
    n_frames = targets.shape[0]
    n_sites = len(ik.site_ids)
    sites = np.empty((n_frames, n_sites, 3))
    hinges = np.empty((n_frames, len(ik.hinge_names)))
    roots = np.empty((n_frames, 7))
    iterations = np.zeros(n_frames, dtype=np.int32)
    converged = np.zeros(n_frames, dtype=bool)
    residual = np.full(n_frames, np.nan)
    started = False
    previous = None
    typical = None  # running mean of recent residuals (a cheap stand-in for their median)
    for t in range(n_frames):
        ok = valid[t]
        wt = None if weights is None else weights[t]
        if ok.sum() >= 3:
            if not started:
                res = _cold_start(ik, targets[t], ok, wt)
                started = True
                previous = None
            else:
                start = ik.state()
                ik.extrapolate(previous)
                previous = (start[0], start[2])
                res = ik.solve(targets[t], ok, weights=wt)
                if typical is None:
                    typical = res.residual_m
                if res.residual_m > max(RETRY_FLOOR_M, RETRY_FACTOR * typical):
                    res = _retry(ik, targets[t], ok, start, res, wt)
                    if res.residual_m * 1000 > reinit_mm:
                        previous = None
            iterations[t], converged[t], residual[t] = res.iterations, res.converged, res.residual_m
            typical = res.residual_m if typical is None else typical + (res.residual_m - typical) / RECENT_FRAMES
        ik._kinematics()
        sites[t] = ik.d.site_xpos[ik.site_ids]
        hinges[t] = ik.hinge_angles()
        roots[t, 0:3], roots[t, 3:7] = ik.root_pos, ik.root_quat
        if progress is not None and t % 100 == 0:
            progress(t / n_frames, "retargeting")
    if not started:
        raise ValueError("no frame has 3 or more valid keypoints")
    # frames before the first usable one repeat its pose
    first = int(np.argmax(valid.sum(1) >= 3))
    sites[:first], hinges[:first], roots[:first] = sites[first], hinges[first], roots[first]
    lo, hi = ik.m.jnt_range[ik.hinge_ids].T
    hits = ((hinges - lo < LIMIT_MARGIN) | (hi - hinges < LIMIT_MARGIN)).sum(axis=1).astype(np.int32)
    return {
        "sites": sites,
        "hinges": hinges,
        "roots": roots,
        "iterations": iterations,
        "converged": converged,
        "residual": residual,
        "limit_hits": hits,
    }
