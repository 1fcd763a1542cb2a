"""What the dashboard's job view draws, computed from a job's own streams.mcap and report: per-frame series
(position error, joint angles and limit proximity, vestibular, touch, hand regard), episodes, flagged frames,
and single frames (keypoints, body frames, eye images). One `JobView` per job is built once (about a second for
a 10-minute session) and kept in a small in-process cache; eye images are read per frame through the file's
index. The API routes (`egosim.api.routes.views`) only slice, decimate and encode what is here."""

from __future__ import annotations

import io
import json
import math
import os
import threading
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from egosim.dashboard.mcap_messages import StreamsUnreadable, channels, messages
from egosim.keypoints import BONES

KEYPOINTS_IN, KEYPOINTS_OUT = "/keypoints/input", "/keypoints/retargeted"
JOINTS, LIMITS, IMU = "/proprioception/joints", "/proprioception/limits", "/vestibular/imu"
TOUCH_TOTALS, CONTACT_STATE, REGARD_STATE = "/touch/totals", "/annotations/contact_state", "/annotations/regard_state"
TOUCH_EVENTS, REGARD_EVENTS, TF = "/annotations/self_touch", "/annotations/hand_regard", "/tf"
TOUCH_LOCATIONS = "/touch/locations"  # canonical: force on every TinyTouch location, any contact (support included)
EYES = {"left": "/vision/left", "right": "/vision/right"}
ANAGLYPH = "/vision/anaglyph"
HANDS = ("LH", "RH")


def _done() -> threading.Event:
    event = threading.Event()
    event.set()
    return event


@dataclass
class Series:
    """One plot's data: `values` (frames, columns) over the job's frames, NaN where nothing was recorded."""

    name: str
    label: str
    unit: str
    columns: list[str]
    values: np.ndarray
    kind: str = "line"  # line | raster (cells drawn where finite) | state (0/1 per column)

    def meta(self) -> dict[str, Any]:
        return {"name": self.name, "label": self.label, "unit": self.unit, "kind": self.kind,
                "columns": self.columns}


@dataclass
class JobView:
    times_s: np.ndarray  # (T,) session time of each frame
    names: list[str]  # keypoint names
    input_points: np.ndarray  # (T, K, 3) m
    embodiment_points: np.ndarray  # (T, K, 3) m (scaled about MidHip by the report's position_scale)
    series: dict[str, Series]
    flagged: np.ndarray  # (T,) bool
    episodes: list[dict[str, Any]]
    bodies: list[str] = field(default_factory=list)  # /tf child frames
    body_parents: list[str] = field(default_factory=list)
    body_points: np.ndarray | None = None  # (T, B, 3) m
    topics: dict[str, int] = field(default_factory=dict)
    image_topics: dict[str, str] = field(default_factory=dict)  # side → topic
    thresholds: dict[str, float | None] = field(default_factory=dict)
    path: Path | None = None
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    #: set once every series is decoded (a view built from CORE only completes in the background)
    complete: threading.Event = field(default_factory=_done, repr=False)
    error: str | None = None

    @property
    def frames(self) -> int:
        return len(self.times_s)

    def frame_time_ns(self, frame: int) -> int:
        return int(round(float(self.times_s[frame]) * 1e9))


# -- building -------------------------------------------------------------------------------------------------
_NAN3 = [np.nan, np.nan, np.nan]


def _points(message: Mapping[str, Any], names: Sequence[str]) -> np.ndarray:
    got = message.get("names") or []
    pts = message.get("points") or []
    if got == names and len(pts) == len(names):  # the usual case: the same names in the same order
        try:
            return np.array([_NAN3 if p is None else p for p in pts], dtype=np.float64)[:, :3]
        except (TypeError, ValueError):
            pass  # points as {x, y, z}, or ragged: the slow way below
    out = np.full((len(names), 3), np.nan)
    index = {n: i for i, n in enumerate(got)}
    for k, name in enumerate(names):
        i = index.get(name)
        if i is not None and i < len(pts) and pts[i] is not None:
            p = pts[i]
            out[k] = [p["x"], p["y"], p["z"]] if isinstance(p, Mapping) else p[:3]
    return out


