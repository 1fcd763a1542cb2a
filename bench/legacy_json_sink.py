"""egosim's MCAP writer as it was before issue #15 (commit 6c48d94, `egosim.streams.McapSink`), kept for the
benchmark only: JSON channels everywhere, `foxglove.RawImage` as base64 rgb8 in JSON, `foxglove.FrameTransforms`
as JSON, written with `mcap.writer.Writer` (zstd chunks). `bench/bench_mcap.py` compares it with today's sink.
"""

from __future__ import annotations

import base64
import json
import os
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from mcap.writer import CompressionType, Writer

TOPIC_PREFIXES = ("/keypoints/", "/proprioception/", "/touch/", "/vision/", "/vestibular/", "/annotations/", "/tf")

_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}},
}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}

SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.FrameTransforms": {
        "title": "foxglove.FrameTransforms",
        "type": "object",
        "properties": {
            "transforms": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "timestamp": _TIME,
                        "parent_frame_id": {"type": "string"},
                        "child_frame_id": {"type": "string"},
                        "translation": _VEC3,
                        "rotation": _QUAT,
                    },
                },
            }
        },
    },
    "foxglove.RawImage": {
        "title": "foxglove.RawImage",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "frame_id": {"type": "string"},
            "width": {"type": "integer"},
            "height": {"type": "integer"},
            "encoding": {"type": "string"},
            "step": {"type": "integer"},
            "data": {"type": "string", "contentEncoding": "base64"},
        },
    },
    "foxglove.PointCloud": {"title": "foxglove.PointCloud", "type": "object"},
    "egosim.JointStates": {
        "title": "egosim.JointStates",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "name": {"type": "array", "items": {"type": "string"}},
            "position": {"type": "array", "items": {"type": "number"}},
            "velocity": {"type": "array", "items": {"type": "number"}},
            "effort": {"type": "array", "items": {"type": "number"}},
        },
    },
}


