"""Episodes → TinyTouch's current (v7.x) export, so an expert can open detections in TinyTouch, correct them
and send the file back (``read_coding(..., source="reviewed")``).

Layout as TinyTouch 7 writes it (touch-coding.md §2.3): one row per frame ``0 … n_frames − 1``,
``Frame,Time_ms,{LH,LL,RH,RL}_{X,Y,Onset,Zones},Parameter_1..3,{limb}_Parameter_1..3,Note``; zones are v ≥ 6.2
default-template letters as JSON per-click lists; X/Y are each zone's mask centroid on the side the ≥ 6.2
diagram draws it. A ``<video>_metadata.json`` sidecar carries the frame rate and a 7.x program version, so
the reader applies the ≥ 6.2 convention.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

from egosim import __version__
from egosim.annotation.episodes import TOUCH, Coding
from egosim.bodymap import LIMBS
from egosim.coding import zones as Z
from egosim.coding._common import without_repeats
from egosim.errors import InputError

PROGRAM_VERSION = f"7.8.0 (egosim {__version__})"
_RAW = {"LH": "LH", "RH": "RH", "LF": "LL", "RF": "RL"}
_COLUMN_LIMBS = ("LH", "LL", "RH", "RL")
HEADER = [
    "Frame", "Time_ms",
    *(f"{limb}_{field}" for limb in _COLUMN_LIMBS for field in ("X", "Y", "Onset", "Zones")),
    "Parameter_1", "Parameter_2", "Parameter_3",
    *(f"{limb}_Parameter_{i}" for limb in _COLUMN_LIMBS for i in (1, 2, 3)),
    "Note",
]  # fmt: skip


def video_of(path: Path) -> str:
    return path.name[: -len("_export.csv")] if path.name.endswith("_export.csv") else path.stem


def _frames_of(e, fps: float, last: int, limb: str) -> tuple[int, int]:
    on, off = round(e.onset_s * fps), round(e.offset_s * fps)
    if on < 0 or off > last:
        raise InputError(f"a {limb} episode ({e.onset_s:.3f}–{e.offset_s:.3f} s) lies outside the video's frames "
                         f"0–{last} at {fps:g} fps; pass the recording's n_frames and fps")  # fmt: skip
    return on, off


def write_tinytouch(coding: Coding, path: str | Path, *, fps: float, n_frames: int) -> dict[str, Any]:
    """Write `coding`'s touch episodes as ``path`` (name it ``<video>_export.csv``) plus the sidecar beside it.

    Each episode becomes an ON row at its onset frame (first location), one ON row per further path point on
    the following frames (packed as extra clicks into the ON row when the episode has too few frames), and an
    OFF row at its offset frame (last location). An episode that ends on the last frame keeps its OFF there;
    one of zero frames there is an ON alone (TinyTouch runs it to the end). Elsewhere a zero-frame episode is
    stretched to one frame (TinyTouch keeps one Onset per frame and limb). The ear (16) has no letter of its
    own since v6.2 and is written as the face (W/X). Returns what was written and what could not be."""
    path = Path(path)
    if not fps or fps <= 0:
        raise InputError(f"write_tinytouch needs a positive fps, not {fps!r}")
    if n_frames < 1:
        raise InputError(f"write_tinytouch needs n_frames ≥ 1, not {n_frames!r}")
    last = n_frames - 1
    cells: dict[tuple[str, int], tuple[str, list[str]]] = {}
    report = {"episodes": 0, "skipped_hand_regard": 0, "ear_written_as_face": 0, "stretched_to_one_frame": 0}
    for limb in LIMBS:
        previous_end = -1
        for e in sorted((e for e in coding.episodes if e.limb == limb), key=lambda e: e.onset_s):
            if e.kind != TOUCH:
                report["skipped_hand_regard"] += 1
                continue
            on, off = _frames_of(e, fps, last, limb)
            if off == on and on < last:
                off += 1
                report["stretched_to_one_frame"] += 1
            if on <= previous_end:
                raise InputError(f"{limb} episodes overlap or touch at {e.onset_s:.3f} s (frame {on}); TinyTouch keeps "
                                 f"one ON/OFF per frame and limb: merge them or drop one")  # fmt: skip
            previous_end = off
            report["episodes"] += 1
            report["ear_written_as_face"] += sum(x[:-1] == "16" for x in e.locations)
            locs = without_repeats(e.locations)
            raw = _RAW[limb]
            if off == on:  # zero frames on the last frame: an open ON
                cells[(raw, on)] = ("ON", locs)
                continue
            middle = locs[1:-1]
            spare = max(0, len(middle) - (off - on - 1))  # path points that do not get a frame of their own
            cells[(raw, on)] = ("ON", [locs[0], *middle[:spare]])
            for i, loc in enumerate(middle[spare:]):
                cells[(raw, on + 1 + i)] = ("ON", [loc])
            cells[(raw, off)] = ("OFF", [locs[-1]])
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(HEADER)
        for frame in range(n_frames):
            row: list[Any] = [frame, repr(round(frame * 1000.0 / fps, 3))]
            for raw in _COLUMN_LIMBS:
                onset, locs = cells.get((raw, frame), ("", []))
                points = [Z.centroid_of(x) for x in locs]
                row += [",".join(str(p[0]) for p in points), ",".join(str(p[1]) for p in points), onset,
                        json.dumps([[Z.letter_of(x)] for x in locs])]  # fmt: skip
            row += [""] * (3 + 12 + 1)
            w.writerow(row)
    sidecar = path.with_name(f"{video_of(path)}_metadata.json")
    sidecar.write_text(json.dumps({
        "Program Version": PROGRAM_VERSION,
        "Video Name": video_of(path),
        "Labeling Mode": "Normal",
        "Frame Rate": float(fps),
        "Zones Covered With Clothes": None,
        "Param Labels": {"Parameter_1": "Parameter 1", "Parameter_2": "Parameter 2", "Parameter_3": "Parameter 3"},
        "Limb Param Labels": {f"XX_Parameter_{i}": f"Limb Parameter {i}" for i in (1, 2, 3)},
        "Total Labeling Time (hours)": 0.0,
    }, indent=2) + "\n", encoding="utf-8")  # fmt: skip
    return {"export": str(path), "metadata": str(sidecar), **report}
