"""MCAP stream writing (CONTRACT §7) through the official Foxglove SDK (`foxglove-sdk`).

One `McapSink` per job, with its own `foxglove.Context()` (never the SDK's process-global one: a Celery worker
runs many jobs in one process). Foxglove's typed messages (protobuf) wherever one fits:

- ``/tf`` — `foxglove.FrameTransforms`, one transform per body (``world`` → body);
- ``/vision/…`` — `foxglove.CompressedImage`, PNG by default (lossless), JPEG as an option (`image_format`);
- ``/scene/body`` — `foxglove.SceneUpdate`: the embodiment's geometry, each entity locked to its body's frame, so
  Foxglove's 3D panel shows the body moving with ``/tf`` (`write_scene`; built from a MuJoCo model by
  `egosim.scene`);
- ``/keypoints/input/skeleton``, ``/keypoints/retargeted/skeleton`` — `foxglove.SceneUpdate` skeletons (spheres
  and bones) in two colours (`write_skeleton`);
- ``/touch/scene`` — `foxglove.SceneUpdate`: a marker at every touching contact, locked to the touched body.

JSON channels where Foxglove has no message (joint vectors, keypoint tables, the IMU, contacts, annotations),
each with a real JSON Schema (`egosim.stream_schemas`). The sink counts messages per topic for report.json's
``streams``; `iter_messages`/`read_messages` read any of it back as plain data.
"""

from __future__ import annotations

import io
import json
import os
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from egosim.stream_schemas import SCHEMAS, infer_schema

TOPIC_PREFIXES = ("/keypoints/", "/proprioception/", "/touch/", "/vision/", "/vestibular/", "/annotations/", "/tf",
                  "/scene/")  # fmt: skip
#: Schemas of the well-known topics when a plugin names none.
TOPIC_SCHEMAS = {"/vestibular/imu": "egosim.Imu", "/touch/contacts": "egosim.Contacts", "/vision/hands": "egosim.HandViews"}
#: "png" (lossless CompressedImage, the default), "jpeg" (lossy CompressedImage, smallest and fastest), "raw"
#: (foxglove.RawImage rgb8 as protobuf bytes: no encoding, zstd finds what repeats from frame to frame)
IMAGE_FORMATS = ("png", "jpeg", "raw")
#: The embodiment's geometry (`Embodiment.scene`), written once at the first frame.
BODY_SCENE_TOPIC = "/scene/body"
#: Colours (r, g, b, a) of the two skeletons: the input keypoints and the embodiment's retargeted ones.
INPUT_COLOR = (1.0, 0.55, 0.0, 1.0)
RETARGETED_COLOR = (0.1, 0.6, 1.0, 1.0)
SHAPES = ("box", "sphere", "ellipsoid", "cylinder", "capsule", "mesh")
#: Poses (/tf, skeletons) are quantised to multiples of 2^-20 (0.95 µm, and 1e-6 of a unit quaternion): far below
#: any physical meaning, and the zeroed low mantissa bits halve the compressed size of /tf (81 → 34 kB for 60
#: MIMo frames).
QUANTUM = 2.0**-20


def _quantised(values: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(values, dtype=np.float64) / QUANTUM) * QUANTUM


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


class _FileRecordingErrors:
    """The file the SDK's writer writes through: a Python file, so that an OS error (a full disk, a file-size
    limit) keeps its errno. The SDK reports such a failure only as "MCAP error: I/O error"; the sink raises the
    recorded OSError instead, which the job runner can tell apart from a bug."""

    def __init__(self, path: Path) -> None:
        self._file = open(path, "wb")  # closed by McapSink.close
        self.failure: OSError | None = None

    def _guard(self, call: Any, *args: Any) -> Any:
        try:
            return call(*args)
        except OSError as exc:
            self.failure = self.failure or exc
            raise

    def write(self, data: bytes) -> int:
        return self._guard(self._file.write, data)

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._guard(self._file.seek, offset, whence)

    def flush(self) -> None:
        self._guard(self._file.flush)

    def tell(self) -> int:
        return self._file.tell()

    def close(self) -> None:
        try:
            self._guard(self._file.close)
        except OSError:
            pass  # recorded: McapSink.close raises it