def _joint_rows(message: Mapping[str, Any]) -> tuple[list[str], list[float | None]]:
    """egosim.JointStates ({name: [...], position: [...]}) or foxglove.JointStates ({joints: [{name, position}]})."""
    if "joints" in message:
        joints = message.get("joints") or []
        return [j.get("name", "") for j in joints], [j.get("position") for j in joints]
    return list(message.get("name") or []), list(message.get("position") or [])


def _floats(values: Sequence[Any]) -> np.ndarray:
    try:
        return np.array(values, dtype=np.float64)  # None → nan
    except (TypeError, ValueError):
        return np.array([np.nan if v is None else float(v) for v in values], dtype=np.float64)


def _frame_index(times_ns: np.ndarray, t_ns: int) -> int:
    """The frame whose time is nearest `t_ns`."""
    i = int(np.searchsorted(times_ns, t_ns))
    if i >= len(times_ns):
        return len(times_ns) - 1
    if i > 0 and abs(times_ns[i - 1] - t_ns) <= abs(times_ns[i] - t_ns):
        return i - 1
    return i


def _table(rows: dict[int, dict[str, float]], columns: list[str], n: int) -> np.ndarray:
    out = np.full((n, len(columns)), np.nan)
    where = {c: j for j, c in enumerate(columns)}
    for i, row in rows.items():
        for c, v in row.items():
            out[i, where[c]] = v
    return out


#: what the first paint needs (the position error and its flags, the episodes): decoded first, the rest after
CORE = (KEYPOINTS_IN, KEYPOINTS_OUT, LIMITS, TOUCH_EVENTS, REGARD_EVENTS)
#: the series each topic gives: (name, label, unit, kind), for the overview before they are decoded
EXPECTED = {
    JOINTS: [("joint_angles", "Joint angles", "deg", "line")],
    IMU: [("vestibular_acc", "Head linear acceleration", "m/s²", "line"),
          ("vestibular_gyro", "Head angular velocity", "rad/s", "line")],
    CONTACT_STATE: [("touch_locations", "Self-touch per location (largest force)", "N", "raster")],
    TOUCH_LOCATIONS: [("touch_all_locations", "Touch per location, any contact (support included)", "N", "raster")],
    TOUCH_TOTALS: [("touch_bodies", "Touch force per body part", "N", "raster")],
    REGARD_STATE: [("hand_regard", "Hand regard (hand in view)", "1", "state")],
}


def series_meta(view: JobView) -> list[dict[str, Any]]:
    """Every series the view has or will have once complete (columns empty until decoded)."""
    out = [s.meta() for s in view.series.values()]
    have = set(view.series)
    for topic, items in EXPECTED.items():
        if view.complete.is_set() or topic not in view.topics:
            continue
        out.extend({"name": n, "label": label, "unit": unit, "kind": kind, "columns": []}
                   for n, label, unit, kind in items if n not in have)
    return out


