"""Manual self-touch codings in and out (CONTRACT §8; docs/codings.md).

Readers (format detected per file, or forced with `format`):

* ``tinytouch-export`` — TinyTouch exports of every version: v ≥ 6.2 ``*_export.csv`` + ``*_metadata.json``
  (letters), 5.x/6.x exports with a ``key: value`` preamble, ``*_export_flipped.csv`` (mirrored);
  the resulting `Coding.format` names the major version (``tinytouch-7``, ``tinytouch-6``, ``tinytouch-5``);
* ``tinytouch-per-limb`` — ``<video>LH.csv`` … (also the limb-less looking file, ``tinytouch-looking``);
* ``tinytouch-unified`` — ``*_unified.csv``; ``tinytouch-sorted`` — ``sorted_frames`` touch ``metadata.json``;
* ``datavyu`` — the lab's per-limb Datavyu CSVs; ``plain-csv`` — egosim's own ``limb,location,onset,offset``.

Writers: `write_tinytouch` (v7.x export + sidecar), `write_datavyu`, `write_plain_csv`.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from egosim.annotation.episodes import SOURCES, Coding, merged
from egosim.coding import datavyu, plain, tinytouch
from egosim.coding import zones as Z
from egosim.coding._common import Options, read_text
from egosim.coding.export import write_tinytouch
from egosim.errors import InputError

__all__ = [
    "FORMATS",
    "check_duration",
    "detect_format",
    "import_files",
    "read_coding",
    "write_datavyu",
    "write_plain_csv",
    "write_tinytouch",
]

FORMATS = ("tinytouch-export", "tinytouch-per-limb", "tinytouch-unified", "tinytouch-sorted", "datavyu", "plain-csv")
_ALIASES = {"tinytouch-5": "tinytouch-export", "tinytouch-6": "tinytouch-export", "tinytouch-7": "tinytouch-export",
            "tinytouch": "tinytouch-export", "plain": "plain-csv", "csv": "plain-csv"}  # fmt: skip
#: Files of a TinyTouch recording that are not codings but tell the readers about it.
METADATA, NOTES, LIMB_PARAMETERS = "tinytouch-metadata", "tinytouch-notes", "tinytouch-limb-parameters"
SIDECARS = (METADATA, NOTES, LIMB_PARAMETERS)
_COUNTS = ("dropped_non_body_episodes", "non_body_points_removed", "unpaired_off_rows", "open_at_end",
           "zones_without_onset", "duplicate_rows", "empty_cells")  # fmt: skip
_ACCEPTED = ("TinyTouch exports (*_export.csv, *_export_flipped.csv), per-limb CSVs (<video>LH.csv …), *_unified.csv, "
             "sorted touch metadata.json, Datavyu per-limb CSVs (location_<LIMB>, …_onset, …_offset), plain CSV "
             "(limb,location,onset,offset)")  # fmt: skip


def _header(text: str) -> tuple[list[str], list[str]]:
    """(the first table header: the ``Frame,`` line after a preamble or the first line; all lines)."""
    lines = text.splitlines()
    for line in lines[:40]:
        if line.lstrip("\ufeff").startswith("Frame,"):
            return [h.strip() for h in next(csv.reader([line.lstrip("\ufeff")]))], lines
    first = next((line for line in lines if line.strip() and not line.lstrip().startswith("#")), "")
    return [h.strip() for h in next(csv.reader([first.lstrip("\ufeff")]))] if first else [], lines


def detect_format(path: str | Path, text: str | None = None) -> str:
    """One of `FORMATS` or `SIDECARS`; InputError naming the accepted formats when it is neither."""
    path = Path(path)
    text = read_text(path) if text is None else text
    if path.suffix.lower() == ".json" or text.lstrip().startswith("{"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError:
            data = None
        if isinstance(data, dict) and "zone_transitions" in data:
            return "tinytouch-sorted"
        if isinstance(data, dict) and ("Program Version" in data or "Frame Rate" in data):
            return METADATA
        raise InputError(f"{path.name} is not a coding this reader knows; accepted: {_ACCEPTED}")
    header, _ = _header(text)
    if header[:1] == ["Frame"]:
        if any(h.endswith("_Onset") for h in header):
            return "tinytouch-export"
        if "Onset" in header and "Zones" in header:
            return "tinytouch-per-limb"
        if {"LH", "RH"} <= set(header):
            return "tinytouch-unified"
        if header == ["Frame", "Note"]:
            return NOTES
    if [h.lower() for h in header[:4]] == ["limb", "frame", "parameter", "state"]:
        return LIMB_PARAMETERS
    if datavyu.looks_like(header):
        return "datavyu"
    if plain.looks_like(text):
        return "plain-csv"
    raise InputError(f"{path.name} is not a coding this reader knows; accepted: {_ACCEPTED}")


def _expand(paths: Sequence[str | Path]) -> list[Path]:
    """Files, with a folder standing for the sorted touch metadata JSONs under it (TinyTouch's
    ``sorted_frames/touches/<limb>_<n>/metadata.json``)."""
    out: list[Path] = []
    for item in paths:
        p = Path(item)
        if p.is_dir():
            found = [f for f in sorted(p.rglob("*.json")) if '"zone_transitions"' in f.read_text(errors="replace")]
            if not found:
                raise InputError(f"{p} is a folder; pass the coding files in it (a folder is read only for TinyTouch's "
                                 f"sorted touch metadata.json files)")  # fmt: skip
            out.extend(found)
        elif not p.exists():
            raise InputError(f"{p}: no such file; check the path")
        else:
            out.append(p)
    unique = list(dict.fromkeys(p.resolve() for p in out))
    return [next(p for p in out if p.resolve() == u) for u in unique]


def _kind(path: Path, text: str, forced: str | None) -> str:
    """The detected kind, or the forced format for every file that is not a sidecar."""
    if forced is None:
        return detect_format(path, text)
    try:
        detected = detect_format(path, text)
    except InputError:
        return forced
    return detected if detected in SIDECARS else forced


def _read_one(path: Path, text: str, kind: str, options: Options) -> tuple[Coding, set[str]]:
    if kind == "tinytouch-export":
        return tinytouch.read_export(path, text, options)
    if kind == "tinytouch-per-limb":
        return tinytouch.read_per_limb(path, text, options)
    if kind == "tinytouch-unified":
        return tinytouch.read_unified(path, text, options)
    if kind == "tinytouch-sorted":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path.name} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
        if not isinstance(data, dict):
            raise InputError(f"{path.name}: sorted touch metadata is a JSON object")
        return tinytouch.read_sorted(path, data, options)
    if kind == "datavyu":
        return datavyu.read(path, text, options)
    return plain.read(path, text, options)


def _sidecar_info(path: Path, text: str, kind: str) -> dict[str, Any]:
    rows = list(csv.DictReader(text.splitlines()))
    if kind == NOTES:
        return {"notes": [{"frame": r.get("Frame"), "note": r.get("Note")} for r in rows if r.get("Note")]}
    return {"limb_parameters": [dict(r) for r in rows]}


def _combined_meta(codings: list[Coding], extra: dict[str, Any]) -> dict[str, Any]:
    """Counts summed; other keys kept when every file agrees, else per file; every file's own meta too."""
    per_file = {c.files[0]: c.meta for c in codings}
    meta: dict[str, Any] = {}
    keys = dict.fromkeys(k for c in codings for k in c.meta)
    for key in keys:
        values = [c.meta.get(key) for c in codings]
        if key in _COUNTS:
            meta[key] = sum(v or 0 for v in values)
        elif all(json.dumps(v, sort_keys=True, default=str) == json.dumps(values[0], sort_keys=True, default=str) for v in values):
            meta[key] = values[0]
        else:
            meta[key] = {Path(f).name: c.meta.get(key) for f, c in zip(per_file, codings)}
    if len(codings) > 1:
        meta["per_file"] = per_file
    meta.update(extra)
    return meta