def stamp(log_time_ns: int) -> dict[str, int]:
    return {"sec": int(log_time_ns // 1_000_000_000), "nsec": int(log_time_ns % 1_000_000_000)}


def _floats(values: np.ndarray | Sequence[float]) -> list[float | None]:
    """JSON has no NaN: missing values become null. Rounded by numpy in one call (per-value rounding in Python
    cost more than the simulation for long sessions)."""
    arr = np.asarray(values, dtype=np.float64).ravel()
    out: list[float | None] = np.round(arr, 7).tolist()
    for i in np.flatnonzero(~np.isfinite(arr)):
        out[i] = None
    return out


class LegacyJsonSink:
    """Writes one job's streams into an MCAP file (zstd chunks, indexed)."""

    def __init__(
        self, path: str | os.PathLike[str], metadata: Mapping[str, Any] | None = None, keep: Sequence[str] = ()
    ) -> None:
        """`keep`: topics whose JSON messages are also kept in `kept[topic]` as (log time ns, message), for the
        pipeline's own checks of what a plugin wrote (the vestibular stream for `egosim.plausibility`) and its
        exports; an entry ending in "/" keeps every topic under that prefix."""
        self.path = Path(path)
        self.kept: dict[str, list[tuple[int, Mapping[str, Any]]]] = {t: [] for t in keep if not t.endswith("/")}
        self._keep_prefixes = tuple(t for t in keep if t.endswith("/"))
        self._fh: BinaryIO = open(self.path, "wb")  # closed in close()
        self._writer = Writer(self._fh, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="egosim")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: Counter[str] = Counter()
        self._closed = False
        if metadata:
            self.write_metadata("egosim", metadata)

    # -- registration -------------------------------------------------------------------------------------
    def _schema_id(self, name: str) -> int:
        if name not in self._schemas:
            schema = SCHEMAS.get(name, {"title": name, "type": "object"})
            self._schemas[name] = self._writer.register_schema(
                name=name, encoding="jsonschema", data=json.dumps(schema).encode()
            )
        return self._schemas[name]

    def _channel_id(self, topic: str, schema_name: str) -> int:
        if not topic.startswith(TOPIC_PREFIXES):
            raise ValueError(f"topic {topic!r} must start with one of {TOPIC_PREFIXES} (CONTRACT §7)")
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=self._schema_id(schema_name)
            )
        return self._channels[topic]

    # -- writing ------------------------------------------------------------------------------------------
    def write_metadata(self, name: str, values: Mapping[str, Any]) -> None:
        """MCAP metadata records hold string values: non-strings are JSON-encoded."""
        self._writer.add_metadata(name, {k: v if isinstance(v, str) else json.dumps(v) for k, v in values.items()})

    def write_json(
        self, topic: str, log_time_ns: int, message: Mapping[str, Any], schema_name: str | None = None
    ) -> None:
        channel = self._channel_id(topic, schema_name or "egosim." + topic.strip("/").replace("/", "."))
        data = json.dumps(message, separators=(",", ":"), allow_nan=False).encode()
        self._writer.add_message(channel, log_time=int(log_time_ns), data=data, publish_time=int(log_time_ns))
        self.counts[topic] += 1
        if topic in self.kept or (self._keep_prefixes and topic.startswith(self._keep_prefixes)):
            self.kept.setdefault(topic, []).append((int(log_time_ns), message))

    def write_transforms(
        self,
        log_time_ns: int,
        parents: Sequence[str],
        children: Sequence[str],
        translations: np.ndarray,
        quaternions_wxyz: np.ndarray,
        topic: str = "/tf",
    ) -> None:
        ts = stamp(log_time_ns)
        t = np.asarray(translations, dtype=np.float64).tolist()
        q = np.asarray(quaternions_wxyz, dtype=np.float64).tolist()
        transforms = [
            {
                "timestamp": ts,
                "parent_frame_id": parent,
                "child_frame_id": child,
                "translation": {"x": tr[0], "y": tr[1], "z": tr[2]},
                "rotation": {"x": ro[1], "y": ro[2], "z": ro[3], "w": ro[0]},
            }
            for parent, child, tr, ro in zip(parents, children, t, q, strict=True)
        ]
        self.write_json(topic, log_time_ns, {"transforms": transforms}, "foxglove.FrameTransforms")

    def write_image(self, topic: str, log_time_ns: int, rgb: np.ndarray, frame_id: str) -> None:
        img = np.ascontiguousarray(rgb, dtype=np.uint8)
        if img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"images must be (H, W, 3) uint8 RGB, got {img.shape}")
        h, w, _ = img.shape
        message = {
            "timestamp": stamp(log_time_ns),
            "frame_id": frame_id,
            "width": w,
            "height": h,
            "encoding": "rgb8",
            "step": w * 3,
            "data": base64.b64encode(img.tobytes()).decode("ascii"),
        }
        self.write_json(topic, log_time_ns, message, "foxglove.RawImage")

    def write_joint_states(
        self,
        topic: str,
        log_time_ns: int,
        names: Sequence[str],
        positions: np.ndarray,
        velocities: np.ndarray | None = None,
        efforts: np.ndarray | None = None,
    ) -> None:
        message: dict[str, Any] = {"timestamp": stamp(log_time_ns), "name": list(names), "position": _floats(positions)}
        if velocities is not None:
            message["velocity"] = _floats(velocities)
        if efforts is not None:
            message["effort"] = _floats(efforts)
        self.write_json(topic, log_time_ns, message, "egosim.JointStates")

    def write_points(self, topic: str, log_time_ns: int, names: Sequence[str], points: np.ndarray) -> None:
        """Named 3D points (keypoints), metres, world frame; missing points are null."""
        pts = np.asarray(points, dtype=np.float64)
        seen = np.isfinite(pts).all(axis=-1)
        rows = np.round(np.where(seen[:, None], pts, 0.0), 7).tolist()
        message = {
            "timestamp": stamp(log_time_ns),
            "frame_id": "world",
            "names": list(names),
            "points": [row if ok else None for row, ok in zip(rows, seen.tolist(), strict=True)],
        }
        self.write_json(topic, log_time_ns, message, "egosim.Keypoints")

    def close(self) -> None:
        if not self._closed:
            self._writer.finish()
            self._fh.close()
            self._closed = True

    def __enter__(self) -> LegacyJsonSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