def build_view(path: str | Path, report: Mapping[str, Any] | None = None,
               only: Sequence[str] | None = None) -> JobView:
    """Decode everything the job view plots from one streams.mcap (JSON or protobuf channels)."""
    path = Path(path)
    report = report or {}
    info = channels(path)
    if KEYPOINTS_IN not in info:
        raise StreamsUnreadable(f"streams.mcap has no {KEYPOINTS_IN} topic: the job view needs the input keypoints")
    wanted = [t for t in (KEYPOINTS_IN, KEYPOINTS_OUT, JOINTS, LIMITS, IMU, TOUCH_TOTALS, CONTACT_STATE, REGARD_STATE,
                          TOUCH_EVENTS, REGARD_EVENTS, TOUCH_LOCATIONS) if t in info and (only is None or t in only)]  # /tf: on demand (load_bodies)
    names: list[str] = []
    outputs: dict[int, np.ndarray] = {}
    joint_names: list[str] = []
    joint_rows: dict[int, np.ndarray] = {}
    limit_names: list[str] = []
    limit_rows: dict[int, np.ndarray] = {}
    imu: dict[int, tuple[list, list]] = {}
    totals: dict[int, dict[str, float]] = {}
    contact: dict[int, dict[str, float]] = {}
    regard: dict[int, dict[str, float]] = {}
    located: dict[int, dict[str, float]] = {}
    episodes: list[dict[str, Any]] = []
    pending: list[tuple[str, int, dict[str, Any]]] = []  # every other message, placed once the frames are known

    def place(topic: str, t_ns: int, m: dict[str, Any], i: int) -> None:
        nonlocal joint_names, limit_names
        if topic == KEYPOINTS_OUT:
            outputs[i] = _points(m, names)
        elif topic == JOINTS:
            jn, pos = _joint_rows(m)
            if not joint_names:
                joint_names = jn
            if jn == joint_names:
                joint_rows[i] = _floats(pos)
        elif topic == LIMITS:
            ln = list(m.get("names") or m.get("name") or [])
            if not limit_names:
                limit_names = ln
            if ln == limit_names:
                limit_rows[i] = _floats(m.get("proximity") or [])
        elif topic == IMU:
            imu[i] = (_vec(m.get("linear_acceleration")), _vec(m.get("angular_velocity")))
        elif topic == TOUCH_TOTALS:
            totals[i] = {k: float(v) for k, v in (m.get("bodies") or {}).items()}
        elif topic == CONTACT_STATE:
            cells: dict[str, float] = {}
            for cells_of_limb in (m.get("limbs") or {}).values():
                for cell in cells_of_limb or []:
                    loc = str(cell.get("location"))
                    cells[loc] = max(cells.get(loc, 0.0), float(cell.get("force") or 0.0))
            contact[i] = cells
        elif topic == TOUCH_LOCATIONS:
            names_, forces = m.get("locations") or [], m.get("force") or []
            touched = m.get("touched") or [f > 0 for f in forces]
            located[i] = {str(loc): float(f or 0.0) for loc, f, on in zip(names_, forces, touched, strict=False) if on}
        elif topic == REGARD_STATE:
            regard[i] = {h: 1.0 if m.get(h) else 0.0 for h in HANDS}
        elif topic in (TOUCH_EVENTS, REGARD_EVENTS):
            episodes.append({k: m.get(k) for k in ("kind", "limb", "onset_s", "offset_s", "duration_s", "location",
                                                   "locations", "region")})

    keyed: list[tuple[int, np.ndarray]] = []
    for topic, t_ns, m in messages(path, wanted, in_time_order=False):
        if topic == KEYPOINTS_IN:
            if not names:
                names = list(m.get("names") or [])
            keyed.append((t_ns, _points(m, names)))
        else:
            pending.append((topic, t_ns, m))
    if not keyed:
        raise StreamsUnreadable(f"streams.mcap has no messages on {KEYPOINTS_IN}")
    keyed.sort(key=lambda row: row[0])
    times = [t for t, _ in keyed]
    inputs = [p for _, p in keyed]
    frame_times = np.asarray(times, dtype=np.int64)
    for topic, t_ns, m in pending:  # each message on the frame nearest its log time
        place(topic, t_ns, m, _frame_index(frame_times, t_ns))

    n = len(times)
    times_s = np.asarray(times, dtype=np.float64) / 1e9
    inp = np.stack(inputs)
    out = np.full_like(inp, np.nan)
    for i, row in outputs.items():
        out[i] = row
    scale = float(report.get("position_scale") or 1.0)
    if scale != 1.0 and "MidHip" in names:  # CONTRACT §4: embodiments that cannot be resized are compared scaled
        root = out[:, names.index("MidHip")][:, None, :]
        out = root + scale * (out - root)

    used = [k for k, name in enumerate(names) if name in set(report.get("keypoints_used") or names)]
    err = np.linalg.norm(inp - out, axis=-1) * 1000.0  # (T, K) mm
    err_used = err[:, used] if used else err
    with np.errstate(invalid="ignore"):
        counts = np.isfinite(err_used).sum(axis=1)
        per_frame = np.where(counts > 0, np.nansum(err_used, axis=1) / np.maximum(counts, 1), np.nan)

    series: dict[str, Series] = {}
    quality = report.get("quality") or {}
    threshold = quality.get("error_threshold_mm")
    limit_threshold = quality.get("limit_error_threshold_mm")
    series["position_error"] = Series("position_error", "Mean keypoint position error", "mm", ["error"],
                                      per_frame[:, None])
    series["keypoint_error"] = Series("keypoint_error", "Position error per keypoint", "mm",
                                      [names[k] for k in used], err_used)

    limits = None
    if limit_rows:
        limits = np.full((n, len(limit_names)), np.nan)
        for i, row in limit_rows.items():
            limits[i, : len(row)] = row[: len(limit_names)]
    if joint_rows:
        angles = np.full((n, len(joint_names)), np.nan)
        for i, row in joint_rows.items():
            angles[i, : len(row)] = row[: len(joint_names)]
        series["joint_angles"] = Series("joint_angles", "Joint angles", "deg", joint_names, np.degrees(angles))
    if limits is not None:
        series["joint_limits"] = Series("joint_limits", "Joint-limit proximity (0 free, 1 at the limit)", "1",
                                        limit_names, limits, kind="raster")
    if imu:
        acc = np.full((n, 3), np.nan)
        gyro = np.full((n, 3), np.nan)
        for i, (a, g) in imu.items():
            acc[i], gyro[i] = a, g
        series["vestibular_acc"] = Series("vestibular_acc", "Head linear acceleration", "m/s²", ["x", "y", "z"], acc)
        series["vestibular_gyro"] = Series("vestibular_gyro", "Head angular velocity", "rad/s", ["x", "y", "z"], gyro)
    if contact:
        locations = sorted({loc for cells in contact.values() for loc in cells}, key=_location_key)
        series["touch_locations"] = Series("touch_locations", "Self-touch per location (largest force)", "N",
                                           locations, _table(contact, locations, n), kind="raster")
    if located:
        locations = sorted({loc for cells in located.values() for loc in cells}, key=_location_key)
        series["touch_all_locations"] = Series("touch_all_locations", "Touch per location, any contact (support "
                                               "included)", "N", locations, _table(located, locations, n), kind="raster")
    if totals:
        parts = list(next(iter(totals.values())).keys())
        for row in totals.values():
            parts.extend(k for k in row if k not in parts)
        series["touch_bodies"] = Series("touch_bodies", "Touch force per body part", "N", parts,
                                        _table(totals, parts, n), kind="raster")
    if regard:
        series["hand_regard"] = Series("hand_regard", "Hand regard (hand in view)", "1", list(HANDS),
                                       _table(regard, list(HANDS), n), kind="state")

    # report["quality"]'s rule (egosim.pipeline): error above the session's threshold, or a joint at its limit
    # with the error above the lower one. "At its limit" here is the limit sensor's 1 (the stream's view).
    error = np.nan_to_num(per_frame, nan=0.0)
    flagged = error > (threshold if threshold is not None else math.inf)
    if limits is not None and limit_threshold is not None:
        flagged |= (np.nan_to_num(limits, nan=0.0) >= 1.0).any(axis=1) & (error > limit_threshold)

    episodes.sort(key=lambda e: (e.get("onset_s") or 0.0, e.get("kind") or ""))
    images = {side: topic for side, topic in EYES.items() if info.get(topic) and info[topic].messages}
    return JobView(times_s=times_s, names=names, input_points=inp, embodiment_points=out, series=series,
                   flagged=flagged, episodes=episodes,
                   topics={t: c.messages for t, c in info.items()}, image_topics=images,
                   thresholds={"error_mm": threshold, "limit_error_mm": limit_threshold}, path=path)