def read_coding(paths: Sequence[str | Path] | str | Path, *, fps: float | None = None, format: str | None = None,
                template: str | None = None, convention: str | None = None, source: str = "manual") -> Coding:  # fmt: skip
    """Read one recording's coding files (several per-limb files merge into one `Coding`).

    `fps`: the frame rate when the files state none (a rate they state wins; a different one is an error).
    `format`: force one of `FORMATS` for every file. `template` (``default`` | ``new-template``) and
    `convention` (``anatomical`` | ``mirrored``) settle what a TinyTouch file cannot tell by itself; the
    decision and its evidence are in `Coding.meta`. `source`: ``manual``, or ``reviewed`` for an expert's
    corrections of exported detections."""
    if isinstance(paths, str | Path):
        paths = [paths]
    if source not in SOURCES:
        raise InputError(f"source {source!r}; sources are {', '.join(SOURCES)}")
    if template is not None:
        template = {"new": Z.NEW, "numbered": Z.DEFAULT}.get(template, template)
        if template not in Z.TEMPLATES:
            raise InputError(f"--template {template!r}; use default or new-template")
    if convention is not None and convention not in Z.CONVENTIONS:
        raise InputError(f"--convention {convention!r}; use anatomical or mirrored")
    if format is not None:
        format = _ALIASES.get(format, format)
        if format not in FORMATS:
            raise InputError(f"--format {format!r}; formats are {', '.join(FORMATS)}")
    if fps is not None and not fps > 0:
        raise InputError(f"--fps must be positive, not {fps:g}")
    files = _expand(list(paths))
    if not files:
        raise InputError("no coding files given")
    texts = {p: read_text(p) for p in files}
    kinds = {p: _kind(p, t, format) for p, t in texts.items()}
    options = Options(fps=fps, template=template, convention=convention)
    extra: dict[str, Any] = {}
    for p, kind in kinds.items():
        if kind == METADATA:
            data = tinytouch.load_sidecar(p)
            for name in {str(data.get("Video Name") or ""), p.name.removesuffix("_metadata.json")} - {""}:
                options.sidecars[name] = p
            extra.setdefault("sidecars", []).append(p.name)
        elif kind in SIDECARS:
            extra.setdefault("sidecars", []).append(p.name)
            extra.update(_sidecar_info(p, texts[p], kind))
    coding_files = [p for p, k in kinds.items() if k not in SIDECARS]
    if not coding_files:
        raise InputError(f"no coding among the files: {', '.join(p.name for p in files)} are TinyTouch sidecars; "
                         f"pass the export or per-limb CSVs with them")  # fmt: skip
    codings, covered_by = [], {}
    for p in coding_files:
        coding, covered = _read_one(p, texts[p], kinds[p], options)
        for limb in covered:
            if limb in covered_by:
                raise InputError(f"{covered_by[limb]} and {p.name} both code {limb}; pass one recording's files, each "
                                 f"limb once")  # fmt: skip
            covered_by[limb] = p.name
        codings.append(coding)
    try:
        result = merged(codings)
    except ValueError as exc:
        rates = ", ".join(f"{Path(c.files[0]).name}: {c.fps:g}" for c in codings if c.fps)
        raise InputError(f"conflicting frame rates ({rates}); pass one recording's files ({exc})") from None
    result.source = source
    result.meta = _combined_meta(codings, extra)
    return result


