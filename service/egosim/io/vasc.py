"""VASC / Lookit OpenPose arrays (`allframedata.npz` of InfantLab/VASC).

`keypoints_array` is (videos, frames, person slots, 75): BODY_25 x, y, confidence per slot in pixels, zero
rows = no detection, videos zero-padded at the end. One video is read (`video` option, default 0), trimmed
at its last detection. The slots are OpenPose's per-frame order, not identities, so people are tracked and
one subject chosen: by default the smallest of the persons seen in most frames, which in these child +
caregiver recordings is the child (`subject=largest` for the adult, or a track number). The frame rate is not
stored (Lookit webcams record about 30 fps): `--fps`, default 30.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.io.arrays import _load
from egosim.io.common import DEFAULT_VIDEO_FPS, resolve_fps, session2d
from egosim.io.skeletons import BODY_25_SKELETON, map_to_body25
from egosim.io.tracking import select_subject
from egosim.session import Session2D

KEY = "keypoints_array"


def is_vasc(keys: list[str], shape: tuple[int, ...]) -> bool:
    return KEY in keys and len(shape) == 4 and shape[-1] == 75


def read_vasc(
    path: str | os.PathLike[str],
    fps: float | None = None,
    *,
    video: int = 0,
    subject: str | int = "smallest",
    **_: object,
) -> Session2D:
    name = Path(path).name
    archive = _load(path)
    if isinstance(archive, np.ndarray) or KEY not in archive.files:
        raise InputError(f"{name}: no '{KEY}' array, so this is not a VASC OpenPose file; check --format")
    with archive as z:
        arr = np.asarray(z[KEY], dtype=np.float64)
    if arr.ndim != 4 or arr.shape[-1] != 75:
        raise InputError(f"{name}: {KEY} has shape {arr.shape}, expected (videos, frames, people, 75)")
    try:
        video = int(video)
    except (TypeError, ValueError):
        raise InputError(f"video={video!r} is not a number; use 0..{arr.shape[0] - 1}") from None
    if not 0 <= video < arr.shape[0]:
        raise InputError(f"video={video} but {name} holds {arr.shape[0]} videos; use 0..{arr.shape[0] - 1}")
    clip = arr[video].reshape(arr.shape[1], arr.shape[2], 25, 3)
    detected = (clip != 0).any(axis=(1, 2, 3))
    if not detected.any():
        raise InputError(f"{name}: video {video} has no detections")
    clip = clip[: int(np.flatnonzero(detected)[-1]) + 1]
    xy, conf = clip[..., :2].copy(), clip[..., 2].copy()
    xy[conf <= 0] = np.nan
    xy, conf, note = select_subject(xy, conf, subject)
    notes = [f"VASC file with {arr.shape[0]} videos: read video {video} (lookit.{video + 1:02d}; pass video=N)", note]
    pixels, confidence = map_to_body25(xy, conf, BODY_25_SKELETON.names, BODY_25_SKELETON.to_body25)
    rate = resolve_fps(fps, None, None, DEFAULT_VIDEO_FPS, notes)
    return session2d(
        pixels,
        confidence,
        fps=rate,
        fmt="vasc",
        path=path,
        notes=notes,
        camera_names=(f"lookit.{video + 1:02d}",),
        options={"video": video, "subject": subject},
    )
