"""MCAP stream writing (CONTRACT §7): Foxglove JSON schemas where one fits, plain JSON schemas otherwise.

One `McapSink` per job. It counts messages per topic for report.json's `streams`. Images are
`foxglove.RawImage` (rgb8, base64 in JSON as Foxglove expects), body poses `foxglove.FrameTransforms`.
"""

from __future__ import annotations

import base64
import json
import os
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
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


class McapSink:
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

    def __enter__(self) -> McapSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_topics(path: str | os.PathLike[str]) -> Counter[str]:
    """Message count per topic of an MCAP file (for tests and the report)."""
    from mcap.reader import make_reader

    counts: Counter[str] = Counter()
    with open(path, "rb") as fh:
        for _schema, channel, _message in make_reader(fh).iter_messages():
            counts[channel.topic] += 1
    return counts


_WELL_KNOWN_TIME = {"google.protobuf.Timestamp", "google.protobuf.Duration"}


def proto_to_dict(message: Any) -> dict[str, Any]:
    """A decoded protobuf message as plain Python data, shaped like Foxglove's JSON encoding of the same schema:
    every field present (proto3 defaults included), snake_case names, `Timestamp`/`Duration` as `{sec, nsec}`,
    enums as their numbers, `bytes` fields as `bytes`."""
    out: dict[str, Any] = {}
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        if field.message_type is not None:
            if field.message_type.GetOptions().map_entry:
                out[field.name] = {k: _proto_value(v) for k, v in value.items()}
            elif _is_repeated(field):
                out[field.name] = [_proto_value(v) for v in value]
            else:
                out[field.name] = _proto_value(value)
        elif _is_repeated(field):
            out[field.name] = list(value)
        elif getattr(field, "has_presence", False) and not message.HasField(field.name):
            out[field.name] = None  # an unset `optional` scalar (e.g. a JointState's effort)
        else:
            out[field.name] = value
    return out


def _is_repeated(field: Any) -> bool:
    repeated = getattr(field, "is_repeated", None)  # protobuf >= 5.29; `label` is deprecated there
    return bool(repeated) if repeated is not None else field.label == field.LABEL_REPEATED


def _proto_value(value: Any) -> Any:
    descriptor = getattr(value, "DESCRIPTOR", None)
    if descriptor is None:
        return value
    if descriptor.full_name in _WELL_KNOWN_TIME:
        return {"sec": int(value.seconds), "nsec": int(value.nanos)}
    return proto_to_dict(value)


def iter_messages(
    path: str | os.PathLike[str], topics: str | Sequence[str] | None = None
) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """(topic, log time ns, message as plain data) of every message of an MCAP file (`topics`: only those), in
    log-time order. JSON channels are parsed; protobuf channels (Foxglove's typed messages) are decoded with
    the descriptors embedded in the file (`proto_to_dict`: `{sec, nsec}` times, `bytes` fields as bytes).
    A channel in any other encoding raises `ValueError` naming it."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    wanted = [topics] if isinstance(topics, str) else (list(topics) if topics is not None else None)
    factory = DecoderFactory()
    decoders: dict[int, Any] = {}
    with open(path, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages(topics=wanted, log_time_order=True):
            if channel.message_encoding == "json":
                yield channel.topic, int(message.log_time), json.loads(message.data)
                continue
            decode = decoders.get(channel.id)
            if decode is None:
                if channel.message_encoding != "protobuf" or schema is None:
                    raise ValueError(f"{path}: topic {channel.topic!r} is {channel.message_encoding!r}-encoded; "
                                     "egosim reads JSON and protobuf channels only")  # fmt: skip
                decode = decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
                if decode is None:
                    raise ValueError(f"{path}: topic {channel.topic!r} has a {schema.encoding!r} schema, "
                                     "not a protobuf one")  # fmt: skip
            yield channel.topic, int(message.log_time), proto_to_dict(decode(message.data))


def read_messages(path: str | os.PathLike[str], topic: str) -> list[tuple[int, dict[str, Any]]]:
    """(log time ns, message as plain data) of every message on `topic`, in log-time order, whatever the
    channel's encoding (JSON or protobuf, see `iter_messages`)."""
    return [(t, message) for _topic, t, message in iter_messages(path, [topic])]


#: the earlier name of `read_messages` (it read JSON channels only); kept for callers and tests
read_json_messages = read_messages