def check_duration(coding: Coding, session_duration_s: float, tolerance_s: float = 0.5) -> None:
    """InputError when the coding's episodes run past the session (a coding of another recording, or a
    wrong frame rate). `tolerance_s` allows a keypoint series a little shorter than the coded video."""
    ends = [e.offset_s for e in coding.episodes]
    if not ends:
        return
    last = max(ends)
    if last > session_duration_s + tolerance_s:
        where = ", ".join(Path(f).name for f in coding.files[:3]) or "the coding"
        raise InputError(f"the coding ({where}) runs to {last:.2f} s but the session is {session_duration_s:.2f} s "
                         f"long; pass the coding of this recording, or check its frame rate ({coding.fps} fps)")  # fmt: skip


def write_datavyu(coding: Coding, out_dir: str | Path, stem: str) -> list[Path]:
    """The lab's Datavyu per-limb CSVs ``<out_dir>/<stem>_<LIMB>.csv`` (LH, RH, LF, RF)."""
    return datavyu.write(coding, out_dir, stem)


def write_plain_csv(coding: Coding, path: str | Path) -> Path:
    """egosim's plain coding CSV (touches and hand regard)."""
    return plain.write(coding, path)


def import_files(files: Sequence[str | Path], *, output: str | Path, fps: float | None = None, format: str | None = None,
                 template: str | None = None, convention: str | None = None, min_duration_ms: float = 0.0,
                 source: str = "manual") -> dict[str, Any]:  # fmt: skip
    """`egosim coding import`: read, apply the minimum duration, write OUT.json; the stdout summary."""
    from egosim.annotation.summary import distributions, regard_summary, touch_summary

    if min_duration_ms is None or not min_duration_ms >= 0:
        raise InputError(f"--min-duration-ms must be ≥ 0, not {min_duration_ms}")
    coding = read_coding(files, fps=fps, format=format, template=template, convention=convention, source=source)
    if min_duration_ms:
        coding = coding.longer_than(min_duration_ms / 1000.0)
    document = {**coding.to_dict(), "min_duration_ms": min_duration_ms, "summary": touch_summary(coding),
                "hand_regard": regard_summary(coding)}  # fmt: skip
    out = Path(output)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(document, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot write {out}: {exc.strerror or exc}; choose another -o path") from None
    return {"episodes": coding.episode_counts(), "distribution": distributions(coding), "fps": coding.fps,
            "source": coding.source}  # fmt: skip
