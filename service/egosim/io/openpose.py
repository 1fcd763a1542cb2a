"""OpenPose per-frame JSON folders -> `Session2D` (one camera per folder).

OpenPose writes one `<name>_<frame>_keypoints.json` per video frame with `people[i].pose_keypoints_2d` =
K x (x, y, confidence), (0, 0, 0) for undetected keypoints. Files are ordered by the last number in their
name (gaps in the numbering become missing frames). BODY_25 and BODY_25B both have 25 keypoints; which one
a folder holds is read from a Pose2Sim `Config.toml` next to it (`pose_model`) when there is one, otherwise
from the geometry (in BODY_25B keypoints 1 and 2 are the eyes, next to the nose; in BODY_25 they are the neck
and a shoulder). BODY_25B maps onto BODY_25 names via `egosim.io.skeletons`; its UpperNeck/HeadTop are not
BODY_25 points, so Neck and MidHip are derived as shoulder/hip midpoints.

Several people per frame: detections are linked into person tracks and one is chosen by
`egosim.io.tracking.select_subject` (default: the most-seen person; `person="largest"|"smallest"|N` to pick
another); which one was chosen is written to the session's notes. `read_openpose_people` keeps every person
of every frame instead, for multi-camera association (`egosim.triangulation.association`).
"""

from __future__ import annotations

import functools
import json
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.io.skeletons import BODY_25_SKELETON, BODY_25B, Skeleton, map_to_body25, skeleton_for_count
from egosim.io.tracking import select_subject
from egosim.keypoints import BODY_25
from egosim.session import MAX_FRAMES, Session2D, file_sha256

DEFAULT_FPS = 30.0
#: Sum of nose-eye distances below this fraction of the body's size means keypoints 1, 2 are eyes (BODY_25B).
EYES_NEXT_TO_NOSE = 0.08
MAX_FILE_BYTES = 50 * 1024 * 1024


def is_openpose_folder(path: str | os.PathLike[str]) -> bool:
    """True for a folder of OpenPose JSON files, or a folder of such folders (one per camera)."""
    p = Path(path)
    return p.is_dir() and (bool(_json_files(p)) or bool(_camera_folders(p)))