def load_bodies(view: JobView) -> JobView:
    """The embodiment's body frames (/tf child frames, world positions) per frame, read once on first use."""
    with view.lock:
        if view.body_points is not None or view.path is None or TF not in view.topics:
            return view
        times_ns = np.round(view.times_s * 1e9).astype(np.int64)
        bodies: list[str] = []
        parents: list[str] = []
        points = None
        for _topic, t_ns, m in messages(view.path, [TF], in_time_order=False):
            transforms = m.get("transforms") or []
            child = [tr.get("child_frame_id", "") for tr in transforms]
            if points is None:
                bodies, parents = child, [tr.get("parent_frame_id", "") for tr in transforms]
                points = np.full((view.frames, len(bodies), 3), np.nan)
            if child == bodies:
                points[_frame_index(times_ns, t_ns)] = [[tr["translation"][a] for a in "xyz"] for tr in transforms]
        view.bodies, view.body_parents, view.body_points = bodies, parents, points
    return view


def _vec(value: Any) -> list[float]:
    if isinstance(value, Mapping):
        return [float(value.get(a, np.nan)) for a in "xyz"]
    if value is None:
        return [np.nan] * 3
    return [np.nan if v is None else float(v) for v in list(value)[:3]]


def _location_key(loc: str) -> tuple[int, str]:
    digits = "".join(ch for ch in loc if ch.isdigit())
    return (int(digits) if digits else 99, loc)


