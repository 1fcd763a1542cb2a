"""Synthetic infant sessions: our MIMo-like model lying supine, kicking and reaching, seen by a noisy "tracker".

There is no public 3D infant keypoint time series, so egosim ships this one (clearly labelled synthetic).
Motion: every independent joint follows a relaxed supine posture plus band-limited random motion (0.1–2 Hz,
amplitude a fraction of its range), with alternating leg-kicking bouts (hip and knee flexing together at
~1–1.8 Hz) and arm-reaching bouts (shoulder forward, elbow extending), softly kept inside the joint ranges;
the pelvis sways a little on the floor. Limbs are kept out of the floor and out of each other, the head and
the trunk (`separate_body_parts`): body parts may rest on each other (light self-touch) but not pass through.
The model's BODY_25 sites give clean ground truth.

Noise model (per keypoint and axis, documented in service/egosim/samples/README.md):
* jitter: AR(1) with lag-one correlation 0.2, σ = 2.2 mm per axis — frame-to-frame detection noise;
* drift: AR(1) with lag-one correlation 0.998 (time constant ≈ 17 s), σ = 1.0 mm per axis — the slowly varying
  bias of a tracker (keypoint definition, clothing, calibration);
  together ≈ 3.9 mm mean Euclidean error;
* dropouts: runs of 1–20 frames per keypoint with NaN position and confidence 0 (more on ears, toes, heels);
* confidence of present keypoints falls with the size of that frame's error (0.3–1.0).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from egosim.calibration import BodyCalibration
from egosim.keypoints import BODY_25
from egosim.session import Session, Subject
from scipy.signal import butter, sosfiltfilt

from egosim_mimo.contacts import ContactResolver
from egosim_mimo.geometry import lowest_point
from egosim_mimo.ik import KeypointIK
from egosim_mimo.model import build_model

#: Supine: the body's up axis (+z) points along world +x (head towards +x), its front (+x) points up.
SUPINE_QUAT = np.array([0.0, np.sqrt(0.5), 0.0, np.sqrt(0.5)])
#: Relaxed supine posture (degrees): flexed hips and knees, slightly abducted, elbows bent.
POSTURE_DEG = {
    "hip1": -55, "hip2": -15, "hip3": 10, "knee": -65, "foot1": -5,
    "shoulder_ad_ab": 35, "shoulder_horizontal": 20, "elbow": -60, "hand2": 0,
}  # fmt: skip
#: Random-motion amplitude as a fraction of each joint's half range.
AMPLITUDE = {"trunk": 0.1, "head": 0.2, "arm": 0.2, "leg": 0.22, "distal": 0.2}
TRUNK_BODIES = ("hip", "lower_body", "upper_body", "chest", "head")
EASILY_DROPPED = ("REar", "LEar", "RBigToe", "LBigToe", "RSmallToe", "LSmallToe", "RHeel", "LHeel", "REye", "LEye")


@dataclass
class NoiseModel:
    jitter_mm: float = 2.2
    jitter_rho: float = 0.2
    drift_mm: float = 1.0
    drift_rho: float = 0.998
    dropout_rate: float = 0.002  # chance per keypoint and frame that a dropout run starts (×3 for small points)
    max_dropout_frames: int = 20


def band_limited(rng: np.random.Generator, n: int, fps: float, lo_hz: float, hi_hz: float) -> np.ndarray:
    """Unit-variance random signal with its power between lo_hz and hi_hz (zero-phase filtered noise)."""
    pad = int(3 * fps / max(lo_hz, 0.05))
    sos = butter(2, [lo_hz, hi_hz], btype="band", fs=fps, output="sos")
    x = sosfiltfilt(sos, rng.standard_normal(n + 2 * pad))[pad : pad + n]
    return x / (x.std() + 1e-12)


def ar1(rng: np.random.Generator, shape: tuple[int, ...], rho: float, sigma: float) -> np.ndarray:
    """AR(1) noise along axis 0 with stationary standard deviation `sigma`."""
    out = np.empty(shape)
    innovation = rng.standard_normal(shape) * sigma * np.sqrt(1 - rho**2)
    out[0] = rng.standard_normal(shape[1:]) * sigma
    for t in range(1, shape[0]):
        out[t] = rho * out[t - 1] + innovation[t]
    return out


def bouts(rng: np.random.Generator, n: int, fps: float, mean_gap_s: float, length_s: tuple[float, float]) -> np.ndarray:
    """Smooth 0..1 envelope of random activity bouts."""
    env = np.zeros(n)
    t = rng.exponential(mean_gap_s) * fps
    while t < n:
        length = rng.uniform(*length_s) * fps
        a, b = int(t), int(min(n, t + length))
        if b > a:
            env[a:b] = np.sin(np.linspace(0, np.pi, b - a)) ** 2
        t += length + rng.exponential(mean_gap_s) * fps
    return env


def joint_trajectories(ik: KeypointIK, n: int, fps: float, rng: np.random.Generator) -> np.ndarray:
    """(n, n_independent) joint angles of a supine infant kicking and reaching."""
    names = [name.removeprefix("robot:") for name in ik.ind_names]
    lo, hi = ik.lower, ik.upper
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    q = np.empty((n, len(names)))
    t = np.arange(n) / fps
    kick = {side: bouts(rng, n, fps, 4.0, (2.0, 6.0)) for side in ("right", "left")}
    reach = {side: bouts(rng, n, fps, 5.0, (1.0, 3.0)) for side in ("right", "left")}
    kick_hz = {side: rng.uniform(0.8, 1.5) for side in ("right", "left")}
    for j, name in enumerate(names):
        side, _, base = name.partition("_") if name.startswith(("right_", "left_")) else ("", "", name)
        if base in ("hip_lean1", "hip_rot1", "hip_bend1", "chest_lean", "chest_rot"):
            kind, band = "trunk", (0.05, 0.5)
        elif base.startswith("head"):
            kind, band = "head", (0.05, 0.8)
        elif base in ("hand1", "hand2", "hand3", "fingers", "toes", "foot2", "foot3"):
            kind, band = "distal", (0.05, 1.0)
        elif base.startswith(("shoulder", "elbow")):
            kind, band = "arm", (0.05, 1.2)
        else:
            kind, band = "leg", (0.05, 1.5)
        rest = np.radians(POSTURE_DEG.get(base, 0.0)) if base in POSTURE_DEG else ik.rest[j]
        x = rest + AMPLITUDE[kind] * half[j] * band_limited(rng, n, fps, *band)
        if side and base in ("hip1", "knee"):  # kicking: flex and extend hip and knee together
            x = x + kick[side] * np.radians(35) * np.sin(2 * np.pi * kick_hz[side] * t)
        if side and base in ("shoulder_horizontal", "shoulder_ad_ab"):  # reaching up and forward
            x = x + reach[side] * np.radians(50)
        if side and base == "elbow":
            x = x + reach[side] * np.radians(45)
        # soft clip 5% inside the range so the trajectory stays smooth
        inner = 0.95 * half[j]
        q[:, j] = mid[j] + inner * np.tanh((x - mid[j]) / inner)
    return q


#: Poses a limb is blended towards when it would pass through the floor (hands and feet up in the air).
SAFE_DEG = {
    "leg": {"hip1": -85, "hip2": -15, "hip3": 10, "knee": -60, "foot1": 0},
    "arm": {"shoulder_horizontal": 45, "shoulder_ad_ab": 30, "elbow": -80},
}
LIMB_BODIES = {"leg": ("upper_leg", "lower_leg", "foot", "toes"), "arm": ("upper_arm", "lower_arm", "hand", "fingers")}
FLOOR_SLACK_M = 0.003
MOTION_BAND_HZ = 2.0
#: How closely the clean motion is reproduced from its seed on any CPU (every keypoint, every frame, m). The
#: worst difference seen on the bundled sample is 18 nm (numpy without AVX2, OpenBLAS's SSE3 kernels, or both,
#: against the defaults on an AMD EPYC) and 3 nm with 1e-10 rad of noise added to every raw joint angle.
REPRODUCIBLE_M = 1e-6


def keep_limbs_above_floor(ik: KeypointIK, q: np.ndarray, roots: np.ndarray, fps: float) -> np.ndarray:
    """Blend each limb towards a raised pose in frames where it would sink into the floor (bisection on the
    blend factor), then low-pass the corrected joints so the fix leaves no kinks. The floor stops the limbs."""
    q = q.copy()
    names = [n.removeprefix("robot:") for n in ik.ind_names]
    changed = np.zeros(q.shape[1], dtype=bool)
    for side in ("right", "left"):
        for limb, safe in SAFE_DEG.items():
            cols = [names.index(f"{side}_{j}") for j in safe]
            target = np.radians([safe[j] for j in safe])
            bodies = [ik.m.body(f"{side}_{b}").id for b in LIMB_BODIES[limb]]
            for t in range(q.shape[0]):
                ik.set_state(roots[t, :3], roots[t, 3:], ik.coupling @ q[t])
                ik._kinematics()
                if lowest_point(ik.m, ik.d, bodies) >= -FLOOR_SLACK_M:
                    continue
                original = q[t, cols].copy()
                lo_a, hi_a = 0.0, 1.0
                for _ in range(8):
                    a = (lo_a + hi_a) / 2
                    ik.q[cols] = (1 - a) * original + a * target
                    ik._kinematics()
                    lo_a, hi_a = (lo_a, a) if lowest_point(ik.m, ik.d, bodies) >= -FLOOR_SLACK_M else (a, hi_a)
                q[t, cols] = (1 - hi_a) * original + hi_a * target
                changed[cols] = True
    sos = butter(2, 2.0, fs=fps, output="sos")
    q[:, changed] = sosfiltfilt(sos, q[:, changed], axis=0)
    return np.clip(q, ik.lower, ik.upper)


#: Self-contact: overlap allowed in the final motion (light touch: 0.3 mm presses ≈ 3 N through the replay's
#: 10 N/mm skin), the gap demanded while the repair alternates with smoothing, and the number of such rounds.
TOUCH_OVERLAP_M = 3e-4
#: What the final, unsmoothed trim allows (a little more than the rounds, so it has less to trim: fewer kinks).
TRIM_OVERLAP_M = 5e-4
REPAIR_GAP_M = 1e-3
REPAIR_ROUNDS = 5
#: Pairs the raw motion drove into each other are brought into light touch when closer than this.
TOUCH_REACH_M = 1.2e-3
#: Fraction of a frame's self-contact correction carried into the next frame (fades over ≈ 0.3 s at 30 fps).
CARRY_DECAY = 0.9


def separate_body_parts(ik: KeypointIK, q: np.ndarray, roots: np.ndarray, fps: float) -> np.ndarray:
    """Make the motion free of self-interpenetration, keeping the touches.

    REPAIR_ROUNDS + 1 rounds of: project every frame onto poses where body parts keep REPAIR_GAP_M apart
    (least joint change, `ContactResolver`; the last round allows TOUCH_OVERLAP_M instead, or no touch would
    survive), except the pairs the raw motion drove into each other (a hand into a thigh, the face or the other
    arm, a forearm into the belly): within TOUCH_REACH_M they are brought into light touch (TOUCH_DEPTH_M of
    overlap). Each round's corrections are low-passed and accumulated, so the fix leaves no kinks and the
    motion keeps its spectrum. A last, unsmoothed trim leaves at most TRIM_OVERLAP_M. Floor contacts of the
    limbs are kept within FLOOR_SLACK_M throughout."""
    raw = q.copy()
    probe = ContactResolver(ik, allowed_overlap=0.0)
    wanted = []  # per frame, the body pairs that the raw motion drives into each other
    for t in range(q.shape[0]):
        ik.set_state(roots[t, :3], roots[t, 3:], ik.coupling @ q[t])
        wanted.append(frozenset((min(o.body1, o.body2), max(o.body1, o.body2)) for o in probe.overlaps()))
    correction = np.zeros_like(q)
    sos = butter(2, MOTION_BAND_HZ, fs=fps, output="sos")
    gap = ContactResolver(ik, allowed_overlap=-REPAIR_GAP_M, floor_overlap=FLOOR_SLACK_M)
    touch = ContactResolver(ik, allowed_overlap=TOUCH_OVERLAP_M, floor_overlap=FLOOR_SLACK_M)
    for rnd in range(REPAIR_ROUNDS + 1):
        # the gap is demanded in all but the last smoothed round, which (like the final projection) allows the
        # light touch: otherwise no touch would survive the rounds
        resolver = touch if rnd >= REPAIR_ROUNDS - 1 else gap
        fixed = np.empty_like(q)
        carry = np.zeros(q.shape[1])
        q = np.clip(raw + correction, ik.lower, ik.upper)
        for t in range(q.shape[0]):
            # start from the previous frame's correction (fading): a limb that the motion drives through the
            # body stays on the near side all along instead of being pushed out whichever side is closer
            ik.set_state(roots[t, :3], roots[t, 3:], ik.coupling @ q[t])
            ik.q = np.clip(q[t] + CARRY_DECAY * carry, ik.lower, ik.upper)
            resolver.resolve(wanted[t], TOUCH_REACH_M)
            fixed[t] = ik.q
            carry = fixed[t] - q[t]
        # only the corrections are low-passed (and accumulated over the rounds), so the motion keeps its spectrum
        correction += sosfiltfilt(sos, fixed - q, axis=0)
    # last, a plain projection of the smoothed result: it only trims what the smoothing pushed past the allowance
    q = np.clip(raw + correction, ik.lower, ik.upper)
    trim = ContactResolver(ik, allowed_overlap=TRIM_OVERLAP_M, floor_overlap=FLOOR_SLACK_M, max_iterations=60)
    carry = np.zeros(q.shape[1])
    for t in range(q.shape[0]):
        ik.set_state(roots[t, :3], roots[t, 3:], ik.coupling @ q[t])
        ik.q = np.clip(q[t] + CARRY_DECAY * carry, ik.lower, ik.upper)
        trim.resolve()
        carry = ik.q - q[t]
        q[t] = ik.q
    return q


def smooth_joints(q: np.ndarray, lower: np.ndarray, upper: np.ndarray, fps: float) -> np.ndarray:
    """Final zero-phase low-pass (MOTION_BAND_HZ): infant limb movements are smooth, with little power above
    2–3 Hz; this also removes what the soft range clipping and the floor fix added at higher frequencies."""
    sos = butter(4, MOTION_BAND_HZ, fs=fps, output="sos")
    return np.clip(sosfiltfilt(sos, q, axis=0), lower, upper)


def raw_motion(seed: int, n_frames: int, fps: float, age_months: float):
    """The random movement before the floor and self-contact repairs: (ik posed on the model, (T, n) independent
    joint angles, (T, 7) root poses, calibration)."""
    rng = np.random.default_rng(seed)
    cal = BodyCalibration.for_age(age_months)
    # MIMo's own joint set (the sample's truth moves no shoulder girdle); the floor only matters to the
    # self-contact repair
    body = build_model(cal, floor_height=0.0, joint_set="mimo")
    ik = KeypointIK(body.compile(), body)
    q = joint_trajectories(ik, n_frames, fps, rng)
    # pelvis: small roll/tilt and slow drift on the floor
    roll = np.radians(6) * band_limited(rng, n_frames, fps, 0.05, 0.4)
    tilt = np.radians(5) * band_limited(rng, n_frames, fps, 0.05, 0.4)
    drift = 0.01 * np.stack([band_limited(rng, n_frames, fps, 0.02, 0.2) for _ in range(2)], axis=1)
    roots = np.empty((n_frames, 7))
    trunk = [ik.m.body(b).id for b in TRUNK_BODIES]
    for t in range(n_frames):
        tweak = np.zeros(4)
        mujoco.mju_euler2Quat(tweak, np.array([roll[t], tilt[t], 0.0]), "xyz")
        mujoco.mju_mulQuat(roots[t, 3:], SUPINE_QUAT, tweak)
        ik.set_state(np.zeros(3), roots[t, 3:], ik.coupling @ q[t])
        ik._kinematics()
        roots[t, 2] = -lowest_point(ik.m, ik.d, trunk)
    # the back rests on the floor (z = 0), 2 mm into the mattress; smoothed so the height has no kinks
    sos = butter(2, 0.5, fs=fps, output="sos")
    roots[:, 2] = sosfiltfilt(sos, roots[:, 2]) - 0.002
    roots[:, :2] = drift
    return ik, q, roots, cal


def repaired_motion(ik: KeypointIK, q: np.ndarray, roots: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Limbs out of the floor and body parts out of each other: ((T, 25, 3) keypoints, (T, n) joint angles).

    Insensitive to the last bits of its input: the self-contact repair is continuous in the pose (see
    `ContactResolver`), and the floor fix's bisection decides on clearances far from their threshold.
    `tests/plugins/mimo/test_synthetic.py` perturbs the input and switches the CPU's floating-point paths and
    finds every keypoint within REPRODUCIBLE_M."""
    q = smooth_joints(keep_limbs_above_floor(ik, q, roots, fps), ik.lower, ik.upper, fps)
    q = separate_body_parts(ik, q, roots, fps)
    keypoints = np.empty((len(q), len(BODY_25), 3))
    for t in range(len(q)):
        ik.set_state(roots[t, :3], roots[t, 3:], ik.coupling @ q[t])
        keypoints[t] = ik.sites()
    return keypoints, q


