"""TinyTouch (ctu-vras/touch-coder) codings → `Coding`: exports of every version, per-limb CSVs, the unified CSV
and sorted touch metadata. Facts: shared/reference/touch-coding.md §1–2.

Every file goes through the same steps: collect per-limb rows (frame, Onset, raw zone names, clicks), decide
the program version → left/right convention (§1.6) and the template (§1.1, §1.4) with the evidence recorded in
`meta`, decode the zones, pair ON/OFF into episodes (`_common.pair_rows`).
"""

from __future__ import annotations

import ast
import csv
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from egosim.annotation.episodes import Coding, Episode
from egosim.bodymap import LIMBS, limb_name
from egosim.coding import zones as Z
from egosim.coding._common import Options, Row, Tally, decide_fps, pair_rows, parse_frame, read_text, without_repeats
from egosim.errors import InputError

RAW_LIMBS = ("LH", "LL", "RH", "RL")  # TinyTouch's column order
MIRROR_LIMB = {"LH": "RH", "RH": "LH", "LL": "RL", "RL": "LL"}
_LIMB_SUFFIX = re.compile(r"^(?P<video>.*?)(?P<limb>LH|RH|LL|RL|LF|RF)\.csv$")
_FLIPPED, _EXPORT, _INTERNAL = "flipped", "export", "internal"
_V5_6, _V6_2 = (5, 6), (6, 2)


def parse_version(text: Any) -> tuple[int, ...] | None:
    """'7.5.7 (Windows)' → (7, 5, 7); None when there is no version number."""
    match = re.match(r"\s*v?(\d+(?:\.\d+)*)", str(text or ""))
    return tuple(int(p) for p in match.group(1).split(".")) if match else None


def _words(version: tuple[int, ...] | None) -> str:
    return ".".join(map(str, version)) if version else "unknown"


def parse_zone_cell(text: str) -> tuple[list[str], str | None]:
    """A Zones cell → (names, style). Styles (§2.3): 'repr' = Python repr (≤ 4.x), 'flat' = JSON list (5.x–6.1),
    'nested' = JSON list of per-click lists (≥ 6.2). Raises ValueError for anything else."""
    cell = (text or "").strip()
    if cell in ("", "[]", "None", "nan", "NaN"):
        return [], None
    if not cell.startswith("["):
        return [cell], None  # a bare name
    if "'" in cell:
        value, style = ast.literal_eval(cell), "repr"
    else:
        value = json.loads(cell)
        style = "nested" if any(isinstance(v, list) for v in value) else "flat"
    names: list[str] = []
    for item in value if isinstance(value, list) else [value]:
        for name in item if isinstance(item, list) else [item]:
            if not isinstance(name, str):
                raise ValueError(f"zone {name!r} is not a name")
            names.append(name)
    return names, style if names else None


def _numbers(text: str) -> list[float]:
    out = []
    for part in str(text or "").replace(";", ",").split(","):
        try:
            out.append(float(part))
        except ValueError:
            continue
    return out


@dataclass
class _RawRow:
    frame: int
    onset: str
    names: list[str]
    line: int
    column: str
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Collected:
    """What a reader found in one file, before the convention and the template are decided."""

    kind: str  # _EXPORT | _FLIPPED | _INTERNAL
    rows: dict[str, list[_RawRow]] = field(default_factory=dict)  # raw limb → rows
    clicks: list[tuple[float, float, str]] = field(default_factory=list)
    styles: set[str] = field(default_factory=set)
    frames: list[int] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    def add(self, raw_limb: str, row: _RawRow, xs: list[float], ys: list[float], style: str | None) -> None:
        if row.onset not in ("ON", "OFF", ""):
            raise InputError(f"line {row.line} ({row.column}): Onset {row.onset!r} is neither ON nor OFF")
        if style:
            self.styles.add(style)
        if row.onset or row.names:
            self.rows.setdefault(raw_limb, []).append(row)
        self.clicks.extend((x, y, n) for x, y, n in zip(xs, ys, row.names))

    def names(self) -> set[str]:
        return {n for rows in self.rows.values() for r in rows for n in r.names}


def _style_range(style: str | None) -> tuple[tuple[int, ...], tuple[int, ...]] | None:
    return {"repr": ((0,), (5,)), "flat": ((5,), _V6_2), "nested": (_V6_2, (999,))}.get(style or "")


