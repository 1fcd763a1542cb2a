"""The lab's Datavyu per-limb CSVs (touch-coding.md §3): one file per touching limb,
``location_<L>, touch_type_<L>, touch_type_<L>_onset, touch_type_<L>_offset`` with times in ms, locations in
the numbered scheme with anatomical sides, a comma path for a touch across several areas (``"3R,2R,1R"``),
touch type ``t`` (single) or ``c`` (complex), empty cells ``NaN``; limbs LH, RH, LF, RF (feet)."""

from __future__ import annotations

import csv
import io
import math
import re
from pathlib import Path
from typing import Any

from egosim.annotation.episodes import TOUCH, Coding, Episode
from egosim.bodymap import LIMBS, canonical_location, limb_name
from egosim.coding import zones as Z
from egosim.coding._common import Options, decide_fps, without_repeats
from egosim.errors import InputError

_LIMB_IN_NAME = re.compile(r"_([A-Za-z]{2})\.csv$")
_MISSING = {"", "nan", "none", "null", "na"}


def looks_like(header: list[str]) -> bool:
    names = [h.strip().lower() for h in header]
    return any(n.startswith("location_") for n in names) and any(n.endswith("_onset") for n in names) and any(
        n.endswith("_offset") for n in names
    )


def _columns(header: list[str], path: Path) -> tuple[str, dict[str, int]]:
    """The limb (from ``location_<L>``, checked against the file name) and the four columns' indexes."""
    names = [h.strip() for h in header]
    found: dict[str, int] = {}
    limb_from_columns = None
    for i, name in enumerate(names):
        low = name.lower()
        if low.startswith("location_"):
            found["location"], limb_from_columns = i, name[len("location_"):]
        elif low.endswith("_onset"):
            found["onset"] = i
        elif low.endswith("_offset"):
            found["offset"] = i
        elif low.startswith("touch_type_"):
            found["type"] = i
    match = _LIMB_IN_NAME.search(path.name)
    limb_from_name = match.group(1) if match else None
    raw = limb_from_columns or limb_from_name
    try:
        limb = limb_name(raw or "")
        if limb_from_name and limb_from_columns and limb_name(limb_from_name) != limb:
            raise InputError(f"{path.name}: the file name says {limb_from_name} but the columns say {limb_from_columns}; "
                             f"rename the file or the columns")  # fmt: skip
    except ValueError:
        raise InputError(f"{path.name}: cannot tell the limb (columns location_<LIMB>, limbs {', '.join(LIMBS)})") from None
    missing = [k for k in ("location", "onset", "offset") if k not in found]
    if missing:
        raise InputError(f"{path.name}: Datavyu columns missing: {', '.join(missing)} (expected location_{raw}, "
                         f"touch_type_{raw}_onset, touch_type_{raw}_offset)")  # fmt: skip
    return limb, found


def _ms(text: str, path: Path, line: int, what: str) -> float | None:
    if text.strip().lower() in _MISSING:
        return None
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{path.name} line {line}: {what} {text!r} is not a time in ms") from None
    if not math.isfinite(value) or value < 0:
        raise InputError(f"{path.name} line {line}: {what} {text!r} is not a time in ms")
    return value


def split_path(text: str) -> list[str]:
    """'3R,2R,1R' or '5L; 6L' → names (commas and semicolons both separate)."""
    return [p.strip() for p in re.split(r"[;,]", text) if p.strip()]


def decode(name: str, path: Path, line: int) -> str | None:
    """A canonical location, None for a non-body zone (BOX1–6, OUTSIDE, …), InputError for anything else."""
    if name.strip().upper() in Z.NON_BODY:
        return None
    try:
        return canonical_location(name)
    except ValueError as exc:
        raise InputError(f"{path.name} line {line}: unknown zone {name!r} ({exc}); fix the location") from None


def read(path: Path, text: str, options: Options) -> tuple[Coding, set[str]]:
    reader = csv.reader(io.StringIO(text))
    header = next(reader)
    limb, col = _columns(header, path)
    episodes: list[Episode] = []
    dropped = empty = removed = 0
    for row in reader:
        line = reader.line_num
        if not any(c.strip() for c in row):
            continue
        cell = {k: (row[i].strip() if i < len(row) else "") for k, i in col.items()}
        onset, offset = _ms(cell["onset"], path, line, "onset"), _ms(cell["offset"], path, line, "offset")
        if cell["location"].lower() in _MISSING:
            empty += 1  # an empty Datavyu cell
            continue
        if onset is None or offset is None:
            raise InputError(f"{path.name} line {line}: location {cell['location']!r} without onset/offset times")
        if offset < onset:
            raise InputError(f"{path.name} line {line}: offset {offset:g} ms before onset {onset:g} ms")
        decoded = [(n, decode(n, path, line)) for n in split_path(cell["location"])]
        body = without_repeats(loc for _, loc in decoded if loc)
        if not body:
            dropped += 1
            continue
        removed += sum(loc is None for _, loc in decoded)
        data: dict[str, Any] = {}
        touch_type = cell.get("type", "")
        if touch_type and touch_type.lower() not in _MISSING:
            data["touch_type"] = touch_type
        episodes.append(Episode(limb, onset / 1000.0, offset / 1000.0, tuple(body), data=data))
    fps, origin = decide_fps(path, [], options, required=False)
    meta = {"layout": "datavyu per-limb", "convention": Z.ANATOMICAL,
            "convention_reason": "Datavyu locations are anatomical (touch-coding.md §3)", "template": "numbered",
            "zone_names": "numbers", "fps_origin": origin, "time_unit": "ms", "dropped_non_body_episodes": dropped,
            "non_body_points_removed": removed, "empty_cells": empty}  # fmt: skip
    return Coding(episodes, fps=fps, format="datavyu", files=(str(path),), meta=meta), {limb}


def _ms_text(seconds: float) -> str:
    ms = round(seconds * 1000.0, 3)
    return str(int(ms)) if ms == int(ms) else f"{ms:g}"


def _datavyu_name(location: str) -> str:
    """TinyTouch's spelling (the lab's Datavyu coders use its numbers): back of head 13LB, not 13BL."""
    return f"{location[:-2]}{location[-1]}B" if location[-2] == "B" else location


def write(coding: Coding, out_dir: str | Path, stem: str) -> list[Path]:
    """``<out_dir>/<stem>_<LIMB>.csv`` for LH, RH, LF, RF (every limb, so a reviewer can add episodes to any).
    Touch type: the episode's own (``data['touch_type']``), else ``t`` for one location and ``c`` for a path.
    Hand regard has no place in this layout and is not written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for limb in LIMBS:
        path = out / f"{stem}_{limb}.csv"
        with path.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow([f"location_{limb}", f"touch_type_{limb}", f"touch_type_{limb}_onset", f"touch_type_{limb}_offset"])
            for e in sorted((e for e in coding.episodes if e.kind == TOUCH and e.limb == limb), key=lambda e: e.onset_s):
                kind = e.data.get("touch_type") or ("t" if len(e.locations) == 1 else "c")
                w.writerow([",".join(_datavyu_name(x) for x in e.locations), kind, _ms_text(e.onset_s), _ms_text(e.offset_s)])
        written.append(path)
    return written
