"""Video decoding with PyAV (FFmpeg's libraries): frames in presentation order, upright, with their
presentation times.

Why PyAV and not OpenCV's `VideoCapture`: PyAV gives each frame's presentation timestamp exactly (pts × the
stream's time base), so variable frame rates, a container that starts late, or dropped frames show up as they are
instead of being assumed from a nominal rate; it reads the display matrix (rotation metadata) per frame; its
wheels bundle FFmpeg with H.264, HEVC, VP8/VP9, AV1 (dav1d), MPEG-4, MJPEG and the common containers (MP4/MOV,
MKV/WebM, AVI); and its errors say what failed (no such file, not a video, no decoder). OpenCV is still
installed (MediaPipe imports it) but is not used for decoding.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from egosim.errors import InputError

#: File extensions taken for videos by `egosim triangulate` (anything else is a 2D keypoint input).
VIDEO_EXTENSIONS = (".mp4", ".m4v", ".mov", ".mkv", ".webm", ".avi", ".mpg", ".mpeg", ".ts", ".mts", ".m2ts",
                    ".wmv", ".flv", ".3gp", ".ogv")  # fmt: skip


def is_video_path(path: str | os.PathLike[str]) -> bool:
    """A path named like a video file (the content is checked when it is opened)."""
    return Path(path).suffix.lower() in VIDEO_EXTENSIONS


def _av():
    try:
        import av
    except ImportError as exc:
        raise InputError("reading video needs PyAV: run `scripts/dev setup` (or pip install 'egosim[video]')") from exc
    return av


@dataclass
class VideoInfo:
    """What the container says about its first video stream. `width`/`height` are of the upright picture."""

    path: str
    container: str
    codec: str
    width: int
    height: int
    rotation: int  # degrees the stored picture is turned counter-clockwise to show it upright (0, 90, 180, 270)
    fps: float  # the stream's average frame rate (nominal; times come from each frame's pts)
    frames: int | None  # the container's frame count when it has one
    duration_s: float | None
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {"container": self.container, "codec": self.codec, "width": self.width, "height": self.height,
                "rotation": self.rotation, "fps": round(self.fps, 6), "frames": self.frames,
                "duration_s": None if self.duration_s is None else round(self.duration_s, 6)}  # fmt: skip


def _rotation(frame) -> int:
    """Counter-clockwise quarter turns to apply (the display matrix rotation, snapped to 90°)."""
    try:
        angle = float(frame.rotation or 0.0)
    except (AttributeError, TypeError, ValueError):
        return 0
    return int(round(angle / 90.0)) % 4 * 90


class VideoReader:
    """`with VideoReader(path) as video: for rgb, t in video.frames(): ...` — upright (H, W, 3) uint8 RGB frames
    and their presentation times in seconds on the container's clock (pts × time base; often 0 at the start)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        av = _av()
        p = Path(path)
        if not p.is_file():
            raise InputError(f"{p}: no such video file")
        try:
            self._container = av.open(str(p), mode="r")
        except av.error.InvalidDataError as exc:
            raise InputError(f"{p.name}: not a readable video ({_reason(exc)}); pass an MP4, MOV, MKV, WebM or AVI "
                             "file") from exc  # fmt: skip
        except (av.error.FFmpegError, OSError) as exc:
            raise InputError(f"{p.name}: cannot open the video ({_reason(exc)})") from exc
        if not self._container.streams.video:
            self._container.close()
            raise InputError(f"{p.name}: the file has no video stream (a {self._container.format.name} file); pass a video")
        self._stream = self._container.streams.video[0]
        self._stream.thread_type = "AUTO"
        self.path = p
        codec_ctx = self._stream.codec_context
        codec = getattr(codec_ctx, "name", None) or "unknown"
        rate = self._stream.average_rate or self._stream.guessed_rate or self._stream.base_rate
        fps = float(rate) if rate else 0.0
        duration = None
        if self._stream.duration is not None and self._stream.time_base:
            duration = float(self._stream.duration * self._stream.time_base)
        self._first = self._peek()
        rotation = _rotation(self._first)
        w, h = int(self._first.width), int(self._first.height)
        if rotation in (90, 270):
            w, h = h, w
        self.info = VideoInfo(str(p), self._container.format.name, codec, w, h, rotation, fps,
                              int(self._stream.frames) or None, duration)  # fmt: skip

    def _decode(self) -> Iterator[Any]:
        av = _av()
        try:
            yield from self._container.decode(self._stream)
        except av.error.FFmpegError as exc:
            raise InputError(f"{self.path.name}: the video stream cannot be decoded ({_reason(exc)}: an unsupported "
                             "codec or a damaged file); re-encode it (e.g. to H.264 or VP9)") from exc  # fmt: skip

    def _peek(self):
        av = _av()
        codec_ctx = self._stream.codec_context
        try:
            self._iter = self._decode()
            first = next(self._iter, None)
        except InputError:
            raise
        except av.error.FFmpegError as exc:  # pragma: no cover - reported through _decode
            raise InputError(f"{self.path.name}: cannot decode ({_reason(exc)})") from exc
        if first is None:
            name = getattr(codec_ctx, "name", None) or "unknown"
            raise InputError(f"{self.path.name}: no frame could be decoded from its {name} video stream (an "
                             "unsupported codec or an empty file); re-encode it to H.264 or VP9")  # fmt: skip
        return first

    def frames(self, max_frames: int | None = None) -> Iterator[tuple[np.ndarray, float]]:
        """(rgb, seconds) per frame in presentation order; frames without a timestamp are refused."""
        time_base = self._stream.time_base or Fraction(1, 1)
        origin = None
        n = 0
        last = -np.inf
        frame = self._first
        while frame is not None and (max_frames is None or n < max_frames):
            pts = frame.pts if frame.pts is not None else frame.dts
            if pts is None:
                raise InputError(f"{self.path.name}: frame {n} has no presentation time; remux the file (e.g. into MP4)")
            t = float(pts * time_base)
            origin = t if origin is None else origin
            if t <= last:  # a repeated or out-of-order time: keep the frame, just after the last one
                t = last + 1e-6
            last = t
            rgb = frame.to_ndarray(format="rgb24")
            quarter = _rotation(frame) // 90
            if quarter:
                rgb = np.ascontiguousarray(np.rot90(rgb, k=quarter))
            yield rgb, t
            n += 1
            frame = next(self._iter, None)
        self.origin_s = origin

    def close(self) -> None:
        self._container.close()

    def __enter__(self) -> VideoReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def probe(path: str | os.PathLike[str]) -> VideoInfo:
    """The container's facts about a video (its first frame is decoded to check that it can be)."""
    with VideoReader(path) as video:
        return video.info


def _reason(exc: BaseException) -> str:
    text = getattr(exc, "strerror", None) or str(exc)
    return " ".join(str(text).split())[:160]