def clean_motion(
    seed: int = 0, n_frames: int = 2900, fps: float = 30.0, age_months: float = 4.0
) -> tuple[np.ndarray, dict[str, np.ndarray], BodyCalibration]:
    """(T, 25, 3) ground-truth keypoints, the joint/root trajectories behind them and the calibration."""
    ik, q, roots, cal = raw_motion(seed, n_frames, fps, age_months)
    keypoints, q = repaired_motion(ik, q, roots, fps)
    return keypoints, {"independent": q, "hinges": q @ ik.coupling.T, "roots": roots}, cal


def add_noise(keypoints: np.ndarray, rng: np.random.Generator, noise: NoiseModel) -> tuple[np.ndarray, np.ndarray]:
    """Noisy positions (NaN where dropped) and confidences for clean (T, K, 3) keypoints."""
    n, k, _ = keypoints.shape
    err = ar1(rng, (n, k, 3), noise.jitter_rho, noise.jitter_mm / 1000) + ar1(
        rng, (n, k, 3), noise.drift_rho, noise.drift_mm / 1000
    )
    noisy = keypoints + err
    sigma = np.hypot(noise.jitter_mm, noise.drift_mm) / 1000
    magnitude = np.linalg.norm(err, axis=-1)
    conf = np.clip(1.0 - 0.25 * magnitude / sigma + 0.05 * rng.standard_normal((n, k)), 0.3, 1.0)
    for j, name in enumerate(BODY_25):
        rate = noise.dropout_rate * (3 if name in EASILY_DROPPED else 1)
        t = 0
        while t < n:
            if rng.random() < rate:
                length = int(rng.integers(1, noise.max_dropout_frames + 1))
                noisy[t : t + length, j] = np.nan
                conf[t : t + length, j] = 0.0
                t += length
            t += 1
    return noisy, conf.astype(np.float32)


