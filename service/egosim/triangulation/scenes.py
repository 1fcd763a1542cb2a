"""Synthetic multi-person scenes (for tests and benchmarks of `association.py`): the bundled (synthetic) infant lying on the floor, an adult walking around it,
bending over it and hiding it from some cameras, seen by 2-5 virtual cameras with detector-like noise, false
detections and a per-frame shuffled person order (identity swaps), with the truth of every detection."""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from egosim.keypoints import BODY_25, INDEX
from egosim.session import load_session
from egosim.triangulation.association import ASSIGNED
from egosim.triangulation.camera_files import save_calibration
from egosim.triangulation.cameras import Camera
from egosim.triangulation.synthetic import ring_rig

#: An adult standing at the origin facing +x (metres, z up), 1.7 m tall.
ADULT = {
    "Nose": (0.10, 0.0, 1.62), "Neck": (0.0, 0.0, 1.45), "RShoulder": (0.0, -0.19, 1.42), "RElbow": (0.0, -0.22, 1.12),
    "RWrist": (0.05, -0.22, 0.86), "LShoulder": (0.0, 0.19, 1.42), "LElbow": (0.0, 0.22, 1.12),
    "LWrist": (0.05, 0.22, 0.86), "MidHip": (0.0, 0.0, 0.95), "RHip": (0.0, -0.1, 0.95), "RKnee": (0.02, -0.1, 0.52),
    "RAnkle": (0.0, -0.1, 0.09), "LHip": (0.0, 0.1, 0.95), "LKnee": (0.02, 0.1, 0.52), "LAnkle": (0.0, 0.1, 0.09),
    "REye": (0.09, -0.035, 1.66), "LEye": (0.09, 0.035, 1.66), "REar": (0.02, -0.075, 1.64),
    "LEar": (0.02, 0.075, 1.64), "LBigToe": (0.17, 0.12, 0.02), "LSmallToe": (0.15, 0.16, 0.02),
    "LHeel": (-0.05, 0.1, 0.03), "RBigToe": (0.17, -0.12, 0.02), "RSmallToe": (0.15, -0.16, 0.02),
    "RHeel": (-0.05, -0.1, 0.03),
}  # fmt: skip
TEMPLATE = np.array([ADULT[n] for n in BODY_25])
UPPER = [INDEX[n] for n in BODY_25 if not any(s in n for s in ("Hip", "Knee", "Ankle", "Toe", "Heel"))]
#: Segments of the adult's body that hide what is behind them, with their radius (m).
OCCLUDERS = [(("Neck", "MidHip"), 0.16), (("Nose", "Neck"), 0.11), (("RShoulder", "RElbow"), 0.06),
             (("RElbow", "RWrist"), 0.05), (("LShoulder", "LElbow"), 0.06), (("LElbow", "LWrist"), 0.05),
             (("RHip", "RKnee"), 0.08), (("RKnee", "RAnkle"), 0.06), (("LHip", "LKnee"), 0.08),
             (("LKnee", "LAnkle"), 0.06)]  # fmt: skip

INFANT, ADULT_ID, FALSE = 0, 1, -1


@dataclass
class Scene:
    cameras: list[Camera]
    truth3d: np.ndarray  # (people, T, K, 3)
    pixels: np.ndarray  # (C, T, P, K, 2) detections, NaN = missing
    confidence: np.ndarray  # (C, T, P, K)
    labels: np.ndarray  # (C, T, P): INFANT, ADULT_ID, FALSE, or -2 = empty slot
    fps: float = 30.0


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def adult_motion(n_frames: int, fps: float, rng: np.random.Generator) -> np.ndarray:
    """(T, 25, 3): walks on a circle around the infant, bending over it now and then, arms swinging."""
    t = np.arange(n_frames) / fps
    radius = rng.uniform(0.75, 1.0)
    speed = rng.uniform(0.25, 0.45) * rng.choice([-1, 1])  # rad/s around the infant
    phase = rng.uniform(0, 2 * np.pi)
    out = np.empty((n_frames, 25, 3))
    hip = TEMPLATE[INDEX["MidHip"]]
    for f, tf in enumerate(t):
        angle = phase + speed * tf
        pose = TEMPLATE.copy()
        swing = 0.35 * np.sin(2 * np.pi * 0.9 * tf)
        for side, sign in (("R", 1), ("L", -1)):
            for joint in ("Elbow", "Wrist"):  # arms swing about the shoulder
                k, sh = INDEX[side + joint], TEMPLATE[INDEX[side + "Shoulder"]]
                pose[k] = sh + _rot_y(sign * swing) @ (TEMPLATE[k] - sh)
        bend = 0.6 * max(0.0, np.sin(2 * np.pi * 0.12 * tf + phase)) ** 2  # leaning over the infant (rad)
        pose[UPPER] = hip + (_rot_y(bend) @ (pose[UPPER] - hip).T).T
        facing = angle + np.pi / 2 * np.sign(speed)  # walking direction
        to_infant = angle + np.pi  # bending towards the centre
        heading = facing if bend < 0.1 else to_infant
        centre = np.array([radius * np.cos(angle), radius * np.sin(angle), 0.0])
        out[f] = (_rot_z(heading) @ pose.T).T + centre
    return out


