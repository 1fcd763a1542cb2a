"""egosim's plain coding CSV: one row per episode, times in seconds (docs/codings.md "Plain CSV").

    # fps: 25                      optional comment lines; "# fps:" and "# duration_s:" are read
    limb,location,onset,offset,behaviour
    LH,5L,1.2,1.68,touch
    RH,"5R;6R",3.0,4.5,touch       a path: ';' or ',' joined (quote it when ',')
    LH,,10.0,12.0,hand_regard      hand regard: location empty, limb LH or RH

`behaviour` is optional (default touch); any further column is kept per episode in `Episode.data`.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

from egosim.annotation.episodes import REGARD, TOUCH, Coding, Episode
from egosim.bodymap import HANDS, limb_name
from egosim.coding._common import Options, decide_fps, without_repeats
from egosim.coding.datavyu import decode, split_path
from egosim.errors import InputError

REQUIRED = ("limb", "location", "onset", "offset")
_BEHAVIOURS = {"": TOUCH, "touch": TOUCH, "self_touch": TOUCH, "hand_regard": REGARD, "regard": REGARD}


def _table(text: str) -> tuple[list[str], dict[str, str], int]:
    """(data lines, settings from '# key: value' comments, number of lines before the header)."""
    lines = text.splitlines()
    settings: dict[str, str] = {}
    skipped = 0
    for line in lines:
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            break
        key, sep, value = stripped.lstrip("#").partition(":")
        if sep:
            settings[key.strip().lower()] = value.strip()
        skipped += 1
    return lines[skipped:], settings, skipped


def looks_like(text: str) -> bool:
    lines, _, _ = _table(text)
    if not lines:
        return False
    header = [h.strip().lower() for h in next(csv.reader([lines[0]]))]
    return all(name in header for name in REQUIRED)


def _seconds(text: str, path: Path, line: int, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{path.name} line {line}: {what} {text!r} is not a time in seconds") from None
    if not math.isfinite(value) or value < 0:
        raise InputError(f"{path.name} line {line}: {what} {text!r} must be a time ≥ 0 in seconds")
    return value


def _setting(settings: dict[str, str], key: str, path: Path) -> float | None:
    if key not in settings:
        return None
    try:
        return float(settings[key])
    except ValueError:
        raise InputError(f"{path.name}: '# {key}: {settings[key]}' is not a number") from None


def read(path: Path, text: str, options: Options) -> tuple[Coding, set[str]]:
    lines, settings, skipped = _table(text)
    reader = csv.DictReader(io.StringIO("\n".join(lines)))
    fields = {(f or "").strip().lower(): f for f in reader.fieldnames or []}
    if "behavior" in fields and "behaviour" not in fields:
        fields["behaviour"] = fields.pop("behavior")
    missing = [n for n in REQUIRED if n not in fields]
    if missing:
        raise InputError(f"{path.name}: plain coding CSV without column(s) {', '.join(missing)}; the header is "
                         f"limb,location,onset,offset[,behaviour]")  # fmt: skip
    extra_columns = [k for k in fields if k not in (*REQUIRED, "behaviour")]
    episodes: list[Episode] = []
    covered: set[str] = set()
    dropped = removed = 0
    for record in reader:
        line = skipped + reader.line_num
        v = {k: (record.get(original) or "").strip() for k, original in fields.items()}
        if not any(v.values()):
            continue
        try:
            limb = limb_name(v["limb"])
        except ValueError as exc:
            raise InputError(f"{path.name} line {line}: {exc}") from None
        behaviour = v.get("behaviour", "").lower()
        if behaviour not in _BEHAVIOURS:
            raise InputError(f"{path.name} line {line}: behaviour {v['behaviour']!r}; use touch or hand_regard")
        kind = _BEHAVIOURS[behaviour]
        onset, offset = _seconds(v["onset"], path, line, "onset"), _seconds(v["offset"], path, line, "offset")
        if offset < onset:
            raise InputError(f"{path.name} line {line}: offset {offset:g} s is before onset {onset:g} s")
        data: dict[str, Any] = {k: v[k] for k in extra_columns if v.get(k)}
        covered.add(limb)
        if kind == REGARD:
            if limb not in HANDS:
                raise InputError(f"{path.name} line {line}: hand regard is of a hand (LH/RH), not {limb}")
            if v["location"]:
                raise InputError(f"{path.name} line {line}: hand_regard rows leave location empty (got {v['location']!r})")
            episodes.append(Episode(limb, onset, offset, (), kind=REGARD, data=data))
            continue
        names = split_path(v["location"])
        if not names:
            raise InputError(f"{path.name} line {line}: a touch needs a location (e.g. 5L, or a path \"5L;6L\")")
        decoded = [decode(n, path, line) for n in names]
        body = without_repeats(loc for loc in decoded if loc)
        if not body:
            dropped += 1
            continue
        removed += sum(loc is None for loc in decoded)
        episodes.append(Episode(limb, onset, offset, tuple(body), data=data))
    stated_fps = _setting(settings, "fps", path)
    fps, origin = decide_fps(path, [(stated_fps, "'# fps:' line")] if stated_fps else [], options, required=False)
    meta = {"layout": "plain csv", "convention": "anatomical", "convention_reason": "plain CSV locations are anatomical",
            "template": "numbered", "zone_names": "numbers", "fps_origin": origin, "time_unit": "s",
            "dropped_non_body_episodes": dropped, "non_body_points_removed": removed}  # fmt: skip
    duration = _setting(settings, "duration_s", path)
    return Coding(episodes, fps=fps, duration_s=duration, format="plain-csv", files=(str(path),), meta=meta), covered


def _seconds_text(value: float) -> str:
    return repr(round(float(value), 6))


def write(coding: Coding, path: str | Path) -> Path:
    """Every episode (touch and hand regard), sorted by onset; paths joined with ';'."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        if coding.fps:
            fh.write(f"# fps: {coding.fps:g}\n")
        if coding.duration_s:
            fh.write(f"# duration_s: {_seconds_text(coding.duration_s)}\n")
        w = csv.writer(fh)
        w.writerow(["limb", "location", "onset", "offset", "behaviour"])
        for e in sorted(coding.episodes, key=lambda e: (e.onset_s, e.limb, e.kind)):
            behaviour = "touch" if e.kind == TOUCH else "hand_regard"
            w.writerow([e.limb, ";".join(e.locations), _seconds_text(e.onset_s), _seconds_text(e.offset_s), behaviour])
    return path
