"""The canonical keypoint session (CONTRACT §2) and its on-disk format.

A 3D `Session` holds BODY_25 keypoints in metres, z up, seconds. Missing keypoints are NaN with confidence 0.
A `Session2D` holds pixel keypoints per camera and feeds triangulation.

On disk (`.npz`, "egosim session v1"): arrays `positions` (T,K,3) float64, `confidence` (T,K) float32,
`timestamps` (T,) float64 seconds, `names` (K,) str, and `meta` (a JSON string with `fps`, `source_format`,
`subject`, `provenance`, `notes`). See docs/formats.md.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from egosim.errors import InputError
from egosim.keypoints import BODY_25

FORMAT_TAG = "egosim-session-v1"
#: Sessions longer than this are refused: a guard against huge or corrupt frame counts (~5.5 h at 100 Hz).
MAX_FRAMES = 2_000_000
#: Coordinates farther than this from the origin (metres, after unit conversion) are refused as corrupt.
MAX_COORDINATE_M = 1e4
#: Sessions whose timestamps span more than this (seconds, ~115 days) are refused (stream times are uint64 ns).
MAX_DURATION_S = 1e7
#: Array files (`.npz` members) whose declared decompressed size exceeds this are refused before decompressing;
#: EGOSIM_MAX_ARRAY_BYTES overrides it (the default holds ~380 000 frames of a canonical session).
MAX_ARRAY_BYTES = 256 * 1024 * 1024
#: The JSON `meta` of a canonical file (provenance, notes) is refused beyond this size.
MAX_META_BYTES = 1024 * 1024
T_ = TypeVar("T_")


@dataclass
class Subject:
    """Who was recorded. Age drives the anthropometric defaults of body calibration."""

    age_months: float | None = None
    height_m: float | None = None
    id: str | None = None


@dataclass
class Session:
    """A 3D keypoint session in canonical form."""

    positions: np.ndarray  # (T, K, 3) metres, z up, NaN = missing
    confidence: np.ndarray  # (T, K) in [0, 1]; 0 where missing
    fps: float
    names: tuple[str, ...] = BODY_25
    timestamps: np.ndarray | None = None  # (T,) seconds; default i / fps
    source_format: str = "unknown"
    subject: Subject = field(default_factory=Subject)
    provenance: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=np.float64)
        self.confidence = np.asarray(self.confidence, dtype=np.float32)
        self.names = tuple(self.names)
        validate_shapes(self.positions, self.confidence, len(self.names), dims=3)
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise InputError(f"frame rate must be a positive number, got {self.fps!r}; pass --fps N")
        # Missing positions never carry confidence, and zero-confidence points are treated as missing.
        missing = ~np.isfinite(self.positions).all(axis=-1)
        self.confidence = np.where(missing, 0.0, np.nan_to_num(self.confidence, nan=0.0)).astype(np.float32)
        self.positions[missing] = np.nan
        if self.timestamps is None:
            self.timestamps = np.arange(self.n_frames, dtype=np.float64) / self.fps
        else:
            self.timestamps = np.asarray(self.timestamps, dtype=np.float64)
            if self.timestamps.shape != (self.n_frames,):
                raise InputError(f"timestamps have shape {self.timestamps.shape}, expected ({self.n_frames},)")

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_keypoints(self) -> int:
        return int(self.positions.shape[1])

    def index(self, name: str) -> int:
        return self.names.index(name)

    def valid(self, min_confidence: float = 0.0) -> np.ndarray:
        """(T, K) mask of keypoints present with confidence above `min_confidence`."""
        return np.isfinite(self.positions).all(axis=-1) & (self.confidence > min_confidence)

    def slice(self, start: int | None, stop: int | None) -> Session:
        sl = slice(start, stop)
        return Session(
            positions=self.positions[sl].copy(),
            confidence=self.confidence[sl].copy(),
            fps=self.fps,
            names=self.names,
            timestamps=self.timestamps[sl].copy(),
            source_format=self.source_format,
            subject=self.subject,
            provenance=dict(self.provenance),
            notes=list(self.notes),
        )

    def summary(self) -> dict[str, Any]:
        """The one-line JSON summary `egosim import` prints (CONTRACT §1)."""
        present = [n for n, ok in zip(self.names, self.valid().any(axis=0), strict=True) if ok]
        return {
            "frames": self.n_frames,
            "keypoints": len(present),
            "fps": round(float(self.fps), 6),
            "format": self.source_format,
        }


@dataclass
class Session2D:
    """Pixel keypoints per camera: the input of triangulation."""

    pixels: np.ndarray  # (C, T, K, 2) pixels, NaN = missing
    confidence: np.ndarray  # (C, T, K)
    fps: float
    camera_names: tuple[str, ...]
    names: tuple[str, ...] = BODY_25
    source_format: str = "unknown"
    calibration: Any | None = None  # egosim.triangulation camera set when known
    subject: Subject = field(default_factory=Subject)
    provenance: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    #: (C, T) seconds per camera, e.g. a video's presentation times (egosim.video); None: frame i at i / fps
    timestamps: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.pixels = np.asarray(self.pixels, dtype=np.float64)
        self.confidence = np.asarray(self.confidence, dtype=np.float32)
        if self.timestamps is not None:
            self.timestamps = np.asarray(self.timestamps, dtype=np.float64)
            if self.timestamps.shape != self.pixels.shape[:2]:
                raise InputError(f"timestamps have shape {self.timestamps.shape}, expected (cameras, frames) "
                                 f"{self.pixels.shape[:2]}")  # fmt: skip
        if self.pixels.ndim != 4 or self.pixels.shape[-1] != 2:
            raise InputError(f"2D keypoints must have shape (cameras, frames, keypoints, 2), got {self.pixels.shape}")
        if self.confidence.shape != self.pixels.shape[:3]:
            raise InputError(f"confidence shape {self.confidence.shape} does not match keypoints {self.pixels.shape[:3]}")
        if len(self.camera_names) != self.pixels.shape[0]:
            raise InputError(f"{len(self.camera_names)} camera names for {self.pixels.shape[0]} cameras")
        missing = ~np.isfinite(self.pixels).all(axis=-1)
        self.confidence = np.where(missing, 0.0, np.nan_to_num(self.confidence, nan=0.0)).astype(np.float32)
        self.pixels[missing] = np.nan

    @property
    def n_cameras(self) -> int:
        return int(self.pixels.shape[0])

    @property
    def n_frames(self) -> int:
        return int(self.pixels.shape[1])

    def summary(self) -> dict[str, Any]:
        return {
            "frames": self.n_frames,
            "keypoints": int(np.isfinite(self.pixels).all(axis=-1).any(axis=(0, 1)).sum()),
            "fps": round(float(self.fps), 6),
            "format": self.source_format,
            "cameras": self.n_cameras,
            "dimensions": 2,
        }


def validate_shapes(positions: np.ndarray, confidence: np.ndarray, n_names: int, *, dims: int) -> None:
    """Refuse arrays whose shapes cannot be a session, with a message that says what was expected."""
    if positions.ndim != 3 or positions.shape[-1] != dims:
        raise InputError(f"keypoints must have shape (frames, keypoints, {dims}), got {positions.shape}")
    if positions.shape[1] != n_names:
        raise InputError(f"{positions.shape[1]} keypoints in the data but {n_names} keypoint names")
    if confidence.shape != positions.shape[:2]:
        raise InputError(f"confidence shape {confidence.shape} does not match keypoints {positions.shape[:2]}")
    if positions.shape[0] == 0:
        raise InputError("the session has no frames")
    if positions.shape[0] > MAX_FRAMES:
        raise InputError(f"{positions.shape[0]} frames is more than the {MAX_FRAMES} egosim accepts; split the session")
    if not np.isfinite(positions).any():
        raise InputError("every keypoint is missing (all NaN): the file holds no usable positions")


def max_array_bytes() -> int:
    """The decompressed-size limit of array files: EGOSIM_MAX_ARRAY_BYTES, else `MAX_ARRAY_BYTES`."""
    try:
        return max(1, int(os.environ.get("EGOSIM_MAX_ARRAY_BYTES", MAX_ARRAY_BYTES)))
    except ValueError:
        return MAX_ARRAY_BYTES


def _widened(shape: tuple[int, ...], dtype: np.dtype) -> float:
    """Bytes of an array once an importer has made float64 of it (numbers narrower than 8 bytes are widened)."""
    per = max(dtype.itemsize, 8) if dtype.kind in "biuf" else dtype.itemsize
    return float(np.prod(shape, dtype=np.float64)) * per


def check_npy_header(
    fh: Any, available: int, what: str, *, widen: bool = False
) -> tuple[tuple[int, ...], np.dtype]:
    """Read an `.npy` header without reading the data: refuse arrays that promise more frames than egosim accepts,
    more bytes than the file (or zip member) holds, or more than `max_array_bytes()` — with `widen`, counted as
    the float64 arrays the generic importers make of them (a small uint8 array is 8 × larger in memory)."""
    try:
        version = np.lib.format.read_magic(fh)
        reader = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, _, dtype = reader(fh)
    except (ValueError, OSError, EOFError, SyntaxError, TypeError) as exc:
        raise InputError(f"{what}: damaged NumPy header ({str(exc)[:80]})") from exc
    if shape and shape[0] > MAX_FRAMES:
        raise InputError(f"{what}: {shape[0]} frames is more than the {MAX_FRAMES} egosim accepts; split the session")
    size = float(np.prod(shape, dtype=np.float64)) * dtype.itemsize
    if size > available:
        raise InputError(f"{what}: the array header promises {tuple(shape)} but the file is shorter; it is truncated")
    held = _widened(shape, dtype) if widen else size
    if held > max_array_bytes():
        raise InputError(
            f"{what}: the array {tuple(shape)} would take {held / 2**20:.0f} MiB{' as float64' if widen else ''}, "
            f"more than the {max_array_bytes() / 2**20:.0f} MiB egosim accepts; split the session"
        )
    return tuple(shape), dtype


def check_npz_members(path: str | os.PathLike[str], what: str, *, widen: bool = False) -> None:
    """Before anything is decompressed: every member's declared size (zip header) and `.npy` header must fit
    `max_array_bytes()` in total (with `widen`, the `.npy` members counted as float64, see `check_npy_header`).
    A no-op for files that are not zip archives."""
    try:
        if not zipfile.is_zipfile(path):
            return
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            declared = sum(info.file_size for info in infos)
            if len(infos) > 1000 or declared > max_array_bytes():
                raise InputError(
                    f"{what}: the archive expands to {declared / 2**20:.0f} MiB in {len(infos)} members, more than "
                    f"the {max_array_bytes() / 2**20:.0f} MiB egosim accepts; split the session"
                )
            held = 0.0
            for info in infos:
                if info.filename.endswith(".npy"):
                    with zf.open(info) as member:  # reads (and inflates) only the header's first bytes
                        shape, dtype = check_npy_header(member, info.file_size, f"{what}:{info.filename}", widen=widen)
                    held += _widened(shape, dtype) if widen else 0.0
            if held > max_array_bytes():
                raise InputError(
                    f"{what}: the arrays would take {held / 2**20:.0f} MiB as float64, more than the "
                    f"{max_array_bytes() / 2**20:.0f} MiB egosim accepts; split the session"
                )
    except (OSError, zipfile.BadZipFile, EOFError, NotImplementedError, RuntimeError) as exc:
        raise InputError(f"{what}: not a readable .npz archive ({type(exc).__name__}: {str(exc)[:100]})") from exc


def refuse_infinite(values: np.ndarray, what: str = "positions", offset: int = 0) -> None:
    """Missing values are NaN; ±inf is corrupt data, refused before a session turns it into "missing".
    `offset`: the frame index of `values[0]` when `values` is one chunk of a longer array (the message names the
    index in the whole array)."""
    values = np.asarray(values)
    if values.dtype.kind == "f" and np.isinf(values).any():
        first = np.argwhere(np.isinf(values))[0]
        first[0] += offset
        where = ", ".join(str(int(i)) for i in first)
        raise InputError(
            f"{what} hold ±inf (first at index [{where}]); write missing keypoints as NaN (or leave them empty)"
        )


class CoordinateCheck:
    """|coordinate| ≤ the limit (`MAX_COORDINATE_M` in 3D, 1e7 px in 2D), fed the whole array or chunk by chunk
    along the frame axis (`feed(values, offset)`), with reductions only: no temporary as large as the session
    (uploads of 100s of MB, #19). `finish()` raises the error naming the first frame beyond it."""

    def __init__(self, three_d: bool = True) -> None:
        self.three_d = three_d
        self.limit = MAX_COORDINATE_M if three_d else 1e7
        self.extreme = 0.0
        self.first_frame: int | None = None

    def feed(self, values: np.ndarray, offset: int = 0) -> None:
        if not values.size:
            return
        extreme = max(abs(float(np.nanmax(values, initial=0.0))), abs(float(np.nanmin(values, initial=0.0))))
        self.extreme = max(self.extreme, extreme)
        if extreme > self.limit and self.first_frame is None:
            with np.errstate(invalid="ignore"):
                big = np.abs(values) > self.limit
            self.first_frame = offset + int(np.argwhere(big)[0][0 if self.three_d else 1])

    def finish(self) -> None:
        if self.first_frame is None:
            return
        what = "positions" if self.three_d else "pixel coordinates"
        limit = f"{MAX_COORDINATE_M:g} m" if self.three_d else "1e7 pixels"
        raise InputError(
            f"{what} reach {self.extreme:.3g} (first at frame {self.first_frame}), beyond {limit}: the file "
            "is corrupt or its units are wrong; pass units=mm|cm|m or fix the file"
        )


class TimestampCheck:
    """Timestamps finite, strictly increasing, spanning ≤ `MAX_DURATION_S`: fed the whole array or chunk by chunk
    (`feed`), `finish()` raises the first problem (non-finite before out of order, as for one whole array)."""

    def __init__(self) -> None:
        self.count = 0
        self.first: float | None = None
        self.last: float | None = None
        self.not_finite: tuple[int, float] | None = None
        self.out_of_order: tuple[int, float, float] | None = None

    def feed(self, ts: np.ndarray) -> None:
        ts = np.asarray(ts, dtype=np.float64)
        if not ts.size:
            return
        if self.not_finite is None:
            bad = ~np.isfinite(ts)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                self.not_finite = (self.count + i, float(ts[i]))
        if self.out_of_order is None:
            seq = ts if self.last is None else np.concatenate(([self.last], ts))
            start = self.count if self.last is None else self.count - 1
            with np.errstate(invalid="ignore"):
                wrong = np.diff(seq) <= 0
            if wrong.any():
                i = int(np.flatnonzero(wrong)[0])
                self.out_of_order = (start + i, float(seq[i]), float(seq[i + 1]))
        if self.first is None:
            self.first = float(ts[0])
        self.last = float(ts[-1])
        self.count += ts.size

    def finish(self) -> None:
        if self.not_finite is not None:
            frame, value = self.not_finite
            raise InputError(
                f"timestamps must be finite, frame {frame} is {value}; fix the time column or drop it (times then "
                "follow the frame rate)"
            )
        if self.out_of_order is not None:
            i, before, after = self.out_of_order
            raise InputError(
                f"timestamps must increase strictly, but frame {i + 1} ({after:g} s) does not come after "
                f"frame {i} ({before:g} s); sort the frames or drop the time column"
            )
        if self.count and self.last - self.first > MAX_DURATION_S:
            raise InputError(
                f"timestamps span {self.last - self.first:.3g} s, more than {MAX_DURATION_S:g} s; are they in seconds?"
            )


def check_fps(fps: float) -> None:
    if not (np.isfinite(fps) and 0 < fps <= 1e6):
        raise InputError(f"frame rate must be a positive number up to 1e6, got {fps!r}; pass --fps N")


def validate_metadata(subject: Subject, provenance: Any, notes: Any) -> None:
    """The non-array part of `validate_session`: subject ranges, provenance and notes as plain, bounded JSON."""
    age, height = subject.age_months, subject.height_m
    for name, value, hi in (("subject age_months", age, 600.0), ("subject height_m", height, 3.0)):
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int | float) or not (0 <= value <= hi):
            raise InputError(f"{name} must be a number in [0, {hi:g}] or absent, got {str(value)[:40]!r}")
    try:
        meta = json.dumps({"provenance": provenance, "notes": notes}, allow_nan=False, default=str)
    except (TypeError, ValueError) as exc:
        raise InputError(f"the session's provenance or notes are not plain JSON ({str(exc)[:80]}); re-create it") from exc
    if len(meta) > MAX_META_BYTES:
        raise InputError(f"the session's provenance and notes take {len(meta)} bytes, more than {MAX_META_BYTES}")
    if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
        raise InputError("the session's notes must be a list of strings; re-create the file with egosim import")
    if not isinstance(provenance, dict):
        raise InputError("the session's provenance must be a JSON object; re-create the file with egosim import")


