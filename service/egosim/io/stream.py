"""Canonical session uploads imported in bounded memory (#19, #20): read, checked and re-written chunk by chunk.

`import_canonical(source, target)` does for a canonical 3D `.npz` exactly what `read_input` + `save_session` do
(the same normalisation — missing → NaN with confidence 0, Neck/MidHip derived, confidence clipped, BODY_25
order — the same notes, provenance and checks, the same error messages), but never holds more than one chunk of
the session's arrays: each member is inflated in pieces of `chunk_bytes` straight from the zip stream, checked
(finite, within range, timestamps increasing across chunk boundaries), normalised and deflated into `target`
(positions streamed into the new archive, confidence through a raw scratch file beside it, the small `meta`
written last, once every check has passed). The declared sizes are checked first (`check_npz_members`), so
nothing is inflated past what the zip directory and `.npy` headers promise.

Files of another layout (2D, odd dtypes, malformed meta, keypoints outside BODY_25) return None:
the caller then uses the whole-array importers, which give their own messages (and are bounded by
`EGOSIM_MAX_ARRAY_BYTES`).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from egosim.anthropometry import DEFAULT_AGE_MONTHS
from egosim.errors import InputError
from egosim.io.skeletons import DERIVED_MIDPOINTS
from egosim.keypoints import BODY_25, INDEX
from egosim.session import (
    FORMAT_TAG,
    MAX_META_BYTES,
    NO_USABLE_KEYPOINT,
    CoordinateCheck,
    Subject,
    TimestampCheck,
    check_fps,
    check_npz_members,
    file_sha256,
    refuse_infinite,
    session_meta,
    validate_metadata,
)

#: inflated bytes of one member read at a time (positions: ~14 000 BODY_25 frames)
CHUNK_BYTES = 8 * 1024 * 1024
_COPY_BYTES = 1 << 20
_SUBJECT_KEYS = frozenset({"age_months", "height_m", "id"})
_MEMBERS = ("positions.npy", "confidence.npy", "timestamps.npy", "names.npy", "meta.npy")


@dataclass
class Imported:
    """What the upload route records of an imported session (the arrays stay in the file)."""

    frames: int
    keypoints: int
    fps: float
    source_format: str
    age_months: float | None
    notes: list[str] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        return {"frames": self.frames, "keypoints": self.keypoints, "fps": round(float(self.fps), 6),
                "format": self.source_format}  # fmt: skip

    @classmethod
    def of(cls, session: Any) -> Imported:
        summary = session.summary()
        return cls(frames=int(summary["frames"]), keypoints=int(summary["keypoints"]), fps=float(summary["fps"]),
                   source_format=str(summary["format"]), age_months=session.subject.age_months,
                   notes=list(session.notes))  # fmt: skip


class _Member:
    """One `.npy` member of an open archive: its header, then its data read in bounded pieces. A member stored in
    Fortran order (numpy writes one for an array that is only column-contiguous, e.g. after fancy indexing) is
    first inflated to a raw scratch file (`scratch`), whose column segments are then read per chunk."""

    def __init__(self, zf: zipfile.ZipFile, name: str, scratch: Path) -> None:
        self.name = name
        self.fh = zf.open(name)
        version = np.lib.format.read_magic(self.fh)
        reader = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        self.shape, self.fortran, self.dtype = reader(self.fh)
        self.shape = tuple(int(n) for n in self.shape)
        self.fortran = bool(self.fortran) and len(self.shape) > 1
        self.scratch = scratch
        self.raw: int | None = None  # descriptor of the inflated Fortran-order data
        self.row = 0

    def _spool(self) -> int:
        with open(self.scratch, "wb") as out:
            for block in iter(lambda: self.fh.read(_COPY_BYTES), b""):
                out.write(block)
        size = int(np.prod(self.shape, dtype=np.int64)) * self.dtype.itemsize
        if self.scratch.stat().st_size < size:
            raise InputError(f"{self.name} is shorter than its header says (the file is truncated)")
        return os.open(self.scratch, os.O_RDONLY)

    def rows(self, count: int) -> np.ndarray:
        """The next `count` rows (along the first axis), as an array of the stored dtype."""
        trailing = self.shape[1:]
        if self.fortran:
            if self.raw is None:
                self.raw = self._spool()
            frames, size = self.shape[0], self.dtype.itemsize
            columns = int(np.prod(trailing, dtype=np.int64))
            block = np.empty((columns, count), dtype=self.dtype)
            for col in range(columns):  # column `col` holds all frames of one (keypoint, axis), contiguous
                data = os.pread(self.raw, count * size, (col * frames + self.row) * size)
                block[col] = np.frombuffer(data, dtype=self.dtype, count=count)
            self.row += count
            return block.T.reshape((count, *trailing), order="F")
        per_row = int(np.prod(trailing, dtype=np.int64)) * self.dtype.itemsize
        data = self.fh.read(count * per_row)
        if len(data) != count * per_row:
            raise InputError(f"{self.name} is shorter than its header says (the file is truncated)")
        self.row += count
        return np.frombuffer(data, dtype=self.dtype).reshape((count, *trailing))

    def whole(self) -> np.ndarray:
        """The rest of a small member (meta, names) as one array."""
        count = int(np.prod(self.shape, dtype=np.int64))
        data = self.fh.read(count * self.dtype.itemsize)
        if len(data) != count * self.dtype.itemsize:
            raise InputError(f"{self.name} is shorter than its header says (the file is truncated)")
        return np.frombuffer(data, dtype=self.dtype, count=count).reshape(self.shape)

    def close(self) -> None:
        self.fh.close()
        if self.raw is not None:
            os.close(self.raw)
        self.scratch.unlink(missing_ok=True)


def _header(fp: Any, dtype: np.dtype, shape: tuple[int, ...]) -> None:
    np.lib.format.write_array_header_1_0(fp, {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False,
                                              "shape": shape})  # fmt: skip


def _small(value: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, value, allow_pickle=False)
    return buffer.getvalue()


def _meta(members: dict[str, _Member]) -> tuple[dict[str, Any], Subject, float] | None:
    """The meta record when it is one this reader handles as `load_session` would; None otherwise."""
    head = members["meta.npy"]
    if head.shape != () or head.dtype.kind != "U" or head.dtype.itemsize > 4 * MAX_META_BYTES:
        return None
    raw = str(head.whole())
    if len(raw) > MAX_META_BYTES:
        return None
    try:
        meta = json.loads(raw)
    except ValueError:
        return None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_TAG:
        return None
    subject, provenance, notes = meta.get("subject", {}), meta.get("provenance", {}), meta.get("notes", [])
    if not isinstance(subject, dict) or not set(subject) <= _SUBJECT_KEYS or not isinstance(provenance, dict):
        return None
    if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
        return None
    if not isinstance(meta.get("source_format", "egosim"), str):
        return None
    try:
        fps = float(meta["fps"])
    except (KeyError, TypeError, ValueError, OverflowError):
        return None
    if not np.isfinite(fps) or fps <= 0:  # Session refuses it with its own message
        return None
    return meta, Subject(**subject), fps


def _layout(members: dict[str, _Member]) -> tuple[int, int, list[int]] | None:
    """(frames, keypoints in the file, BODY_25 column → file column or -1) for the standard layout, else None."""
    pos, conf, ts, names = (members[n] for n in _MEMBERS[:4])
    if len(pos.shape) != 3 or pos.shape[2] != 3 or pos.shape[0] == 0 or pos.shape[1] == 0:
        return None
    frames, k = pos.shape[:2]
    if conf.shape != (frames, k) or ts.shape != (frames,) or names.shape != (k,):
        return None
    if any(m.dtype.kind not in "fiu" for m in (pos, conf, ts)):
        return None
    if names.dtype.kind != "U":
        return None
    stored = [str(n) for n in names.whole()]
    if any(n not in BODY_25 for n in stored):
        return None
    return frames, k, [stored.index(n) if n in stored else -1 for n in BODY_25]


def import_canonical(
    source: str | os.PathLike[str],
    target: str | os.PathLike[str],
    *,
    age_months: float | None = None,
    sha256: str | None = None,
    chunk_bytes: int = CHUNK_BYTES,
) -> Imported | None:
    """Check `source` (a canonical 3D session file) piece by piece and write its canonical form to `target`;
    None (and nothing written) when it is not a file of the standard layout. InputError for a bad session."""
    source, target = Path(source), Path(target)
    name = source.name
    try:
        if not zipfile.is_zipfile(source):
            return None
        with zipfile.ZipFile(source) as zf:
            present = set(zf.namelist())
            if "pixels.npy" in present or not set(_MEMBERS) <= present:
                return None
    except (OSError, zipfile.BadZipFile):
        return None
    check_npz_members(source, name)  # declared sizes, before anything is inflated
    try:
        with zipfile.ZipFile(source) as zf, contextlib.ExitStack() as stack:
            members = {n: _Member(zf, n, target.with_name(f"{target.name}.{n}.raw")) for n in _MEMBERS}
            for member in members.values():
                stack.callback(member.close)
            meta = _meta(members)
            layout = _layout(members)
            if meta is None or layout is None:
                return None
            with np.errstate(all="ignore"):  # NaN-laden chunks make numpy warn; the checks handle those values
                return _transcode(members, meta, layout, source, target, age_months, sha256, chunk_bytes)
    except InputError as exc:
        if name not in str(exc):
            exc.args = (f"{name}: {exc}",)
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError, RuntimeError) as exc:
        raise InputError(
            f"{name}: cannot read the egosim session file ({type(exc).__name__}: {str(exc)[:100]}); "
            "re-create it with egosim import"
        ) from exc
    finally:
        target.with_name(target.name + ".tmp").unlink(missing_ok=True)
        target.with_name(target.name + ".confidence").unlink(missing_ok=True)


def _transcode(members, meta_parts, layout, source: Path, target: Path, age_months, sha256, chunk_bytes) -> Imported:
    meta, subject, fps = meta_parts
    frames, k, columns = layout
    pos, conf, ts = members["positions.npy"], members["confidence.npy"], members["timestamps.npy"]
    reorder = columns != list(range(k))
    rows = max(1, chunk_bytes // (max(k, len(BODY_25)) * 3 * 8))
    coordinates, times = CoordinateCheck(True), TimestampCheck()
    errors: dict[str, InputError] = {}
    any_finite = False
    derived = dict.fromkeys(DERIVED_MIDPOINTS, 0)
    conf_min, conf_max = np.inf, -np.inf
    present = np.zeros(len(BODY_25), dtype=bool)
    tmp, conf_file = target.with_name(target.name + ".tmp"), target.with_name(target.name + ".confidence")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED, allowZip64=True) as out:
        with out.open("positions.npy", "w", force_zip64=True) as pos_out, open(conf_file, "wb") as conf_out:
            _header(pos_out, np.dtype(np.float64), (frames, len(BODY_25), 3))
            for start in range(0, frames, rows):
                count = min(rows, frames - start)
                raw_p, raw_c = pos.rows(count), conf.rows(count)
                # the order of load_session, Session, _reorder, finalize and validate_session, chunk by chunk
                for what, values, key in (("positions", raw_p, "pos"), ("confidence values", raw_c, "conf")):
                    if key not in errors:
                        try:
                            refuse_infinite(values, what, offset=start)
                        except InputError as exc:
                            errors[key] = exc
                p = raw_p.astype(np.float64)
                c = raw_c.astype(np.float32)
                any_finite = any_finite or bool(np.isfinite(p).any())
                missing = ~np.isfinite(p).all(axis=-1)
                c = np.where(missing, 0.0, np.nan_to_num(c, nan=0.0)).astype(np.float32)
                p[missing] = np.nan
                if reorder:
                    p_all = np.full((count, len(BODY_25), 3), np.nan)
                    c_all = np.zeros((count, len(BODY_25)), dtype=np.float32)
                    for j, i in enumerate(columns):
                        if i >= 0:
                            p_all[:, j], c_all[:, j] = p[:, i], c[:, i]
                    p, c = p_all, c_all
                c64 = np.nan_to_num(c.astype(np.float64), nan=0.0)
                missing = ~np.isfinite(p).all(axis=-1) | (c64 <= 0)
                p[missing] = np.nan
                c64[missing] = 0.0
                for target_name, (a, b) in DERIVED_MIDPOINTS.items():
                    ti, ai, bi = INDEX[target_name], INDEX[a], INDEX[b]
                    fill = ~np.isfinite(p[:, ti]).all(axis=-1) & (c64[:, ai] > 0) & (c64[:, bi] > 0)
                    p[fill, ti] = 0.5 * (p[fill, ai] + p[fill, bi])
                    c64[fill, ti] = np.minimum(c64[fill, ai], c64[fill, bi])
                    derived[target_name] += int((p[:, ti] == 0.5 * (p[:, ai] + p[:, bi])).all(axis=-1).sum())
                c = c64.astype(np.float32)
                del c64
                conf_min, conf_max = min(conf_min, float(c.min())), max(conf_max, float(c.max()))
                c = np.clip(c, 0, 1).astype(np.float32)  # the identity inside [0, 1]
                coordinates.feed(p, offset=start)
                present |= (np.isfinite(p).all(axis=-1) & (c > 0)).any(axis=0)
                pos_out.write(np.ascontiguousarray(p).data)
                conf_out.write(np.ascontiguousarray(c).data)
        for key in ("pos", "conf"):
            if key in errors:
                raise errors[key]
        if not any_finite:
            raise InputError("every keypoint is missing (all NaN): the file holds no usable positions")
        if not present.any():
            raise InputError(NO_USABLE_KEYPOINT)
        coordinates.finish()
        check_fps(fps)
        with out.open("timestamps.npy", "w", force_zip64=True) as ts_out:
            _header(ts_out, np.dtype(np.float64), (frames,))
            step = max(1, chunk_bytes // 8)
            for start in range(0, frames, step):
                t = ts.rows(min(step, frames - start)).astype(np.float64)
                times.feed(t)
                ts_out.write(t.data)
        times.finish()
        with out.open("confidence.npy", "w", force_zip64=True) as conf_member, open(conf_file, "rb") as conf_in:
            _header(conf_member, np.dtype(np.float32), (frames, len(BODY_25)))
            for block in iter(lambda: conf_in.read(_COPY_BYTES), b""):
                conf_member.write(block)
        conf_file.unlink()
        notes = list(meta.get("notes", []))
        for target_name, (a, b) in DERIVED_MIDPOINTS.items():
            note = (f"{target_name} derived as the midpoint of {a} and {b} in {derived[target_name]} of {frames} "
                    f"frames (the file has no {target_name} there)")  # fmt: skip
            if derived[target_name] and note not in notes:
                notes.append(note)
        if conf_min < 0 or conf_max > 1:
            notes.append(f"confidence outside [0, 1] (from {conf_min:g} to {conf_max:g}) clipped into it; negative "
                         "values count as missing")  # fmt: skip
        provenance = dict(meta.get("provenance", {}))
        provenance.setdefault("path", str(source))
        provenance.setdefault("format", "egosim")
        if "sha256" not in provenance:
            provenance["sha256"] = sha256 or file_sha256(source)
        source_format = meta.get("source_format", "egosim")
        if source_format in ("unknown", ""):
            source_format = "egosim"
        if age_months is not None:
            subject.age_months = float(age_months)
        age_note = (f"no age given: what the keypoints cannot show (masses, widths, some lengths) takes "
                    f"{DEFAULT_AGE_MONTHS:g}-month defaults; pass --age-months N")  # fmt: skip
        if subject.age_months is None and age_note not in notes:
            notes.append(age_note)
        validate_metadata(subject, provenance, notes)
        record = SimpleNamespace(fps=fps, source_format=source_format, subject=subject, provenance=provenance, notes=notes)
        out.writestr("names.npy", _small(np.array(BODY_25)))
        out.writestr("meta.npy", _small(np.array(json.dumps(session_meta(record, FORMAT_TAG)))))
    os.replace(tmp, target)
    return Imported(frames=frames, keypoints=int(present.sum()), fps=fps, source_format=source_format,
                    age_months=subject.age_months, notes=notes)  # fmt: skip
