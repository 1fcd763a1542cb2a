"""One reader of our result folders (``egosim retarget --out DIR``: ``DIR/streams.mcap`` + ``DIR/report.json``):
per embodiment, the per-frame features it finds in whatever topics the job wrote (CONTRACT §7). Nothing here
knows an embodiment by name, so a third-party plugin's streams work the same way.

- **touch** — ``/annotations/contact_state`` (the per-frame contact state the pipeline labelled through the
  embodiment's body map, read with `egosim.annotation.contacts.state_from_message`): per hand and canonical
  location, 1 when the hand is within `touch_distance_m` of it in that frame. Window features are the dwell
  fraction and the number of entries (`egosim.analysis.features`).
- **proprioception** — every ``/proprioception/…`` message with ``position`` (joint angles, the
  ``egosim.JointStates`` schema) and every one with ``length_m`` (muscle–tendon lengths, EMFANT's
  ``/proprioception/muscles``). Torques, actuation and limit margins are derived quantities and are left out.
- **vision** — ``/vision/left`` and ``/vision/right`` (``foxglove.CompressedImage``, PNG or JPEG, as the built-ins
  write them; ``foxglove.RawImage`` rgb8, bgr8, rgba8, bgra8, mono8, mono16 from older files; protobuf or JSON) →
  grey (Rec. 601 luma, 0…1) averaged into a `vision_grid` × `vision_grid` grid per eye.
- **vestibular** — every numeric field of ``/vestibular/…`` messages (the head IMU's acceleration and gyro).
"""

from __future__ import annotations

import base64
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from egosim.annotation.contacts import state_from_message
from egosim.annotation.topics import CONTACT_STATE_TOPIC
from egosim.bodymap import FRONT_LOCATIONS, HANDS, LOCATIONS, REGIONS, region_of, split_location
from egosim.errors import InputError

VISION_TOPICS = {"/vision/left": "left", "/vision/right": "right"}
_LUMA = np.array([0.299, 0.587, 0.114])


@dataclass
class Series:
    """One per-frame feature stream: `values[t]` belongs to log time `times_ns[t]` (NaN = missing)."""

    name: str  # e.g. "touch", "proprioception/joints:position", "vision/left"
    modality: str  # touch | proprioception | vision | vestibular
    kind: str  # "mean": the window's mean; "touch": dwell fraction + entry count per column
    times_ns: np.ndarray  # (T,) int64, sorted
    values: np.ndarray  # (T, d) float64
    columns: list[str]


@dataclass
class ResultStreams:
    """What one result folder holds for the analysis."""

    path: Path
    embodiment: str
    report: dict[str, Any]
    series: list[Series]
    frame_s: float
    start_ns: int
    end_ns: int  # one frame past the last message
    fingerprint: np.ndarray | None = None  # the first input keypoints (same session ⇒ same numbers)
    notes: list[str] = field(default_factory=list)

    @property
    def modalities(self) -> list[str]:
        return sorted({s.modality for s in self.series})


def touch_columns(touch_locations: str) -> tuple[list[str], dict[str, str]]:
    """(column keys, location → key) for a touch grouping: ``numbers`` (TinyTouch's 14 numbers per side, the back
    of the head filed under its number: 28), ``all`` (the 32 canonical locations) or ``regions`` (6)."""
    if touch_locations == "all":
        keys = list(LOCATIONS)
        return keys, {loc: loc for loc in LOCATIONS}
    if touch_locations == "regions":
        return list(REGIONS), {loc: region_of(loc) for loc in LOCATIONS}
    mapping = {}
    for loc in LOCATIONS:
        number, side = split_location(loc)
        mapping[loc] = number.rstrip("B") + side
    return list(FRONT_LOCATIONS), mapping