def read_openpose(
    path: str | os.PathLike[str],
    fps: float | None = None,
    person: int | str | None = None,
    skeleton: str | None = None,
) -> Session2D:
    """Read an OpenPose JSON folder (one camera) or a folder of them (one sub-folder per camera)."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such folder; pass a folder of OpenPose *_keypoints.json files")
    if not p.is_dir():
        raise InputError(f"{p}: OpenPose input is a folder of per-frame JSON files, not a single file")
    folders = [p] if _json_files(p) else _camera_folders(p)
    if not folders:
        raise InputError(f"{p}: no OpenPose JSON files (*_keypoints.json) in this folder or its sub-folders")
    views = [_read_view(f, person, skeleton) for f in folders]
    n_frames = max(v[0].shape[0] for v in views)
    pixels = np.full((len(views), n_frames, len(BODY_25), 2), np.nan)
    conf = np.zeros((len(views), n_frames, len(BODY_25)), dtype=np.float32)
    notes: list[str] = []
    for c, (px, cf, view_notes) in enumerate(views):
        pixels[c, : px.shape[0]] = px
        conf[c, : cf.shape[0]] = cf
        notes.extend(view_notes)
        if px.shape[0] < n_frames:
            notes.append(f"{folders[c].name}: {px.shape[0]} frames, padded to {n_frames} with missing frames")
    rate, fps_note = _frame_rate(fps, p)
    if fps_note:
        notes.append(fps_note)
    return Session2D(
        pixels=pixels,
        confidence=conf,
        fps=rate,
        camera_names=tuple(f.name for f in folders),
        names=BODY_25,
        source_format="openpose",
        provenance={"path": str(p), "sha256": file_sha256(p)},
        notes=notes,
    )


def _json_files(folder: Path) -> list[Path]:
    files = [f for f in folder.iterdir() if f.is_file() and f.suffix.lower() == ".json"]
    keypoint_files = [f for f in files if f.name.endswith("_keypoints.json")]
    return keypoint_files or files


def _camera_folders(folder: Path) -> list[Path]:
    return sorted((d for d in folder.iterdir() if d.is_dir() and _json_files(d)), key=lambda d: _natural_key(d.name))


def _natural_key(name: str) -> list:
    return [int(tok) if tok.isdigit() else tok.lower() for tok in re.split(r"(\d+)", name)]


def _frame_numbers(files: list[Path]) -> list[int]:
    """Frame index of each file from the last number in its name; plain order when names carry none."""
    numbers = []
    for f in files:
        found = re.findall(r"\d+", f.name.removesuffix(".json").removesuffix("_keypoints"))
        numbers.append(int(found[-1]) if found else None)
    if None in numbers or len(set(numbers)) != len(numbers):
        return list(range(len(files)))
    first = min(numbers)
    return [n - first for n in numbers]


def _read_people(folder: Path) -> np.ndarray:
    """Every detection of one folder: (T, P, K, 3) x, y, confidence in OpenPose's per-frame slot order (not
    identities), NaN / confidence 0 where a slot or keypoint is empty."""
    files = sorted(_json_files(folder), key=lambda f: _natural_key(f.name))
    frames = _frame_numbers(files)
    n_frames = max(frames) + 1
    if n_frames > MAX_FRAMES:
        raise InputError(
            f"{folder}: frame numbers span {n_frames} frames, more than {MAX_FRAMES}; check the file names"
        )
    people: list[list[np.ndarray]] = [[] for _ in range(n_frames)]
    n_kp = None
    for f, frame in zip(files, frames, strict=True):
        for kp in _read_frame(f):
            if n_kp is None:
                n_kp = kp.shape[0]
            elif kp.shape[0] != n_kp:
                raise InputError(
                    f"{f}: a person with {kp.shape[0]} keypoints where earlier files had {n_kp}; mixed models?"
                )
            people[frame].append(kp)
    if n_kp is None:
        raise InputError(f"{folder}: no person detected in any of its {len(files)} OpenPose files")
    n_people = max(len(frame) for frame in people)
    stacked = np.full((n_frames, n_people, n_kp, 3), np.nan)
    stacked[..., 2] = 0.0
    for t, frame in enumerate(people):
        for i, kp in enumerate(frame):
            stacked[t, i] = kp
    return stacked


def _read_view(folder: Path, person: int | None, skeleton: str | None) -> tuple[np.ndarray, np.ndarray, list[str]]:
    stacked = _read_people(folder)
    n_people = stacked.shape[1]
    xy, conf, how = select_subject(
        stacked[..., :2], np.nan_to_num(stacked[..., 2]), "auto" if person is None else person
    )
    track = np.concatenate([xy, conf[..., None]], axis=-1)
    track_notes = [f"{folder.name}: up to {n_people} people per frame; {how}"] if n_people > 1 else []
    skel, skel_note = _skeleton(folder, track, skeleton)
    px, cf = map_to_body25(track[..., :2], track[..., 2], skel.names, skel.to_body25)
    return px, cf.astype(np.float32), track_notes + [skel_note]


@dataclass
class OpenPosePeople:
    """Every person detection of one or more cameras, BODY_25 names, in per-frame slot order (not identities).
    Shapes: C cameras, T frames, P slots (the most people any camera saw in one frame), 25 keypoints."""

    pixels: np.ndarray  # (C, T, P, 25, 2), NaN = missing
    confidence: np.ndarray  # (C, T, P, 25), 0 = missing
    camera_names: tuple[str, ...]
    fps: float
    notes: list[str] = field(default_factory=list)
    source_format: str = "openpose"

    @property
    def n_frames(self) -> int:
        return int(self.pixels.shape[1])


def read_openpose_people(
    path: str | os.PathLike[str], fps: float | None = None, skeleton: str | None = None
) -> OpenPosePeople:
    """Read an OpenPose JSON folder (one camera) or a folder of them, keeping every person of every frame (for
    cross-view association, `egosim.triangulation.association`); the slots are OpenPose's order, not people."""
    p = Path(path)
    if not p.is_dir():
        raise InputError(f"{p}: not a folder; pass a folder of OpenPose *_keypoints.json files")
    folders = [p] if _json_files(p) else _camera_folders(p)
    if not folders:
        raise InputError(f"{p}: no OpenPose JSON files (*_keypoints.json) in this folder or its sub-folders")
    views, notes = [], []
    for folder in folders:
        stacked = _read_people(folder)
        t, n_people, n_kp, _ = stacked.shape
        flat = stacked.reshape(t * n_people, n_kp, 3)
        skel, skel_note = _skeleton(folder, flat, skeleton)
        px, cf = map_to_body25(flat[..., :2], flat[..., 2], skel.names, skel.to_body25)
        views.append((px.reshape(t, n_people, len(BODY_25), 2), cf.reshape(t, n_people, len(BODY_25))))
        counts = np.isfinite(stacked[..., 0]).any(axis=-1).sum(axis=1)
        notes += [skel_note, f"{folder.name}: {int(counts.sum())} person detections in {t} frames (up to "
                  f"{int(counts.max())} per frame)"]  # fmt: skip
    n_frames = max(v[0].shape[0] for v in views)
    n_slots = max(v[0].shape[1] for v in views)
    pixels = np.full((len(views), n_frames, n_slots, len(BODY_25), 2), np.nan)
    conf = np.zeros((len(views), n_frames, n_slots, len(BODY_25)), dtype=np.float32)
    for c, (px, cf) in enumerate(views):
        pixels[c, : px.shape[0], : px.shape[1]] = px
        conf[c, : cf.shape[0], : cf.shape[1]] = cf
        if px.shape[0] < n_frames:
            notes.append(f"{folders[c].name}: {px.shape[0]} frames, padded to {n_frames} with missing frames")
    rate, fps_note = _frame_rate(fps, p)
    if fps_note:
        notes.append(fps_note)
    return OpenPosePeople(pixels, conf, tuple(f.name for f in folders), rate, notes)