def _sidecar(path: Path, video: str, options: Options) -> Path | None:
    """``<video>_metadata.json`` passed by the caller, next to the file, or in TinyTouch's ``../export``."""
    if video in options.sidecars:
        return options.sidecars[video]
    for folder in (path.parent, path.parent.parent / "export"):
        candidate = folder / f"{video}_metadata.json"
        if candidate.is_file():
            return candidate
    return None


def load_sidecar(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(read_text(path))
    except json.JSONDecodeError as exc:
        raise InputError(f"{path.name} is not valid JSON ({exc.msg} at line {exc.lineno}); fix or remove it") from None
    if not isinstance(data, dict):
        raise InputError(f"{path.name} is not a TinyTouch metadata sidecar (expected a JSON object)")
    return data


def _preamble(lines: list[str]) -> tuple[int, dict[str, str]]:
    """Index of the ``Frame,`` header line and the ``key: value`` lines above it (5.x–6.1 exports)."""
    for i, line in enumerate(lines):
        if line.lstrip("\ufeff").startswith("Frame,"):
            info = {}
            for above in lines[:i]:
                key, sep, value = above.partition(":")
                if sep:
                    info[key.strip()] = value.strip()
            return i, info
    raise InputError("no 'Frame,' header line; is this a TinyTouch file?")


def _recording_facts(path: Path, video: str, options: Options) -> list[dict[str, Any]]:
    """What the other files of the same recording state (a per-limb CSV states neither version nor rate):
    its metadata sidecar and the exports beside it; each: version, text, origin, zone style, rate."""
    found: list[dict[str, Any]] = []
    sidecar = _sidecar(path, video, options)
    if sidecar is not None:
        data = load_sidecar(sidecar)
        text = str(data.get("Program Version") or "")
        found.append({"version": parse_version(text), "text": text, "origin": f"sidecar {sidecar.name}", "style": None,
                      "rate": _numbers(str(data.get("Frame Rate") or ""))[:1]})  # fmt: skip
    for folder in dict.fromkeys((path.parent, path.parent.parent / "export")):
        for suffix in ("_export_flipped.csv", "_export.csv"):
            other = folder / f"{video}{suffix}"
            if not other.is_file() or other == path:
                continue
            try:
                lines = other.read_text(encoding="utf-8-sig", errors="replace").splitlines()[:400]
                _, info = _preamble(lines)
            except (OSError, InputError):
                continue
            style = next((s for line in lines if (s := _line_style(line))), None)
            found.append({"version": parse_version(info.get("Program Version")), "text": info.get("Program Version"),
                          "origin": f"preamble of {other.name}", "style": style,
                          "rate": _numbers(info.get("Frame Rate", ""))[:1]})  # fmt: skip
    return found


def _line_style(line: str) -> str | None:
    if "[[" in line:
        return "nested"
    if "['" in line:
        return "repr"
    if '["' in line:
        return "flat"
    return None


def _version_for_internal(path: Path, video: str, style: str | None, options: Options, meta: dict) -> tuple[int, ...] | None:
    """A per-limb/unified file's program version: the first version its recording's other files state that
    fits the file's own zone style (the sidecar may be newer than an old per-limb CSV)."""
    span = _style_range(style)
    ignored = []
    for fact in _recording_facts(path, video, options):
        version, text, origin, other_style = fact["version"], fact["text"], fact["origin"], fact["style"]
        if version is None:
            continue
        fits = span is None or span[0] <= version < span[1]
        if fits and (other_style is None or style is None or other_style == style):
            meta["program_version"] = text
            meta["version_origin"] = origin
            if ignored:
                meta["version_evidence_ignored"] = ignored
            return version
        ignored.append(f"{text} ({origin}: does not fit the file's {style} zone lists)")
    if ignored:
        meta["version_evidence_ignored"] = ignored
    return None


def _decide_convention(c: _Collected, version: tuple[int, ...] | None, options: Options) -> tuple[str | None, str, bool]:
    """(convention, why, names swapped against X/Y). The program version decides (§1.6)."""
    names = c.names() - Z.NON_BODY
    letters = {n for n in names if Z.is_letter(n)}
    in_range = version is not None and _V5_6 <= version < _V6_2
    swapped = c.kind == _EXPORT and in_range  # TinyTouch swapped L/R in the names, not in X/Y
    if letters:
        if options.convention:
            raise InputError("--convention applies to numbered zone names; this file has v6.2+ letters, whose sides "
                             "are fixed by TinyTouch's table: drop --convention")  # fmt: skip
        if version is not None and version < _V6_2:
            raise InputError(f"letter zones ({', '.join(sorted(letters)[:3])}) but Program Version {_words(version)}; "
                             f"letters exist from 6.2 on: fix the version or pass the right sidecar")  # fmt: skip
        return Z.LETTERS, "letter zones (TinyTouch ≥ 6.2): image left is the anatomical right", False
    if options.convention:
        return options.convention, "given (--convention)", swapped
    if not names and (version is None or version >= _V6_2):
        return (Z.LETTERS, f"Program Version {_words(version)} (≥ 6.2; no body zones in the file)", False) if version \
            else (None, "no body zones in the file", False)  # fmt: skip
    if version is None:
        if "repr" in c.styles:
            return Z.ANATOMICAL, "Python-repr zone lists (TinyTouch ≤ 4.x): names are anatomical", False
        raise InputError("numbered zones and no program version found (no preamble, no <video>_metadata.json or "
                         "export beside it), so the left/right convention is unknown: pass --convention anatomical "
                         "(TinyTouch ≤ 5.5, or a 5.6–6.1 *_export.csv) or --convention mirrored (5.6–6.1 per-limb "
                         "CSV or *_export_flipped.csv)")  # fmt: skip
    if version >= _V6_2:
        raise InputError(f"numbered zones but Program Version {_words(version)} (numbered names ended at 6.2): pass "
                         f"--convention anatomical or mirrored")  # fmt: skip
    if version < _V5_6:
        return Z.ANATOMICAL, f"Program Version {_words(version)} (≤ 5.5): names are anatomical", False
    if c.kind == _EXPORT:
        return Z.ANATOMICAL, (f"Program Version {_words(version)} *_export.csv: TinyTouch swapped every L/R back at "
                              f"export (X/Y not mirrored)"), True  # fmt: skip
    what = "*_export_flipped.csv" if c.kind == _FLIPPED else "per-limb/unified data"
    return Z.MIRRORED, (f"Program Version {_words(version)} {what}: the GUI's right hand was stored as LH and "
                        f"zone sides mirrored, swapped back here"), False  # fmt: skip


def _decide_template(c: _Collected, swapped: bool, options: Options) -> tuple[str, str]:
    if options.template:
        return options.template, "given (--template)"
    names = c.names()
    try:
        template, why = Z.template_from_names(names)
    except Z.ZoneError as exc:
        raise InputError(f"{exc}; pass the files of one template") from None
    if template is not None:
        return template, why
    inside, judged = Z.clicks_in_default_template(c.clicks, swapped)
    if judged == 0:
        return Z.DEFAULT, f"{why}; TinyTouch's default template assumed (no X/Y to check; --template new-template reads the other)"
    if inside >= 0.8 * judged:
        return Z.DEFAULT, f"{why}; {inside} of {judged} clicks lie in the default template's zones"
    raise InputError(f"the zone names fit both TinyTouch templates and only {inside} of {judged} clicks lie in the "
                     f"default template's zones: pass --template new-template (or --template default)")  # fmt: skip


def _finish(path: Path, c: _Collected, version: tuple[int, ...] | None, fps_stated: list[tuple[float, str]],
            options: Options, fmt: str, last_frame: int | None, n_frames: int | None) -> tuple[Coding, set[str]]:  # fmt: skip
    """Decide convention and template, decode, pair; the Coding and the limbs this file covers."""
    meta = c.meta
    try:
        convention, why, swapped = _decide_convention(c, version, options)
        template, evidence = _decide_template(c, swapped, options)
    except InputError as exc:
        raise InputError(f"{path.name}: {exc}") from None
    fps, fps_origin = decide_fps(path, fps_stated, options)
    letters = convention == Z.LETTERS
    meta.update({
        "template": Z.NEW if template == Z.NEW else ("letters" if letters else "numbered"),
        "zone_names": "letters" if letters else "numbers",
        "template_evidence": evidence,
        "convention": convention,
        "convention_reason": why,
        "fps_origin": fps_origin,
        "frames": n_frames,
    })  # fmt: skip
    reading = Z.ZoneReading(template, convention or Z.ANATOMICAL)
    tally = Tally()
    episodes: list[Episode] = []
    end = last_frame if last_frame is not None else max(c.frames, default=0)
    for raw_limb, raw_rows in c.rows.items():
        limb = limb_name(MIRROR_LIMB[raw_limb] if convention == Z.MIRRORED else raw_limb)
        rows = []
        for r in raw_rows:
            decoded = []
            for name in r.names:
                try:
                    decoded.append((name, reading.decode(name)))
                except Z.ZoneError as exc:
                    raise InputError(f"{path.name} line {r.line} ({r.column}): {exc}; fix the zone, or pass "
                                     f"--template if the file used the other template") from None  # fmt: skip
            rows.append(Row(r.frame, r.onset, decoded, r.line, r.extra))
        episodes.extend(pair_rows(limb, rows, end, fps, tally))
    meta.update(tally.as_meta())
    covered = {limb_name(MIRROR_LIMB[r] if convention == Z.MIRRORED else r) for r in meta.pop("_raw_limbs", c.rows)}
    coding = Coding(episodes, fps=fps, duration_s=(n_frames / fps) if n_frames else None, format=fmt,
                    files=(str(path),), meta=meta)  # fmt: skip
    return coding, covered


def _cell(row: list[str], col: dict[str, int], name: str) -> str:
    i = col.get(name)
    return row[i].strip() if i is not None and i < len(row) else ""


def _parse_cell_zones(text: str, path: Path, line: int, column: str) -> tuple[list[str], str | None]:
    try:
        return parse_zone_cell(text)
    except (ValueError, SyntaxError) as exc:
        raise InputError(f"{path.name} line {line} ({column}): cannot read the zone list {text[:40]!r} ({exc})") from None


def read_export(path: Path, text: str, options: Options) -> tuple[Coding, set[str]]:
    """A TinyTouch export: one row per frame, {LH,LL,RH,RL}_{X,Y,Onset,Zones} (+ Bodypart/Look in 5.x–6.x),
    a ``key: value`` preamble up to 6.1, a ``<video>_metadata.json`` sidecar from 6.2."""
    lines = text.splitlines()
    try:
        start, info = _preamble(lines)
    except InputError as exc:
        raise InputError(f"{path.name}: {exc}") from None
    reader = csv.reader(lines[start:])
    header = [h.strip().lstrip("\ufeff") for h in next(reader)]
    col = {h: i for i, h in enumerate(header)}
    raw_limbs = [limb for limb in RAW_LIMBS if f"{limb}_Onset" in col and f"{limb}_Zones" in col]
    if not raw_limbs:
        raise InputError(f"{path.name}: a 'Frame,' table without {{LH,RH,LL,RL}}_Onset/_Zones columns; not a TinyTouch export")
    flipped = path.name.endswith("_export_flipped.csv")
    video = info.get("Video Name") or re.sub(r"(_export_flipped|_export)?\.csv$", "", path.name)
    sidecar = None if info else _sidecar(path, video, options)  # up to 6.1 the preamble is the metadata
    side = load_sidecar(sidecar) if sidecar else {}
    version_text = info.get("Program Version") or side.get("Program Version")
    version = parse_version(version_text)
    meta: dict[str, Any] = {
        "program_version": version_text,
        "version_origin": "preamble" if info.get("Program Version") else (f"sidecar {sidecar.name}" if sidecar else None),
        "video": video,
        "layout": "export_flipped" if flipped else "export",
    }  # fmt: skip
    c = _Collected(_FLIPPED if flipped else _EXPORT, meta=meta)
    times: tuple[int, float] | None = None
    bodyparts: dict[str, set[str]] = {limb: set() for limb in raw_limbs}
    for row in reader:
        if not any(cell.strip() for cell in row):
            continue
        line = start + reader.line_num
        frame = parse_frame(_cell(row, col, "Frame"), path, line)
        c.frames.append(frame)
        time_ms = _numbers(_cell(row, col, "Time_ms"))
        if time_ms and frame > 0 and time_ms[0] > 0 and (times is None or frame > times[0]):
            times = (frame, time_ms[0])
        for limb in raw_limbs:
            names, style = _parse_cell_zones(_cell(row, col, f"{limb}_Zones"), path, line, f"{limb}_Zones")
            extra = {}
            look = _cell(row, col, f"{limb}_Look")
            if look:
                extra["look"] = look
            params = {k: v for k in (f"{limb}_Parameter_{i}" for i in (1, 2, 3)) if (v := _cell(row, col, k))}
            if params:
                extra["parameters"] = {k[len(limb) + 1:]: v for k, v in params.items()}
            if part := _cell(row, col, f"{limb}_Bodypart"):
                bodyparts[limb].add(part)
            onset = _cell(row, col, f"{limb}_Onset").upper()
            try:
                c.add(limb, _RawRow(frame, onset, names, line, f"{limb}_Onset/Zones", extra),
                      _numbers(_cell(row, col, f"{limb}_X")), _numbers(_cell(row, col, f"{limb}_Y")), style)  # fmt: skip
            except InputError as exc:
                raise InputError(f"{path.name} {exc}") from None
    if not c.frames:
        raise InputError(f"{path.name}: the export has a header but no frames")
    # The 5.6–6.1 export swapped every L/R character, so the leg limbs' Bodypart reads LR/RR there; the
    # column prefix is what counts (the 6.x ``LL_Bodypart = LR`` quirk).
    quirks = {f"{limb}_Bodypart": sorted(v) for limb, v in bodyparts.items() if v - {limb}}
    if quirks:
        meta["bodypart_quirk"] = quirks
    if flipped and quirks.keys() & {"LL_Bodypart", "RL_Bodypart"}:
        meta["note"] = "named *_export_flipped.csv but its leg Bodypart values are L/R-swapped like an export's"
    if version is None:
        span = next((s for s in ("nested", "flat", "repr") if s in c.styles), None)
        meta["program_version"] = None
        meta["version_origin"] = f"none found ({span or 'no'} zone lists)"
    stated: list[tuple[float, str]] = []
    if info.get("Frame Rate"):
        stated.append((_numbers(info["Frame Rate"])[0], "preamble"))
    if side.get("Frame Rate"):
        stated.append((float(side["Frame Rate"]), f"sidecar {sidecar.name}"))
    if times:
        stated.append((round(times[0] * 1000.0 / times[1], 3), "Time_ms column"))
    major = version[0] if version else (7 if header[1:2] == ["Time_ms"] else 6 if any(h.endswith("_Bodypart") for h in header) else 5)
    meta["_raw_limbs"] = raw_limbs
    last = max(c.frames)
    return _finish(path, c, version, stated, options, f"tinytouch-{major}", last, last + 1)


def _video_and_limb(path: Path) -> tuple[str, str | None]:
    match = _LIMB_SUFFIX.match(path.name)
    return (match.group("video"), match.group("limb")) if match else (path.stem, None)


def read_per_limb(path: Path, text: str, options: Options) -> tuple[Coding, set[str]]:
    """A per-limb CSV (``<video>LH.csv``: Frame,X,Y,Onset,Bodypart,Look,Zones,Touch), TinyTouch's working data;
    or a limb-less "looking" file of the same layout (only Look marks)."""
    lines = text.splitlines()
    try:
        start, _ = _preamble(lines)
    except InputError as exc:
        raise InputError(f"{path.name}: {exc}") from None
    reader = csv.DictReader(lines[start:])
    if not {"Onset", "Zones"} <= {(f or "").strip() for f in reader.fieldnames or []}:
        raise InputError(f"{path.name}: not a TinyTouch per-limb CSV (its header is Frame,X,Y,Onset,Bodypart,Look,Zones,Touch)")
    video, limb = _video_and_limb(path)
    c = _Collected(_INTERNAL, meta={"video": video, "layout": "per-limb"})
    rows: list[tuple[int, dict[str, str]]] = []
    parts: set[str] = set()
    looks: dict[str, int] = {}
    for record in reader:
        line = start + reader.line_num
        values = {k.strip(): (v or "").strip() for k, v in record.items() if k}
        if not values.get("Frame"):
            continue
        rows.append((line, values))
        if values.get("Bodypart"):
            parts.add(values["Bodypart"].upper())
        if values.get("Look") and not values.get("Onset") and not values.get("Zones", "[]").strip("[]"):
            looks[values["Look"]] = looks.get(values["Look"], 0) + 1
    if not rows:
        raise InputError(f"{path.name}: a per-limb header but no frames")
    if limb is None:
        if len(parts) == 1:
            limb = next(iter(parts))
        elif not any(v.get("Onset") for _, v in rows):
            return _looking_file(path, rows, looks, options)
        else:
            raise InputError(f"{path.name}: cannot tell which limb this per-limb CSV codes (name it <video>LH.csv, "
                             f"…RH, …LL, …RL)")  # fmt: skip
    raw_limb = {"LF": "LL", "RF": "RL"}.get(limb, limb)
    if parts - {raw_limb}:
        c.meta["bodypart_quirk"] = {"Bodypart": sorted(parts)}
    for line, v in rows:
        frame = parse_frame(v["Frame"], path, line)
        c.frames.append(frame)
        names, style = _parse_cell_zones(v.get("Zones", ""), path, line, "Zones")
        extra = {"look": v["Look"]} if v.get("Look") else {}
        try:
            c.add(raw_limb, _RawRow(frame, v.get("Onset", "").upper(), names, line, "Onset/Zones", extra),
                  _numbers(v.get("X", "")), _numbers(v.get("Y", "")), style)  # fmt: skip
        except InputError as exc:
            raise InputError(f"{path.name} {exc}") from None
    style = next((s for s in ("nested", "flat", "repr") if s in c.styles), None)
    version = _version_for_internal(path, video, style, options, c.meta)
    c.meta.setdefault("program_version", None)
    c.meta.setdefault("version_origin", f"none found ({style or 'no'} zone lists)")
    c.meta["_raw_limbs"] = [raw_limb]
    last = max(c.frames)
    return _finish(path, c, version, _rate_of_recording(path, video, options), options, "tinytouch-per-limb", last, last + 1)


def _rate_of_recording(path: Path, video: str, options: Options) -> list[tuple[float, str]]:
    """The video's frame rate from its sidecar or an export beside it (a rate does not depend on the program
    version, so an old per-limb CSV may take it from a newer sidecar)."""
    return [(fact["rate"][0], fact["origin"]) for fact in _recording_facts(path, video, options) if fact["rate"]]


def _looking_file(path: Path, rows: list, looks: dict[str, int], options: Options) -> tuple[Coding, set[str]]:
    """TinyTouch ≤ 5.3's limb-less looking marks (Look = DNK / L / NL per frame): no touches, kept in meta."""
    video = path.stem
    fps, origin = decide_fps(path, _rate_of_recording(path, video, options), options, required=False)
    marks = [{"frame": int(float(v["Frame"])), "look": v["Look"]} for _, v in rows if v.get("Look")]
    meta = {"layout": "looking", "look_counts": looks, "look_marks": marks, "fps_origin": origin,
            "convention": None, "convention_reason": "no touches in the file", "template": None}  # fmt: skip
    return Coding([], fps=fps, format="tinytouch-looking", files=(str(path),), meta=meta), set()


def read_unified(path: Path, text: str, options: Options) -> tuple[Coding, set[str]]:
    """``<video>_unified.csv``: one row per annotated frame, each limb cell a JSON object."""
    lines = text.splitlines()
    reader = csv.DictReader(lines)
    video = re.sub(r"_unified\.csv$", "", path.name)
    c = _Collected(_INTERNAL, meta={"video": video, "layout": "unified"})
    raw_limbs = [limb for limb in RAW_LIMBS if limb in (reader.fieldnames or [])]
    if "Frame" not in (reader.fieldnames or []) or not raw_limbs:
        raise InputError(f"{path.name}: not a TinyTouch unified CSV (its header is Frame,Note,Params,LH,RH,LL,RL)")
    for record in reader:
        line = reader.line_num
        if not (record.get("Frame") or "").strip():
            continue
        frame = parse_frame(record["Frame"], path, line)
        c.frames.append(frame)
        for limb in raw_limbs:
            text_cell = (record.get(limb) or "").strip()
            if not text_cell:
                continue
            try:
                cell = json.loads(text_cell)
                names, style = parse_zone_cell(json.dumps(cell.get("Zones") or []))
            except (ValueError, AttributeError) as exc:
                raise InputError(f"{path.name} line {line} ({limb}): cannot read the cell ({exc})") from None
            extra: dict[str, Any] = {}
            if cell.get("Look"):
                extra["look"] = cell["Look"]
            if cell.get("LimbParams"):
                extra["parameters"] = cell["LimbParams"]
            onset = str(cell.get("Onset") or "").upper()
            try:
                c.add(limb, _RawRow(frame, onset, names, line, limb, extra),
                      _numbers(",".join(map(str, cell.get("X") or []))), _numbers(",".join(map(str, cell.get("Y") or []))),
                      style)  # fmt: skip
            except InputError as exc:
                raise InputError(f"{path.name} {exc}") from None
    style = next((s for s in ("nested", "flat", "repr") if s in c.styles), None)
    version = _version_for_internal(path, video, style, options, c.meta)
    c.meta.setdefault("program_version", None)
    c.meta.setdefault("version_origin", f"none found ({style or 'no'} zone lists)")
    c.meta["last_frame_origin"] = "last annotated row (the unified file is sparse)"
    c.meta["_raw_limbs"] = raw_limbs
    return _finish(path, c, version, _rate_of_recording(path, video, options), options, "tinytouch-unified", None, None)


def read_sorted(path: Path, data: dict[str, Any], options: Options) -> tuple[Coding, set[str]]:
    """``sorted_frames/touches/<limb>_<n>/metadata.json``: one episode TinyTouch already paired."""
    try:
        raw_limb = str(data["limb"]).upper()
        start, end = int(data["start_frame"]), int(data["end_frame"])
        transitions = list(data.get("zone_transitions") or [])
        names = [str(n) for t in transitions for n in (t.get("zones") or [])]
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"{path.name}: not TinyTouch touch metadata ({exc}); expected limb, start_frame, end_frame, zone_transitions") from None
    if raw_limb not in RAW_LIMBS and raw_limb not in LIMBS:
        raise InputError(f"{path.name}: unknown limb {data['limb']!r} (TinyTouch limbs are LH, RH, LL, RL)")
    c = _Collected(_INTERNAL, meta={"layout": "sorted-touch-metadata"})
    c.rows[raw_limb] = [_RawRow(start, "ON", names, 1, "zone_transitions")]
    letters = any(Z.is_letter(n) for n in names)
    if letters or options.convention or not {n.upper() for n in names} - Z.NON_BODY:
        convention, why, _ = _decide_convention(c, None, options)
    else:
        convention = Z.ANATOMICAL
        why = ("assumed: sort_frames pairs the 6.0–6.1 *_export.csv, whose numbered names are anatomical "
               "(--convention mirrored if yours came from a flipped file)")  # fmt: skip
    template, evidence = _decide_template(c, False, options)
    rates = [(float(load_sidecar(p).get("Frame Rate") or 0), f"sidecar {p.name}") for p in options.sidecars.values()]
    fps, origin = decide_fps(path, rates if len(rates) == 1 else [], options)
    reading = Z.ZoneReading(template, convention or Z.ANATOMICAL)
    try:
        decoded = [(n, reading.decode(n)) for n in names]
    except Z.ZoneError as exc:
        raise InputError(f"{path.name} (zone_transitions): {exc}") from None
    limb = limb_name(MIRROR_LIMB.get(raw_limb, raw_limb) if convention == Z.MIRRORED else raw_limb)
    tally = Tally()
    body = without_repeats(loc for _, loc in decoded if loc)
    episodes = []
    if body:
        non_body = [n for n, loc in decoded if loc is None]
        tally.non_body_points_removed = len(non_body)
        extra = {"onset_frame": start, "offset_frame": end, "onset_count": sum(t.get("type") == "on" for t in transitions)}
        if non_body:
            extra["non_body"] = without_repeats(non_body)
        episodes.append(Episode(limb, start / fps, end / fps, tuple(body), data=extra))
    else:
        tally.dropped_non_body_episodes = 1
    letters_used = convention == Z.LETTERS
    c.meta.update({"program_version": None, "version_origin": "none (sorted metadata states none)",
                   "template": Z.NEW if template == Z.NEW else ("letters" if letters_used else "numbered"),
                   "zone_names": "letters" if letters_used else "numbers", "template_evidence": evidence,
                   "convention": convention, "convention_reason": why, "fps_origin": origin, "frames": None,
                   **tally.as_meta()})  # fmt: skip
    return Coding(episodes, fps=fps, format="tinytouch-sorted", files=(str(path),), meta=c.meta), set()