def synthetic_sessions(
    seed: int = 0,
    n_frames: int = 2900,
    fps: float = 30.0,
    age_months: float = 4.0,
    noise: NoiseModel | None = None,
) -> tuple[Session, Session]:
    """(noisy, clean) sessions of a supine infant; reproducible from `seed`."""
    noise = noise or NoiseModel()
    clean, _, _ = clean_motion(seed, n_frames, fps, age_months)
    noisy, conf = add_noise(clean, np.random.default_rng(seed + 1), noise)
    provenance = {
        "generator": "egosim_mimo.synthetic.synthetic_sessions",
        "seed": seed,
        "age_months": age_months,
        "noise": noise.__dict__,
    }
    subject = Subject(age_months=age_months, id=f"synthetic-infant-{seed}")
    note = "SYNTHETIC: MIMo-like model driven by random supine kicking/reaching; not a recording of a real infant"
    clean_session = Session(
        positions=clean,
        confidence=np.ones(clean.shape[:2], dtype=np.float32),
        fps=fps,
        source_format="synthetic",
        subject=subject,
        provenance={**provenance, "kind": "clean ground truth"},
        notes=[note],
    )
    noisy_session = Session(
        positions=noisy,
        confidence=conf,
        fps=fps,
        source_format="synthetic",
        subject=subject,
        provenance={**provenance, "kind": "noisy keypoints"},
        notes=[note],
    )
    return noisy_session, clean_session


def main(argv: list[str] | None = None) -> None:
    """Write the bundled sample files: python -m egosim_mimo.synthetic OUT_DIR [--seed N]."""
    import argparse
    from pathlib import Path

    from egosim.session import save_session

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("out", type=Path)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=2900)
    args = parser.parse_args(argv)
    noisy, clean = synthetic_sessions(seed=args.seed, n_frames=args.frames)
    save_session(noisy, args.out / "synthetic_infant.npz")
    save_session(clean, args.out / "synthetic_infant_clean.npz")
    err = np.linalg.norm(noisy.positions - clean.positions, axis=-1) * 1000
    print(f"noise: mean {np.nanmean(err):.2f} mm, dropped {np.isnan(err).mean() * 100:.1f}% of keypoint-frames")


if __name__ == "__main__":
    main()