def _read_frame(path: Path) -> list[np.ndarray]:
    """The people of one OpenPose file, each (K, 3) with undetected keypoints as NaN, confidence 0."""
    if path.stat().st_size > MAX_FILE_BYTES:
        raise InputError(f"{path}: {path.stat().st_size} bytes is too large for one OpenPose frame")
    try:
        data = json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc}); the file is truncated or corrupt, re-export it") from exc
    if not isinstance(data, dict) or not isinstance(data.get("people"), list):
        raise InputError(f"{path}: not an OpenPose keypoint file (no `people` list)")
    out = []
    for i, entry in enumerate(data["people"]):
        if not isinstance(entry, dict):
            raise InputError(f"{path}: person {i} is not a JSON object; not an OpenPose keypoint file")
        raw = entry.get("pose_keypoints_2d", [])  # Pose2Sim writes `{}` for "nobody associated"
        if not isinstance(raw, list):
            raise InputError(f"{path}: person {i} has `pose_keypoints_2d` that is not a list")
        if len(raw) == 0:
            continue
        try:
            kp = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{path}: person {i} has non-numeric keypoints ({exc})") from exc
        if kp.ndim != 1 or kp.size % 3:
            raise InputError(f"{path}: person {i} has {kp.size} values, not a multiple of 3 (x, y, confidence)")
        kp = kp.reshape(-1, 3)
        missing = ~np.isfinite(kp).all(axis=1) | (kp[:, 2] <= 0) | ((kp[:, 0] == 0) & (kp[:, 1] == 0))
        kp[missing] = (np.nan, np.nan, 0.0)
        if (~missing).any():
            out.append(kp)
    return out


def _size(kp: np.ndarray) -> float:
    xy = kp[kp[:, 2] > 0, :2]
    return float(np.linalg.norm(xy.max(axis=0) - xy.min(axis=0))) if len(xy) >= 2 else 0.0


def _skeleton(folder: Path, track: np.ndarray, name: str | None) -> tuple[Skeleton, str]:
    n_kp = track.shape[1]
    if name is not None:
        return skeleton_for_count(n_kp, name), f"{folder.name}: skeleton {name} (given)"
    if n_kp != 25:
        skel = skeleton_for_count(n_kp)
        return skel, f"{folder.name}: {n_kp} keypoints per person, read as {skel.name}"
    model = _pose2sim_model(folder)
    if model is not None:
        skel = BODY_25B if model == "body25b" else BODY_25_SKELETON
        return skel, f"{folder.name}: skeleton {skel.name} (pose_model in the Pose2Sim Config.toml)"
    ratio = _eye_ratio(track)
    skel = BODY_25B if ratio < EYES_NEXT_TO_NOSE else BODY_25_SKELETON
    return skel, f"{folder.name}: skeleton {skel.name} (keypoints 1-2 at {ratio:.2f} body sizes from the nose)"


def _eye_ratio(track: np.ndarray) -> float:
    """Median over frames of (|k1 - k0| + |k2 - k0|) / body size; small for BODY_25B (eyes), large for BODY_25."""
    ok = (track[:, :3, 2] > 0).all(axis=1)
    if not ok.any():
        return np.inf
    sub = track[ok]
    size = np.array([_size(kp) for kp in sub])
    d = np.linalg.norm(sub[:, 1, :2] - sub[:, 0, :2], axis=1) + np.linalg.norm(sub[:, 2, :2] - sub[:, 0, :2], axis=1)
    return float(np.median(d / np.maximum(size, 1e-9)))


def _pose2sim_files(folder: Path) -> list[Path]:
    """Pose2Sim Config.toml files that apply to a pose folder: the nearest first (trial, participant, session)."""
    return [d / "Config.toml" for d in [folder, *list(folder.parents)[:4]] if (d / "Config.toml").is_file()]


@functools.lru_cache(maxsize=32)
def _parsed_config(path: str, mtime_ns: int) -> dict:
    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return {}  # an unreadable Config.toml just gives no hints


def _pose2sim_value(folder: Path, section: str, key: str):
    for config in _pose2sim_files(folder):
        table = _parsed_config(str(config), config.stat().st_mtime_ns).get(section, {})
        value = table.get(key) if isinstance(table, dict) else None
        if value not in (None, "", "auto"):
            return value
    return None


def _pose2sim_model(folder: Path) -> str | None:
    model = _pose2sim_value(folder, "pose", "pose_model")
    if not isinstance(model, str):
        return None
    key = model.lower().replace("_", "")
    return key if key in ("body25", "body25b") else None


def _frame_rate(fps: float | None, folder: Path) -> tuple[float, str | None]:
    if fps is not None:
        if not np.isfinite(fps) or fps <= 0:
            raise InputError(f"frame rate must be a positive number, got {fps!r}; pass --fps N")
        return float(fps), None
    rate = _pose2sim_value(folder, "project", "frame_rate")
    if isinstance(rate, int | float) and rate > 0:
        return float(rate), f"frame rate {rate:g} fps from the Pose2Sim Config.toml"
    return DEFAULT_FPS, f"OpenPose files carry no frame rate; assumed {DEFAULT_FPS:g} fps (pass --fps N)"