def runs(mask: np.ndarray) -> list[list[int]]:
    """[first, stop) frame ranges where `mask` is true."""
    padded = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [[int(a), int(b)] for a, b in zip(edges[::2], edges[1::2], strict=True)]


# -- slicing and decimation -----------------------------------------------------------------------------------
def decimate(times_s: np.ndarray, values: np.ndarray, max_points: int, kind: str) -> tuple[np.ndarray, np.ndarray, int]:
    """At most `max_points` rows. Lines keep each bucket's smallest and largest value (in time order, so peaks
    and flagged spikes survive); rasters and states keep each bucket's largest. Returns (t, values, bucket)."""
    n = len(times_s)
    if n <= max_points:
        return times_s, values, 1
    per_bucket = 2 if kind == "line" else 1
    buckets = max(1, max_points // per_bucket)
    size = math.ceil(n / buckets)
    pad = (-n) % size
    v = np.concatenate([values, np.full((pad, values.shape[1]), np.nan)]) if pad else values
    v = v.reshape(-1, size, values.shape[1])
    t = np.concatenate([times_s, np.full(pad, np.nan)]) if pad else times_s
    t = t.reshape(-1, size)
    with np.errstate(all="ignore"), _quiet_nan():
        hi = np.nanmax(v, axis=1)
        if per_bucket == 1:
            return t[:, 0], hi, size
        lo = np.nanmin(v, axis=1)
    t_first, t_last = t[:, 0], np.nanmax(t, axis=1)
    tt = np.stack([t_first, t_last], axis=1).reshape(-1)
    vv = np.stack([lo, hi], axis=1).reshape(-1, values.shape[1])
    return tt, vv, size


class _quiet_nan:
    """All-NaN buckets give NaN without numpy's RuntimeWarning."""

    def __enter__(self) -> None:
        import warnings

        self._ctx = warnings.catch_warnings()
        self._ctx.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc: object) -> None:
        self._ctx.__exit__(*exc)


def jsonable(values: np.ndarray, digits: int = 4) -> list:
    """Rounded lists with None for NaN (JSON has no NaN)."""
    arr = np.round(np.asarray(values, dtype=np.float64), digits)
    out = arr.tolist()
    if not np.isfinite(arr).all():
        out = _nulls(out, np.isfinite(arr))
    return out


def _nulls(out: list, finite: np.ndarray) -> list:
    if finite.ndim == 1:
        return [v if ok else None for v, ok in zip(out, finite.tolist(), strict=True)]
    return [_nulls(row, ok) for row, ok in zip(out, finite, strict=True)]


# -- frames -----------------------------------------------------------------------------------------------------
def skeleton(view: JobView, start: int, stop: int, step: int = 1, bodies: bool = True) -> dict[str, Any]:
    frames = list(range(start, stop, step))
    out: dict[str, Any] = {
        "frames": frames,
        "t": jsonable(view.times_s[frames], 4),
        "names": view.names,
        "bones": [[view.names.index(a), view.names.index(b)] for a, b in BONES if a in view.names and b in view.names],
        "unit": "m",
        "input": jsonable(view.input_points[frames], 4),
        "embodiment": jsonable(view.embodiment_points[frames], 4),
    }
    if bodies:
        load_bodies(view)
    if bodies and view.body_points is not None:
        out["bodies"] = view.bodies
        out["body_parents"] = view.body_parents
        out["body_points"] = jsonable(view.body_points[frames], 4)
    return out