def read_result(
    result_dir: str | Path,
    *,
    modalities: Iterable[str] | None = None,
    touch_locations: str = "numbers",
    touch_distance_m: float = 0.003,
    vision_grid: int = 8,
) -> ResultStreams:
    """Read one result folder. `modalities` limits what is decoded (None: everything found)."""
    from mcap.reader import make_reader

    from egosim.streams import iter_messages

    path = Path(result_dir)
    mcap_path, report_path = path / "streams.mcap", path / "report.json"
    if not mcap_path.is_file() or not report_path.is_file():
        raise InputError(f"{path} is not a retarget output folder (it needs streams.mcap and report.json); "
                         "pass the --out folders of `egosim retarget`")  # fmt: skip
    try:
        report = json.loads(report_path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{report_path} is not readable JSON ({exc}); rerun `egosim retarget` for it") from None
    wanted = set(modalities) if modalities is not None else None
    touch_keys, touch_of = touch_columns(touch_locations)
    collect = _Collector(touch_keys, touch_of, touch_distance_m, vision_grid)
    notes: list[str] = []
    fingerprint = None
    try:
        with mcap_path.open("rb") as handle:
            reader = make_reader(handle)
            topics = _topics(reader)
            chosen = [t for t in topics if _modality(t) and (wanted is None or _modality(t) in wanted)]
        if chosen:
            for topic, t_ns, message in iter_messages(mcap_path, chosen):
                collect.add(topic, t_ns, message)
        if "/keypoints/input" in topics:
            for _topic, _t, message in iter_messages(mcap_path, ["/keypoints/input"]):
                points = message.get("points") or []
                fingerprint = np.array([p if p is not None else [np.nan] * 3 for p in points], dtype=float)
                break
    except InputError:
        raise
    except Exception as exc:  # a truncated or foreign file
        raise InputError(f"{mcap_path} could not be read as MCAP ({type(exc).__name__}: {exc}); rerun "
                         "`egosim retarget` for this folder") from None  # fmt: skip
    series = collect.series()
    notes += collect.notes
    embodiment = str(report.get("embodiment") or path.name)
    if series:
        starts = [int(s.times_ns[0]) for s in series]
        ends = [int(s.times_ns[-1]) for s in series]
        fps = report.get("fps")
        if isinstance(fps, (int, float)) and fps > 0:
            frame_s = 1.0 / float(fps)
        else:
            longest = max(series, key=lambda s: len(s.times_ns))
            frame_s = float(np.median(np.diff(longest.times_ns))) / 1e9 if len(longest.times_ns) > 1 else 1.0
        start_ns, end_ns = min(starts), max(ends) + int(round(frame_s * 1e9))
    else:
        frame_s, start_ns, end_ns = 1.0, 0, 0
    return ResultStreams(path, embodiment, report, series, frame_s, start_ns, end_ns, fingerprint, notes)


def _topics(reader) -> list[str]:
    try:
        summary = reader.get_summary()
    except Exception:  # no summary section: fall back to a scan
        summary = None
    if summary is not None and summary.channels:
        return sorted({c.topic for c in summary.channels.values()})
    return sorted({channel.topic for _, channel, _ in reader.iter_messages()})


def _modality(topic: str) -> str | None:
    if topic == CONTACT_STATE_TOPIC:
        return "touch"
    if topic.startswith("/proprioception/"):
        return "proprioception"
    if topic in VISION_TOPICS:
        return "vision"
    if topic.startswith("/vestibular/"):
        return "vestibular"
    return None


class _Collector:
    """Per-frame rows per series, in log-time order."""

    def __init__(self, touch_keys: list[str], touch_of: Mapping[str, str], touch_distance_m: float, grid: int):
        self.touch_keys = touch_keys
        self.touch_index = {k: i for i, k in enumerate(touch_keys)}
        self.touch_of = touch_of
        self.reach = touch_distance_m + 1e-12
        self.grid = grid
        self.rows: dict[str, tuple[str, str, list[int], list[np.ndarray], list[str]]] = {}
        self.notes: list[str] = []
        self._noted: set[str] = set()

    def _append(self, name: str, modality: str, kind: str, t_ns: int, row: np.ndarray, columns: Sequence[str]) -> None:
        entry = self.rows.get(name)
        if entry is None:
            entry = self.rows[name] = (modality, kind, [], [], list(columns))
        if len(row) != len(entry[4]):
            return  # a changed layout mid-stream; aligned by name below
        entry[2].append(t_ns)
        entry[3].append(row)

    def _named(self, name: str, modality: str, t_ns: int, names: Sequence[str] | None, values: Sequence[Any]) -> None:
        row = _numbers(values)
        columns = list(names) if names is not None and len(names) == len(row) else [str(i) for i in range(len(row))]
        entry = self.rows.get(name)
        if entry is not None and columns != entry[4]:  # same joints in another order, or some missing
            where = {c: i for i, c in enumerate(columns)}
            row = np.array([row[where[c]] if c in where else np.nan for c in entry[4]])
        self._append(name, modality, "mean", t_ns, row, columns)

    def note(self, key: str, text: str) -> None:
        if key not in self._noted:
            self._noted.add(key)
            self.notes.append(text)

    def add(self, topic: str, t_ns: int, message: Mapping[str, Any]) -> None:
        modality = _modality(topic)
        if modality == "touch":
            row = np.zeros(len(HANDS) * len(self.touch_keys))
            state = state_from_message(message)
            for h, hand in enumerate(HANDS):
                for location, cell in (state.get(hand) or {}).items():
                    key = self.touch_of.get(location)
                    if key is not None and (cell.get("distance") or 0.0) <= self.reach:
                        row[h * len(self.touch_keys) + self.touch_index[key]] = 1.0
            columns = [f"{hand}:{key}" for hand in HANDS for key in self.touch_keys]
            self._append("touch", "touch", "touch", t_ns, row, columns)
        elif modality == "proprioception":
            names = message.get("name") or message.get("names")
            if isinstance(message.get("position"), list):
                self._named(f"{topic.strip('/')}:position", modality, t_ns, names, message["position"])
            if isinstance(message.get("length_m"), list):
                self._named(f"{topic.strip('/')}:length_m", modality, t_ns, names, message["length_m"])
        elif modality == "vision":
            grey = decode_image(message)
            if grey is None:
                self.note(topic, f"{topic}: image encoding {message.get('encoding') or message.get('format')!r} "
                                 "is not decoded; vision left out for it")  # fmt: skip
                return
            cells = grid_mean(grey, self.grid).ravel()
            side = VISION_TOPICS[topic]
            columns = [f"{side}:{r},{c}" for r in range(self.grid) for c in range(self.grid)]
            self._append(f"vision/{side}", modality, "mean", t_ns, cells, columns)
        elif modality == "vestibular":
            flat = _flatten(message)
            if flat:
                self._named(topic.strip("/"), modality, t_ns, [k for k, _ in flat], [v for _, v in flat])

    def series(self) -> list[Series]:
        out = []
        for name, (modality, kind, times, rows, columns) in sorted(self.rows.items()):
            if not times:
                continue
            t = np.asarray(times, dtype=np.int64)
            v = np.vstack(rows).astype(float)
            order = np.argsort(t, kind="stable")
            out.append(Series(name, modality, kind, t[order], v[order], columns))
        return out


def _numbers(values: Sequence[Any]) -> np.ndarray:
    return np.array([float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else np.nan for v in values])


def _flatten(message: Mapping[str, Any]) -> list[tuple[str, float]]:
    """Numeric fields of a vestibular message: numbers, lists of numbers, {x, y, z} objects."""
    out: list[tuple[str, float]] = []
    for key in sorted(message):
        if key in ("timestamp", "frame_id"):
            continue
        value = message[key]
        if isinstance(value, bool):
            continue
        if isinstance(value, (int, float)):
            out.append((key, float(value)))
        elif isinstance(value, list) and all(isinstance(v, (int, float, type(None))) for v in value):
            out += [(f"{key}[{i}]", np.nan if v is None else float(v)) for i, v in enumerate(value)]
        elif isinstance(value, dict):
            out += [(f"{key}.{k}", float(v)) for k, v in sorted(value.items())
                    if isinstance(v, (int, float)) and not isinstance(v, bool)]  # fmt: skip
    return out


def decode_image(message: Mapping[str, Any]) -> np.ndarray | None:
    """A ``foxglove.RawImage`` or ``foxglove.CompressedImage`` message (JSON or decoded protobuf) → grey image (H, W) in 0…1, or None
    for an encoding this reader does not know."""
    data = message.get("data")
    if isinstance(data, (bytes, bytearray)):  # protobuf-encoded (egosim.streams.iter_messages)
        raw = bytes(data)
    elif isinstance(data, str):  # JSON-encoded: base64
        raw = base64.b64decode(data)
    else:
        return None
    if "encoding" not in message and message.get("format"):  # CompressedImage (jpeg, png, …)
        try:
            import io

            from PIL import Image

            return np.asarray(Image.open(io.BytesIO(raw)).convert("L"), dtype=float) / 255.0
        except Exception:
            return None
    encoding = str(message.get("encoding", "")).lower()
    h, w = int(message.get("height", 0)), int(message.get("width", 0))
    if h <= 0 or w <= 0:
        return None
    channels = {"rgb8": 3, "bgr8": 3, "8uc3": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8uc1": 1}
    if encoding in channels:
        c = channels[encoding]
        step = int(message.get("step") or w * c)
        if len(raw) < step * h:
            return None
        pixels = np.frombuffer(raw, dtype=np.uint8)[: step * h].reshape(h, step)[:, : w * c].reshape(h, w, c)
        pixels = pixels.astype(float) / 255.0
        if c == 1:
            return pixels[:, :, 0]
        rgb = pixels[:, :, :3] if encoding.startswith(("rgb", "8uc")) else pixels[:, :, 2::-1]
        return rgb @ _LUMA
    if encoding in ("mono16", "16uc1"):
        step = int(message.get("step") or w * 2)
        if len(raw) < step * h:
            return None
        rows = np.frombuffer(raw, dtype=np.uint8)[: step * h].reshape(h, step)[:, : w * 2]
        return rows.copy().view("<u2").reshape(h, w).astype(float) / 65535.0
    return None


def grid_mean(image: np.ndarray, grid: int) -> np.ndarray:
    """Mean of each of `grid` × `grid` cells (area averaging; nearest pixels for images smaller than the grid)."""
    h, w = image.shape
    if h >= grid and w >= grid:
        rows = np.linspace(0, h, grid + 1).astype(int)
        cols = np.linspace(0, w, grid + 1).astype(int)
        sums = np.add.reduceat(np.add.reduceat(image, rows[:-1], axis=0), cols[:-1], axis=1)
        return sums / np.outer(np.diff(rows), np.diff(cols))
    r = np.minimum(((np.arange(grid) + 0.5) * h / grid).astype(int), h - 1)
    c = np.minimum(((np.arange(grid) + 0.5) * w / grid).astype(int), w - 1)
    return image[np.ix_(r, c)]
