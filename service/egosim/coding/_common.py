"""Pieces every coding reader shares: reading a file's text, the frame rate decision, ON/OFF pairing."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from egosim.annotation.episodes import Episode
from egosim.errors import InputError

#: TinyTouch rounds the video's rate to 0.1 fps, so a caller's 29.97 and a file's 30.0 are the same rate.
FPS_TOLERANCE = 0.051


@dataclass
class Options:
    """What the caller said about the files (None: let the files decide)."""

    fps: float | None = None
    template: str | None = None
    convention: str | None = None
    #: video name → metadata sidecar passed among the files
    sidecars: dict[str, Path] = field(default_factory=dict)


def read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise InputError(f"{path} is a folder; pass the coding files in it") from None
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}; check the path and its permissions") from None
    if not data.strip():
        raise InputError(f"{path} is empty; pass a coding file (TinyTouch export or per-limb CSV, Datavyu CSV, plain CSV)")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:  # TinyTouch on Windows may write notes in the ANSI code page
        return data.decode("latin-1")


def decide_fps(path: Path, stated: Sequence[tuple[float, str]], options: Options, *, required: bool = True) -> tuple[float | None, str]:
    """The file's frame rate and where it came from. `stated`: (rate, origin) the file and its sidecars give;
    they must agree with each other and with the caller's --fps."""
    rates = [(float(r), o) for r, o in stated if r is not None and r > 0]
    for rate, origin in rates[1:]:
        if abs(rate - rates[0][0]) > FPS_TOLERANCE:
            raise InputError(f"{path.name}: conflicting frame rates, {rates[0][0]:g} fps ({rates[0][1]}) and "
                             f"{rate:g} fps ({origin}); fix or remove the wrong sidecar")  # fmt: skip
    if rates:
        rate, origin = rates[0]
        if options.fps is not None and abs(options.fps - rate) > FPS_TOLERANCE:
            raise InputError(f"{path.name}: the file says {rate:g} fps ({origin}) but --fps {options.fps:g} was "
                             f"given; drop --fps or fix the file")  # fmt: skip
        return rate, origin
    if options.fps is not None:
        if not options.fps > 0:
            raise InputError(f"--fps must be positive, not {options.fps:g}")
        return float(options.fps), "given (--fps)"
    if required:
        raise InputError(f"{path.name} states no frame rate and its times are frames: pass --fps (TinyTouch's "
                         f"videos are usually 25)")  # fmt: skip
    return None, "none (times are in seconds)"


def parse_frame(text: str, path: Path, line: int) -> int:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{path.name} line {line}: frame {text!r} is not a number; is this a TinyTouch file?") from None
    if value < 0 or value != int(value):
        raise InputError(f"{path.name} line {line}: frame {text!r} is not a frame number (0, 1, 2, …)")
    return int(value)


def without_repeats(items: Iterable[str]) -> list[str]:
    """Consecutive duplicates dropped: a path is the order the limb reached locations."""
    out: list[str] = []
    for item in items:
        if not out or out[-1] != item:
            out.append(item)
    return out


@dataclass
class Row:
    """One annotated frame of one limb: its Onset and the zones clicked (decoded: location or None = non-body)."""

    frame: int
    onset: str  # "ON" | "OFF" | ""
    zones: list[tuple[str, str | None]]  # (raw name, canonical location or None)
    line: int
    extra: dict[str, Any] = field(default_factory=dict)  # look, parameters … of this row


@dataclass
class Tally:
    """What pairing and filtering left out, per file (meta counts)."""

    dropped_non_body_episodes: int = 0
    non_body_points_removed: int = 0
    unpaired_off_rows: int = 0
    open_at_end: int = 0
    zones_without_onset: int = 0
    duplicate_rows: int = 0

    def as_meta(self) -> dict[str, int]:
        return dict(vars(self))


def pair_rows(limb: str, rows: list[Row], last_frame: int, fps: float, tally: Tally) -> list[Episode]:
    """TinyTouch's pairing (touch-coding.md §2.1): per limb in frame order an ON opens an episode, further ONs
    add path points, OFF closes it (its zones are the last path points), duration = OFF − ON frames; an OFF
    with no open episode is ignored and an episode still open at the end runs to the last frame."""
    seen: set[tuple] = set()
    unique: list[Row] = []
    for row in sorted(rows, key=lambda r: r.frame):  # stable: same-frame rows keep the file's order
        key = (row.frame, row.onset, tuple(raw for raw, _ in row.zones))
        if key in seen:
            tally.duplicate_rows += 1
            continue
        seen.add(key)
        unique.append(row)

    episodes: list[Episode] = []
    current: dict[str, Any] | None = None

    def close(end: int, open_at_end: bool = False) -> None:
        assert current is not None
        body = without_repeats(loc for _, loc in current["zones"] if loc is not None)
        non_body = [raw for raw, loc in current["zones"] if loc is None]
        if not body:
            tally.dropped_non_body_episodes += 1
            return
        tally.non_body_points_removed += len(non_body)
        data: dict[str, Any] = {"onset_frame": current["start"], "offset_frame": end, "onset_count": current["onsets"]}
        data.update(current["extra"])
        if non_body:
            data["non_body"] = without_repeats(non_body)
        if open_at_end:
            data["open_at_end"] = True
            tally.open_at_end += 1
        episodes.append(Episode(limb, current["start"] / fps, end / fps, tuple(body), data=data))

    def note(extra: dict[str, Any]) -> None:
        """The first row's look; parameters switched on any row of the episode (TinyTouch's limb toggles)."""
        for key, value in extra.items():
            if key == "parameters":
                current["extra"].setdefault("parameters", {}).update(value)
            else:
                current["extra"].setdefault(key, value)

    for row in unique:
        if row.onset == "ON":
            if current is None:
                current = {"start": row.frame, "zones": [], "onsets": 0, "extra": {}}
            current["onsets"] += 1
            current["zones"].extend(row.zones)
            note(row.extra)
        elif row.onset == "OFF":
            if current is None:
                tally.unpaired_off_rows += 1
                continue
            current["zones"].extend(row.zones)
            note(row.extra)
            close(row.frame)
            current = None
        elif row.zones:
            tally.zones_without_onset += 1  # TinyTouch's pairing reads only ON/OFF rows
    if current is not None:
        close(max(last_frame, current["start"]), open_at_end=True)
    return episodes


def first_last(values: Iterable[int]) -> tuple[int, int] | None:
    items = list(values)
    return (min(items), max(items)) if items else None