class McapSink:
    """Writes one job's streams into an MCAP file (Foxglove SDK: zstd chunks, indexes, statistics)."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        metadata: Mapping[str, Any] | None = None,
        keep: Sequence[str] = (),
        *,
        image_format: str = "png",
        jpeg_quality: int = 90,
    ) -> None:
        """`keep`: topics whose JSON messages are also kept in `kept[topic]` as (log time ns, message), for the
        pipeline's own checks of what a plugin wrote (the vestibular stream for `egosim.plausibility`) and its
        exports; an entry ending in "/" keeps every topic under that prefix. `image_format` (`IMAGE_FORMATS`):
        "png" (lossless `foxglove.CompressedImage`, the default), "jpeg" (`jpeg_quality` 1–95) or "raw"
        (`foxglove.RawImage` rgb8). An existing file at `path` is replaced."""
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        if image_format not in IMAGE_FORMATS:
            raise ValueError(f"image_format must be one of {IMAGE_FORMATS}, not {image_format!r}")
        if not 1 <= int(jpeg_quality) <= 95:
            raise ValueError(f"jpeg_quality must be within 1..95, not {jpeg_quality!r}")
        self.path = Path(path)
        self.image_format = image_format
        self.jpeg_quality = int(jpeg_quality)
        self.kept: dict[str, list[tuple[int, Mapping[str, Any]]]] = {t: [] for t in keep if not t.endswith("/")}
        self._keep_prefixes = tuple(t for t in keep if t.endswith("/"))
        self._foxglove = foxglove
        self._context = foxglove.Context()  # one per job: channels and the file never touch the global context
        options = MCAPWriteOptions(compression=MCAPCompression.Zstd, profile="", compression_threads=0)
        self._file = _FileRecordingErrors(self.path)  # replaces an existing file
        self._writer = foxglove.open_mcap(self._file, context=self._context, writer_options=options)
        self._channels: dict[str, tuple[str, Any]] = {}
        self.counts: Counter[str] = Counter()
        self._closed = False
        if metadata:
            self.write_metadata("egosim", metadata)

    # -- registration -------------------------------------------------------------------------------------
    def _channel(self, topic: str, schema_name: str, make: Any) -> Any:
        entry = self._channels.get(topic)
        if entry is None:
            if not topic.startswith(TOPIC_PREFIXES):
                raise ValueError(f"topic {topic!r} must start with one of {TOPIC_PREFIXES} (CONTRACT §7)")
            entry = self._channels[topic] = (schema_name, make())
        elif entry[0] != schema_name:
            raise ValueError(f"topic {topic!r} carries {entry[0]}; it cannot also carry {schema_name}")
        return entry[1]

    def _typed(self, topic: str, kind: str) -> Any:
        channels = self._foxglove.channels
        return self._channel(topic, f"foxglove.{kind}", lambda: getattr(channels, f"{kind}Channel")(topic, context=self._context))

    def _json_channel(self, topic: str, schema_name: str, message: Mapping[str, Any]) -> Any:
        def make() -> Any:
            schema = SCHEMAS.get(schema_name) or infer_schema(schema_name, topic, message)
            data = json.dumps(schema, separators=(",", ":")).encode()
            return self._foxglove.Channel(topic, schema=self._foxglove.Schema(name=schema_name, encoding="jsonschema", data=data),
                                          message_encoding="json", context=self._context)  # fmt: skip

        return self._channel(topic, schema_name, make)

    # -- writing ------------------------------------------------------------------------------------------
    def write_metadata(self, name: str, values: Mapping[str, Any]) -> None:
        """MCAP metadata records hold string values: non-strings are JSON-encoded."""
        self._writer.write_metadata(name, {k: v if isinstance(v, str) else json.dumps(v) for k, v in values.items()})

    def attach(self, name: str, media_type: str, data: bytes, log_time_ns: int = 0) -> None:
        """An MCAP attachment (e.g. the job's options as ``application/json``)."""
        self._writer.attach(log_time=int(log_time_ns), create_time=int(log_time_ns), name=name, media_type=media_type,
                            data=bytes(data))  # fmt: skip

    def write_json(
        self, topic: str, log_time_ns: int, message: Mapping[str, Any], schema_name: str | None = None
    ) -> None:
        """A JSON message; `schema_name` picks a schema of `egosim.stream_schemas.SCHEMAS` (default: the topic's
        well-known one, else one inferred from the first message, named after the topic)."""
        name = schema_name or TOPIC_SCHEMAS.get(topic) or "egosim." + topic.strip("/").replace("/", ".")
        channel = self._json_channel(topic, name, message)
        data = json.dumps(message, separators=(",", ":"), allow_nan=False).encode()
        channel.log(data, log_time=int(log_time_ns))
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
        m = self._foxglove.messages
        channel = self._typed(topic, "FrameTransforms")
        ts = m.Timestamp(*divmod(int(log_time_ns), 1_000_000_000))
        t = _quantised(translations).tolist()
        q = _quantised(quaternions_wxyz).tolist()
        if not (len(parents) == len(children) == len(t) == len(q)):
            raise ValueError(f"{len(parents)} parents, {len(children)} children, {len(t)} translations and "
                             f"{len(q)} rotations: one of each per transform")  # fmt: skip
        transforms = [
            m.FrameTransform(timestamp=ts, parent_frame_id=parent, child_frame_id=child,
                             translation=m.Vector3(x=tr[0], y=tr[1], z=tr[2]),
                             rotation=m.Quaternion(x=ro[1], y=ro[2], z=ro[3], w=ro[0]))  # fmt: skip
            for parent, child, tr, ro in zip(parents, children, t, q, strict=True)
        ]
        channel.log(m.FrameTransforms(transforms=transforms), log_time=int(log_time_ns))
        self.counts[topic] += 1

    def encode_image(self, rgb: np.ndarray) -> tuple[bytes, str]:
        """(compressed bytes, Foxglove format) of an (H, W, 3) uint8 RGB image in this sink's `image_format`."""
        from PIL import Image

        img = np.ascontiguousarray(rgb, dtype=np.uint8)
        if img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"images must be (H, W, 3) uint8 RGB, got {img.shape}")
        buffer = io.BytesIO()
        if self.image_format == "png":
            # zlib level 3: on MIMo's 64×64 eyes 0.34 ms and 3.9 kB an image, against 0.52 ms and 3.8 kB at the
            # default 6 (level 1: 0.30 ms, 4.2 kB) — the eyes are written every frame, so speed wins the last 4 %.
            Image.fromarray(img, "RGB").save(buffer, format="PNG", compress_level=3)
        else:
            Image.fromarray(img, "RGB").save(buffer, format="JPEG", quality=self.jpeg_quality)
        return buffer.getvalue(), self.image_format

    def write_image(self, topic: str, log_time_ns: int, rgb: np.ndarray, frame_id: str) -> None:
        m = self._foxglove.messages
        if self.image_format == "raw":
            img = np.ascontiguousarray(rgb, dtype=np.uint8)
            if img.ndim != 3 or img.shape[2] != 3:
                raise ValueError(f"images must be (H, W, 3) uint8 RGB, got {img.shape}")
            h, w, _ = img.shape
            ts = m.Timestamp(*divmod(int(log_time_ns), 1_000_000_000))
            self._typed(topic, "RawImage").log(m.RawImage(timestamp=ts, frame_id=frame_id, width=w, height=h, encoding="rgb8",
                                                          step=3 * w, data=img.tobytes()), log_time=int(log_time_ns))  # fmt: skip
            self.counts[topic] += 1
            return
        data, fmt = self.encode_image(rgb)
        channel = self._typed(topic, "CompressedImage")
        ts = m.Timestamp(*divmod(int(log_time_ns), 1_000_000_000))
        channel.log(m.CompressedImage(timestamp=ts, frame_id=frame_id, data=data, format=fmt), log_time=int(log_time_ns))
        self.counts[topic] += 1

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

    def write_skeleton(
        self,
        topic: str,
        log_time_ns: int,
        names: Sequence[str],
        points: np.ndarray,
        bones: Sequence[tuple[str, str]],
        color: Sequence[float],
        radius_m: float = 0.012,
        entity_id: str = "skeleton",
    ) -> None:
        """Keypoints as a `foxglove.SceneUpdate` skeleton in the world frame: a sphere per seen point and a line
        per bone whose two ends are seen (one entity, replaced every frame)."""
        m = self._foxglove.messages
        channel = self._typed(topic, "SceneUpdate")
        pts = np.asarray(points, dtype=np.float64)
        seen = np.isfinite(pts).all(axis=-1)
        colour = m.Color(r=color[0], g=color[1], b=color[2], a=color[3])
        size = m.Vector3(x=2 * radius_m, y=2 * radius_m, z=2 * radius_m)
        identity = m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        spheres = [
            m.SpherePrimitive(pose=m.Pose(position=m.Vector3(x=p[0], y=p[1], z=p[2]), orientation=identity), size=size,
                              color=colour)  # fmt: skip
            for p in _quantised(pts[seen]).tolist()
        ]
        index = {n: i for i, n in enumerate(names)}
        ends = [(index[a], index[b]) for a, b in bones if a in index and b in index and seen[index[a]] and seen[index[b]]]
        rows = _quantised(np.where(seen[:, None], pts, 0.0)).tolist()
        line_points = [m.Point3(x=p[0], y=p[1], z=p[2]) for i, j in ends for p in (rows[i], rows[j])]
        lines = [m.LinePrimitive(type=m.LinePrimitiveLineType.LineList, pose=m.Pose(orientation=identity),
                                 thickness=radius_m, points=line_points, color=colour)] if line_points else []  # fmt: skip
        ts = m.Timestamp(*divmod(int(log_time_ns), 1_000_000_000))
        entity = m.SceneEntity(timestamp=ts, frame_id="world", id=entity_id, spheres=spheres, lines=lines)
        channel.log(m.SceneUpdate(entities=[entity]), log_time=int(log_time_ns))
        self.counts[topic] += 1

    def write_scene(self, topic: str, log_time_ns: int, entities: Sequence[Mapping[str, Any]]) -> None:
        """Scene entities as one `foxglove.SceneUpdate`, from plain descriptions (no Foxglove types needed)::

            {"id": "body:hip", "frame_id": "hip",          # a /tf child frame: the entity moves with it
             "frame_locked": True,                          # default True
             "primitives": [{"shape": "capsule",           # box sphere ellipsoid cylinder capsule mesh
                             "position": [x, y, z], "quaternion_wxyz": [w, x, y, z],   # in frame_id
                             "size": [sx, sy, sz],          # full extents, m: box edges; sphere/ellipsoid
                                                            # diameters; cylinder/capsule: diameter, diameter,
                                                            # length of the straight part (capsules get two caps)
                             "color": [r, g, b, a],
                             "vertices": [[x, y, z], ...], "faces": [[i, j, k], ...]}]}   # mesh only

        Entities live until replaced (lifetime 0): write the geometry once, at the first frame."""
        m = self._foxglove.messages
        channel = self._typed(topic, "SceneUpdate")
        ts = m.Timestamp(*divmod(int(log_time_ns), 1_000_000_000))
        out = []
        for entity in entities:
            parts: dict[str, list[Any]] = {"cubes": [], "spheres": [], "cylinders": [], "triangles": []}
            for p in entity.get("primitives", ()):
                _add_primitive(m, parts, p)
            out.append(m.SceneEntity(timestamp=ts, frame_id=str(entity["frame_id"]), id=str(entity["id"]),
                                     frame_locked=bool(entity.get("frame_locked", True)), **parts))  # fmt: skip
        channel.log(m.SceneUpdate(entities=out), log_time=int(log_time_ns))
        self.counts[topic] += 1

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            # foxglove.Channel (our JSON channels) registers itself in a module-level dict for foxglove.log and
            # never leaves it: dropped here, so a worker that runs many jobs does not keep every job's channels
            registry = getattr(getattr(self._foxglove, "channel", None), "_channels_by_id", None)
            for _name, channel in self._channels.values():
                if isinstance(registry, dict) and isinstance(channel, self._foxglove.Channel):
                    registry.pop(channel.id(), None)
                channel.close()
            try:
                self._writer.close()
            except Exception as exc:
                if self._file.failure is not None:
                    raise self._file.failure from exc
                raise
            finally:
                self._file.close()
            if self._file.failure is not None:  # a write the SDK did not report failed: the file is incomplete
                raise self._file.failure

    def __enter__(self) -> McapSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _add_primitive(m: Any, parts: dict[str, list[Any]], p: Mapping[str, Any]) -> None:
    shape = p.get("shape")
    if shape not in SHAPES:
        raise ValueError(f"scene primitive shape must be one of {SHAPES}, not {shape!r}")
    pos = [float(v) for v in p.get("position", (0.0, 0.0, 0.0))]
    w, x, y, z = (float(v) for v in p.get("quaternion_wxyz", (1.0, 0.0, 0.0, 0.0)))
    r, g, b, a = (float(v) for v in p.get("color", (0.8, 0.8, 0.8, 1.0)))
    colour = m.Color(r=r, g=g, b=b, a=a)
    rotation = m.Quaternion(x=x, y=y, z=z, w=w)
    pose = m.Pose(position=m.Vector3(x=pos[0], y=pos[1], z=pos[2]), orientation=rotation)
    if shape == "mesh":
        vertices = np.asarray(p["vertices"], dtype=np.float64).reshape(-1, 3).tolist()
        faces = np.asarray(p["faces"], dtype=np.int64).reshape(-1).tolist()
        parts["triangles"].append(m.TriangleListPrimitive(pose=pose, points=[m.Point3(x=v[0], y=v[1], z=v[2]) for v in vertices],
                                                          color=colour, indices=faces))  # fmt: skip
        return
    sx, sy, sz = (float(v) for v in p["size"])
    if shape == "box":
        parts["cubes"].append(m.CubePrimitive(pose=pose, size=m.Vector3(x=sx, y=sy, z=sz), color=colour))
    elif shape in ("sphere", "ellipsoid"):
        parts["spheres"].append(m.SpherePrimitive(pose=pose, size=m.Vector3(x=sx, y=sy, z=sz), color=colour))
    else:
        parts["cylinders"].append(m.CylinderPrimitive(pose=pose, size=m.Vector3(x=sx, y=sy, z=sz), bottom_scale=1.0,
                                                      top_scale=1.0, color=colour))  # fmt: skip
        if shape == "capsule":  # the two caps, at ±length/2 along the primitive's own z axis
            axis = _rotate((w, x, y, z), (0.0, 0.0, sz / 2))
            for sign in (1.0, -1.0):
                centre = m.Vector3(x=pos[0] + sign * axis[0], y=pos[1] + sign * axis[1], z=pos[2] + sign * axis[2])
                parts["spheres"].append(m.SpherePrimitive(pose=m.Pose(position=centre, orientation=rotation),
                                                          size=m.Vector3(x=sx, y=sy, z=sx), color=colour))  # fmt: skip


def _rotate(q_wxyz: Sequence[float], v: Sequence[float]) -> tuple[float, float, float]:
    w, x, y, z = q_wxyz
    vx, vy, vz = v
    # v' = v + 2 q_vec × (q_vec × v + w v)
    cx, cy, cz = y * vz - z * vy + w * vx, z * vx - x * vz + w * vy, x * vy - y * vx + w * vz
    return (vx + 2 * (y * cz - z * cy), vy + 2 * (z * cx - x * cz), vz + 2 * (x * cy - y * cx))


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
