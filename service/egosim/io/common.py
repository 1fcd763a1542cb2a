"""Shared steps of the importers: safe file reading, frame-rate resolution, and building canonical sessions."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from egosim.errors import InputError
from egosim.io.units import parse_axis, to_z_up
from egosim.keypoints import INDEX
from egosim.session import MAX_FRAMES, Session, Session2D, Subject, file_sha256, refuse_infinite

#: Text inputs larger than this are refused before reading (a guard against junk, not a format limit).
MAX_TEXT_BYTES = 1 << 30
DEFAULT_VIDEO_FPS = 30.0


def read_text(path: str | os.PathLike[str]) -> str:
    """The file as text; binary junk, unreadable or empty files are InputErrors."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_TEXT_BYTES:
            raise InputError(f"{p.name}: {size} bytes is too large for a text keypoint file")
        data = p.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read {p.name}: {exc.strerror or type(exc).__name__}") from exc
    if not data.strip():
        raise InputError(f"{p.name} is empty: nothing to import")
    if b"\x00" in data[:65536]:
        raise InputError(f"{p.name} looks binary, not text; check the file or pass --format")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def check_frames(n: int, what: str = "the file") -> int:
    if n <= 0:
        raise InputError(f"{what} holds no frames")
    if n > MAX_FRAMES:
        raise InputError(f"{what} declares {n} frames, more than the {MAX_FRAMES} egosim accepts; split the session")
    return int(n)


def resolve_fps(
    fps: float | None,
    file_fps: float | None = None,
    timestamps: np.ndarray | None = None,
    default: float | None = None,
    notes: list[str] | None = None,
) -> float:
    """--fps wins, then the file's rate, then the rate implied by timestamps, then `default` (noted)."""
    for value, source in ((fps, "argument"), (file_fps, "file")):
        if value is not None:
            try:
                rate = float(value)
            except (TypeError, ValueError):
                raise InputError(f"frame rate {value!r} ({source}) is not a number; pass --fps N") from None
            if np.isfinite(rate) and rate > 0:
                return rate
            if source == "argument":
                raise InputError(f"--fps must be a positive number, got {value!r}")
    if timestamps is not None and len(timestamps) > 1:
        steps = np.diff(np.asarray(timestamps, dtype=np.float64))
        steps = steps[np.isfinite(steps) & (steps > 0)]
        if steps.size:
            return float(1.0 / np.median(steps))
    if default is not None:
        if notes is not None:
            notes.append(f"the file stores no frame rate: assumed {default:g} fps (pass --fps N)")
        return float(default)
    raise InputError("the file stores no frame rate; pass --fps N")


def orient(
    points: np.ndarray,
    up_axis: str | None,
    default_up: str,
    pos25: bool = True,
    notes: list[str] | None = None,
    hint: np.ndarray | None = None,
) -> np.ndarray:
    """Rotate to z up: `up_axis` option, else detected from the body (canonical arrays) or from `hint` (an
    upward vector, e.g. the pelvis's), else `default_up`."""
    if up_axis is not None:
        up = str(up_axis)
        parse_axis(up)
        how = "given"
    else:
        detected = detect_up_axis(points) if pos25 else None
        if detected is None and hint is not None:
            detected = _axis_of(np.asarray(hint, dtype=np.float64), 0.8)
        up, how = (detected, "detected from the body") if detected else (default_up, "format convention")
    if notes is not None and up.lstrip("+") != "z":
        notes.append(f"up axis {up} ({how}) rotated to z up")
    elif notes is not None and up_axis is None:
        notes.append(f"up axis z ({how})")
    return to_z_up(points, up)


#: (lower, upper) keypoint pairs whose direction shows which way is up for a standing or sitting person.
_UPRIGHT = (("MidHip", "Neck"), ("MidHip", "Nose"), ("RAnkle", "RHip"), ("LAnkle", "LHip"))


def detect_up_axis(pos25: np.ndarray, threshold: float = 0.8) -> str | None:
    """The signed axis of the median trunk/leg direction when it is clearly vertical; None when lying or unsure."""
    vectors = []
    for lower, upper in _UPRIGHT:
        v = pos25[:, INDEX[upper]] - pos25[:, INDEX[lower]]
        v = v[np.isfinite(v).all(-1)]
        if len(v):
            n = np.linalg.norm(v, axis=-1, keepdims=True)
            vectors.append(v[n[:, 0] > 0] / n[n[:, 0] > 0])
    if not vectors:
        return None
    return _axis_of(np.median(np.concatenate(vectors), axis=0), threshold)


def _axis_of(direction: np.ndarray, threshold: float) -> str | None:
    norm = np.linalg.norm(direction)
    if not np.isfinite(norm) or norm == 0:
        return None
    direction /= norm
    axis = int(np.argmax(np.abs(direction)))
    if abs(direction[axis]) < threshold:
        return None
    return ("-" if direction[axis] < 0 else "") + "xyz"[axis]


def provenance(path: str | os.PathLike[str], fmt: str, options: dict[str, Any] | None = None) -> dict[str, Any]:
    p = Path(path)
    return {
        "path": str(p),
        "file": p.name,
        "sha256": file_sha256(p),
        "format": fmt,
        "options": {
            k: (str(v) if isinstance(v, os.PathLike) else v)
            for k, v in (options or {}).items()
            if isinstance(v, str | int | float | bool | os.PathLike | type(None))
        },  # fmt: skip
    }


def session3d(
    positions: np.ndarray,
    confidence: np.ndarray,
    *,
    fps: float,
    fmt: str,
    path,
    notes: list[str],
    timestamps: np.ndarray | None = None,
    options: dict[str, Any] | None = None,
) -> Session:
    refuse_infinite(positions)
    refuse_infinite(confidence, "confidence values")
    timestamps = None if timestamps is None else _clean_timestamps(timestamps, positions.shape[0], fps, notes)
    return Session(
        positions=positions,
        confidence=confidence,
        fps=fps,
        timestamps=timestamps,
        source_format=fmt,
        subject=Subject(),
        provenance=provenance(path, fmt, options),
        notes=notes,
    )


def session2d(
    pixels: np.ndarray,
    confidence: np.ndarray,
    *,
    fps: float,
    fmt: str,
    path,
    notes: list[str],
    camera_names: tuple[str, ...] = ("cam0",),
    options: dict[str, Any] | None = None,
) -> Session2D:
    pixels = np.asarray(pixels, dtype=np.float64)
    if pixels.ndim == 3:
        pixels, confidence = pixels[None], np.asarray(confidence)[None]
    check_frames(pixels.shape[1])
    refuse_infinite(pixels, "pixel coordinates")
    refuse_infinite(confidence, "confidence values")
    if not np.isfinite(pixels).any():
        raise InputError("every keypoint is missing (all NaN): the file holds no usable positions")
    return Session2D(
        pixels=pixels,
        confidence=confidence,
        fps=fps,
        camera_names=camera_names,
        source_format=fmt,
        provenance=provenance(path, fmt, options),
        notes=notes,
    )


def _clean_timestamps(ts: np.ndarray, n: int, fps: float, notes: list[str]) -> np.ndarray | None:
    ts = np.asarray(ts, dtype=np.float64).reshape(-1)
    if ts.shape != (n,) or not np.isfinite(ts).all() or (n > 1 and not (np.diff(ts) > 0).all()):
        notes.append("the file's time column is incomplete or not increasing: timestamps rebuilt from the frame rate")
        return None
    return ts - ts[0]