#: a session whose every keypoint is missing once confidence 0 counts as missing: no job could run on it
NO_USABLE_KEYPOINT = (
    "no keypoint has a position and a confidence above 0 (confidence 0 or NaN = missing): the file holds no usable "
    "keypoints; check its confidence values (they must be above 0 where a keypoint was seen)"
)


def validate_session(session: Session | Session2D) -> None:
    """The checks every imported session passes at the door (CLI and API alike), each an InputError that names
    the field and the fix. NaN positions are missing keypoints (CONTRACT §2); everything else must be finite.
    (`egosim.io.stream` runs the same checks chunk by chunk on canonical uploads.)"""
    three_d = isinstance(session, Session)
    values = session.positions if three_d else session.pixels
    refuse_infinite(values, "positions" if three_d else "pixel coordinates")
    coordinates = CoordinateCheck(three_d)
    coordinates.feed(values)
    coordinates.finish()
    conf = session.confidence
    if not np.isfinite(conf).all() or (conf < 0).any() or (conf > 1 + 1e-6).any():
        bad = conf[~(np.isfinite(conf) & (conf >= 0) & (conf <= 1 + 1e-6))]
        raise InputError(f"confidence must be in [0, 1] (NaN or 0 = missing), got {float(bad.flat[0])!r}; rescale it")
    if not (np.isfinite(values).all(axis=-1) & (conf > 0)).any():
        raise InputError(NO_USABLE_KEYPOINT)
    check_fps(session.fps)
    if three_d:
        times = TimestampCheck()
        times.feed(session.timestamps)
        times.finish()
    validate_metadata(session.subject, session.provenance, session.notes)