def eye_image(view: JobView, frame: int, side: str) -> tuple[bytes, str, int]:
    """(image bytes, media type, frame of the image shown) for one eye, or the red-cyan anaglyph, at `frame`:
    the latest image at or before that frame's time (cameras may render every n-th frame)."""
    if side == "anaglyph":
        if ANAGLYPH in view.topics:
            message, shown = _image_message(view, ANAGLYPH, frame)
            rgb = decode_rgb(message)
        else:
            (left, shown), (right, _) = (_image_message(view, EYES[s], frame) for s in ("left", "right"))
            lrgb, rrgb = decode_rgb(left), decode_rgb(right)
            if lrgb.shape != rrgb.shape:
                raise StreamsUnreadable("the left and right eye images differ in size: no anaglyph")
            rgb = np.stack([lrgb.mean(axis=2), rrgb.mean(axis=2), rrgb.mean(axis=2)], axis=2).astype(np.uint8)
        return png(rgb), "image/png", shown
    message, shown = _image_message(view, EYES[side], frame)
    fmt = str(message.get("format") or "").lower()
    if fmt in ("png", "jpeg", "jpg") and isinstance(message.get("data"), bytes | bytearray):
        return bytes(message["data"]), "image/png" if fmt == "png" else "image/jpeg", shown
    return png(decode_rgb(message)), "image/png", shown


def _image_message(view: JobView, topic: str, frame: int) -> tuple[dict[str, Any], int]:
    from mcap.reader import make_reader

    from egosim.dashboard.mcap_messages import _protobuf_decoder, proto_dict

    t_ns = view.frame_time_ns(frame)
    assert view.path is not None
    with open(view.path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages(topics=[topic], ending_at=t_ns, reverse=True):
            if channel.message_encoding == "json":
                data = json.loads(message.data)
            else:
                data = proto_dict(_protobuf_decoder(channel, schema)(message.data))
            times_ns = np.round(view.times_s * 1e9).astype(np.int64)
            return data, _frame_index(times_ns, int(message.log_time))
    raise LookupError(f"no {topic} image at or before frame {frame}")


def decode_rgb(message: Mapping[str, Any]) -> np.ndarray:
    """A foxglove RawImage (rgb8/bgr8/mono8, JSON base64 or protobuf bytes) or CompressedImage → (H, W, 3) uint8."""
    import base64

    data = message.get("data")
    raw = base64.b64decode(data) if isinstance(data, str) else bytes(data or b"")
    fmt = str(message.get("format") or "").lower()
    if fmt:
        from PIL import Image

        return np.asarray(Image.open(io.BytesIO(raw)).convert("RGB"))
    h, w = int(message.get("height") or 0), int(message.get("width") or 0)
    encoding = str(message.get("encoding") or "rgb8")
    step = int(message.get("step") or 0)
    channels_of = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}.get(encoding)
    if channels_of is None or h * w == 0:
        raise StreamsUnreadable(f"an image in {encoding!r} ({w}×{h}): the dashboard shows rgb8, bgr8, rgba8, mono8")
    step = step or w * channels_of
    img = np.frombuffer(raw, dtype=np.uint8)[: h * step].reshape(h, step)[:, : w * channels_of]
    img = img.reshape(h, w, channels_of)
    if encoding.startswith("bgr"):
        img = img[..., [2, 1, 0]]
    elif encoding == "mono8":
        img = np.repeat(img, 3, axis=2)
    return np.ascontiguousarray(img[..., :3])


def png(rgb: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8), "RGB").save(buf, format="PNG")
    return buf.getvalue()


# -- cache ------------------------------------------------------------------------------------------------------
#: bump when what `save_view` writes changes: older files are then rebuilt
VIEW_FORMAT = 1
#: persisted views kept on disk (the oldest go first)
KEEP_ON_DISK = 64