def _hidden(cam: Camera, adult: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(T, K) bool: which of `points` (T, K, 3) the adult (T, 25, 3) hides from `cam`."""
    depth_pts = (points @ cam.R.T + cam.t)[..., 2]
    pts = cam.project(points)
    hidden = np.zeros(points.shape[:2], dtype=bool)
    for (a, b), radius in OCCLUDERS:
        pa, pb = adult[:, INDEX[a]], adult[:, INDEX[b]]
        ua, ub = cam.project(pa), cam.project(pb)
        depth = 0.5 * ((pa @ cam.R.T + cam.t)[:, 2] + (pb @ cam.R.T + cam.t)[:, 2])
        r_px = radius * cam.K[0, 0] / depth
        seg = ub - ua
        rel = pts - ua[:, None]
        u = np.clip((rel * seg[:, None]).sum(-1) / np.maximum((seg * seg).sum(-1)[:, None], 1e-9), 0, 1)
        dist = np.linalg.norm(rel - u[..., None] * seg[:, None], axis=-1)
        hidden |= (dist < r_px[:, None]) & (depth[:, None] < depth_pts)
    return hidden


def make_scene(n_cams: int, seed: int, n_frames: int = 120, false_rate: float = 0.15) -> Scene:
    rng = np.random.default_rng(seed)
    infant_file = resources.files("egosim.samples") / "synthetic_infant_clean.npz"
    infant_all = load_session(str(infant_file)).positions
    start = int(rng.integers(0, infant_all.shape[0] - n_frames))
    infant = infant_all[start : start + n_frames]
    adult = adult_motion(n_frames, 30.0, rng)
    truth = np.stack([infant, adult])
    cameras = ring_rig(n_cams, radius=3.0, height=1.6, seed=seed, target=(0.0, 0.0, 0.4))
    slots = 2 + 2  # infant, adult, up to two false detections
    pixels = np.full((n_cams, n_frames, slots, 25, 2), np.nan)
    conf = np.zeros((n_cams, n_frames, slots, 25))
    labels = np.full((n_cams, n_frames, slots), -2)
    poster = rng.uniform([200, 150], [1000, 500])  # a person on a poster or a screen, seen by camera 0
    for c, cam in enumerate(cameras):
        dets = []  # per frame list of (label, px (K, 2), conf (K,))
        hidden = _hidden(cam, adult, infant)
        for person, pts in ((INFANT, infant), (ADULT_ID, adult)):
            px = cam.project(pts) + rng.normal(0, 2.0, (n_frames, 25, 2))
            cf = rng.uniform(0.55, 1.0, (n_frames, 25))
            outlier = rng.random((n_frames, 25)) < 0.02
            px[outlier] += rng.normal(0, 40.0, (int(outlier.sum()), 2))
            cf[rng.random((n_frames, 25)) < 0.04] = 0.0
            if person == INFANT:
                cf[hidden] = 0.0
            dets.append((person, px, cf))
        for f in range(n_frames):
            frame = []
            for person, px, cf in dets:
                ok = (cf[f] > 0) & np.isfinite(px[f]).all(-1)
                inside = ok & (px[f, :, 0] > 0) & (px[f, :, 0] < 1280) & (px[f, :, 1] > 0) & (px[f, :, 1] < 960)
                if inside.sum() >= 6:  # the detector finds a person when enough of them shows
                    frame.append((person, np.where(inside[:, None], px[f], np.nan), np.where(inside, cf[f], 0.0)))
            n_false = int(rng.random() < false_rate) + int(rng.random() < false_rate / 3)
            for _ in range(n_false):  # a person-shaped false detection somewhere in this view only
                ghost = _rot_z(rng.uniform(0, 2 * np.pi)) @ TEMPLATE.T * rng.uniform(0.3, 1.0)
                where = np.array([rng.uniform(-2.5, 2.5), rng.uniform(-2.5, 2.5), 0.0])
                px = cam.project(ghost.T + where) + rng.normal(0, 3.0, (25, 2))
                frame.append((FALSE, px, rng.uniform(0.3, 0.8, 25)))
            if c == 0:
                px = poster + 0.45 * (TEMPLATE[:, [1, 2]] * [1, -1]) * 400 + rng.normal(0, 1.0, (25, 2))
                frame.append((FALSE, px, rng.uniform(0.4, 0.9, 25)))
            order = rng.permutation(len(frame))  # the detector's order is not identity
            for slot, i in enumerate(order[:slots]):
                label, px, cf = frame[i]
                pixels[c, f, slot] = np.where((cf > 0)[:, None], px, np.nan)
                conf[c, f, slot] = cf
                labels[c, f, slot] = label
    return Scene(cameras, truth, pixels, conf, labels)


def write_scene(scene: Scene, folder: Path) -> tuple[Path, list[str]]:
    """The scene as one OpenPose JSON folder per camera and an egosim calibration; returns (calibration, views)."""
    folder.mkdir(parents=True, exist_ok=True)
    cal = folder / "calibration.json"
    save_calibration(scene.cameras, cal)
    views = []
    n_cams, n_frames = scene.pixels.shape[:2]
    for c, cam in enumerate(scene.cameras):
        view = folder / f"{cam.name}_json"
        view.mkdir()
        for f in range(n_frames):
            people = []
            for slot in np.flatnonzero(scene.labels[c, f] != -2):
                px, cf = scene.pixels[c, f, slot], scene.confidence[c, f, slot]
                flat = np.concatenate([np.nan_to_num(px), np.where(np.isfinite(px[:, :1]), cf[:, None], 0.0)], 1)
                people.append({"person_id": [-1], "pose_keypoints_2d": flat.ravel().tolist()})
            (view / f"{cam.name}_{f:012d}_keypoints.json").write_text(json.dumps({"people": people}))
        views.append(str(view))
    return cal, views


def score(scene: Scene, assignment: np.ndarray, status: np.ndarray) -> dict[str, float]:
    """Association accuracy over the person-views of people seen by >= 2 cameras in that frame: the detection
    is assigned to the output person that holds most of that true person's views. Also false detections
    taken for a person, and which output person each true person became."""
    n_out = assignment.shape[0]
    owner = np.full(scene.labels.shape, -1)  # output person of every detection slot
    for n in range(n_out):
        c, t = np.nonzero(assignment[n] >= 0)
        s = assignment[n][c, t]
        keep = status[c, t, s] == ASSIGNED
        owner[c[keep], t[keep], s[keep]] = n
    mapping = {}
    for person in (INFANT, ADULT_ID):
        mine = owner[scene.labels == person]
        counts = np.bincount(mine[mine >= 0], minlength=n_out) if n_out else np.array([])
        mapping[person] = int(np.argmax(counts)) if counts.size and counts.max() > 0 else None
    total = correct = 0
    for person in (INFANT, ADULT_ID):
        views = scene.labels == person  # (C, T, P)
        seen_by = views.any(axis=2).sum(axis=0)  # (T,)
        countable = views & (seen_by >= 2)[None, :, None]
        total += int(countable.sum())
        correct += int((countable & (owner == mapping[person])).sum()) if mapping[person] is not None else 0
    false = scene.labels == FALSE
    return {
        "accuracy": correct / max(total, 1),
        "person_views": total,
        "false_taken": int((false & (owner >= 0)).sum()),
        "false_detections": int(false.sum()),
        "infant": mapping[INFANT],
        "adult": mapping[ADULT_ID],
    }