def file_sha256(path: str | os.PathLike[str]) -> str:
    """Content hash of a file or (sorted) folder, for provenance and idempotent uploads."""
    digest = hashlib.sha256()
    p = Path(path)
    files = sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
    for q in files:
        if p.is_dir():
            digest.update(str(q.relative_to(p)).encode())
        with open(q, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                digest.update(chunk)
    return digest.hexdigest()


def session_meta(session: Session | Session2D, tag: str) -> dict[str, Any]:
    """The JSON `meta` record both canonical file forms carry."""
    return {
        "format": tag,
        "fps": session.fps,
        "source_format": session.source_format,
        "subject": session.subject.__dict__,
        "provenance": session.provenance,
        "notes": session.notes,
    }


def write_npz(path: str | os.PathLike[str], meta: dict[str, Any], **arrays: np.ndarray) -> None:
    """Write arrays + a JSON meta record to `.npz` under a temporary name, then rename into place."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)
    os.replace(tmp, path)


def read_npz(path: str | os.PathLike[str], tag: str, build: Callable[[Any, dict[str, Any]], T_]) -> T_:
    """Open a canonical `.npz`, check its format tag and `build(arrays, meta)`; any failure is an InputError."""
    check_npz_members(path, Path(path).name)
    try:
        with np.load(path, allow_pickle=False) as data:
            if "meta" not in data.files:
                raise InputError(f"{Path(path).name}: not an {tag} file (no meta record)")
            raw = str(data["meta"])
            if len(raw) > MAX_META_BYTES:
                raise InputError(f"{Path(path).name}: the meta record takes {len(raw)} bytes, more than {MAX_META_BYTES}")
            meta = json.loads(raw)
            if not isinstance(meta, dict):
                raise InputError(f"{Path(path).name}: the meta record is not a JSON object; re-create it with egosim import")
            if meta.get("format") != tag:
                raise InputError(f"{Path(path).name}: not an {tag} file (format tag {str(meta.get('format'))[:40]!r})")
            return build(data, meta)
    except InputError:
        raise
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise InputError(
            f"{Path(path).name}: cannot read the egosim session file ({type(exc).__name__}: {str(exc)[:100]}); "
            "re-create it with egosim import"
        ) from exc


def save_session(session: Session, path: str | os.PathLike[str]) -> None:
    """Write the canonical `.npz` session file."""
    write_npz(
        path,
        session_meta(session, FORMAT_TAG),
        positions=session.positions,
        confidence=session.confidence,
        timestamps=session.timestamps,
        names=np.array(session.names),
    )


def is_canonical_file(path: str | os.PathLike[str]) -> bool:
    try:
        with zipfile.ZipFile(path) as zf:
            return "meta.npy" in zf.namelist() and "positions.npy" in zf.namelist()
    except (zipfile.BadZipFile, OSError):
        return False


def load_session(path: str | os.PathLike[str]) -> Session:
    """Read a canonical session file written by `save_session`."""

    def build(data: Any, meta: dict[str, Any]) -> Session:
        refuse_infinite(data["positions"])
        refuse_infinite(data["confidence"], "confidence values")
        return Session(
            positions=data["positions"],
            confidence=data["confidence"],
            timestamps=data["timestamps"],
            fps=float(meta["fps"]),
            names=tuple(str(n) for n in data["names"]),
            source_format=meta.get("source_format", "egosim"),
            subject=Subject(**meta.get("subject", {})),
            provenance=meta.get("provenance", {}),
            notes=meta.get("notes", []),
        )

    return read_npz(path, FORMAT_TAG, build)