def save_view(view: JobView, path: Path) -> None:
    """The view's arrays and facts in one compressed .npz (written to a temporary name, then renamed)."""
    facts = {"format": VIEW_FORMAT, "names": view.names, "episodes": view.episodes, "topics": view.topics,
             "image_topics": view.image_topics, "thresholds": view.thresholds,
             "series": [s.meta() for s in view.series.values()]}
    arrays = {"times_s": view.times_s, "input_points": view.input_points, "embodiment_points": view.embodiment_points,
              "flagged": view.flagged, **{f"series.{k}": s.values for k, s in view.series.items()}}
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.part")  # API processes share the folder
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, facts=np.array(json.dumps(facts)), **arrays)
    os.replace(tmp, path)


def load_view(path: Path, mcap: Path) -> JobView | None:
    """A view `save_view` wrote, or None when it is missing, unreadable or of another format."""
    try:
        with np.load(path, allow_pickle=False) as data:
            facts = json.loads(str(data["facts"]))
            if facts.get("format") != VIEW_FORMAT:
                return None
            series = {m["name"]: Series(m["name"], m["label"], m["unit"], m["columns"], data[f"series.{m['name']}"],
                                        m["kind"]) for m in facts["series"]}
            return JobView(times_s=data["times_s"], names=facts["names"], input_points=data["input_points"],
                           embodiment_points=data["embodiment_points"], series=series, flagged=data["flagged"],
                           episodes=facts["episodes"], topics=facts["topics"], image_topics=facts["image_topics"],
                           thresholds=facts["thresholds"], path=mcap)
    except (OSError, ValueError, KeyError, TypeError):
        return None


class ViewCache:
    """The last few jobs' views in memory, built once per (job, file version) even when requests race; with a
    folder, also kept on disk, so a restarted server (or another API process) does not build them again."""

    def __init__(self, size: int = 4) -> None:
        self.size = size
        self._views: OrderedDict[tuple[str, str], JobView] = OrderedDict()
        self._locks: dict[tuple[str, str], threading.Lock] = {}
        self._lock = threading.Lock()

    def get(self, key: tuple[str, str], path: Path, report: Mapping[str, Any] | None,
            folder: Path | None = None) -> JobView:
        with self._lock:
            if key in self._views:
                self._views.move_to_end(key)
                return self._views[key]
            lock = self._locks.setdefault(key, threading.Lock())
        with lock:
            with self._lock:
                if key in self._views:
                    return self._views[key]
            stored = folder / f"{key[0]}-{key[1][:16]}.view.npz" if folder is not None else None
            view = load_view(stored, path) if stored is not None and stored.is_file() else None
            if view is None:
                # the first paint's series now, every other one in the background (GET …/series waits for it)
                view = build_view(path, report, only=CORE)
                view.complete = threading.Event()
                threading.Thread(target=_complete, args=(view, path, report, stored), daemon=True,
                                 name=f"egosim-view-{key[0][:8]}").start()
            with self._lock:
                self._views[key] = view
                while len(self._views) > self.size:
                    old, _ = self._views.popitem(last=False)
                    self._locks.pop(old, None)
            return view


def _complete(view: JobView, path: Path, report: Mapping[str, Any] | None, stored: Path | None) -> None:
    try:
        full = build_view(path, report)
        with view.lock:
            view.series, view.episodes, view.flagged = full.series, full.episodes, full.flagged
        if stored is not None:
            try:
                stored.parent.mkdir(parents=True, exist_ok=True)
                save_view(full, stored)
                _trim(stored.parent)
            except OSError:
                pass  # a read-only or full disk: the view still works from memory
    except Exception as exc:  # reported to every waiting request, not as a thread traceback
        view.error = f"{type(exc).__name__}: {exc}"
    finally:
        view.complete.set()


def _trim(folder: Path) -> None:
    files = sorted(folder.glob("*.view.npz"), key=lambda p: p.stat().st_mtime)
    for old in files[:-KEEP_ON_DISK]:
        old.unlink(missing_ok=True)


CACHE = ViewCache()
