"""CSV / TSV keypoint tables.

The egosim layout (what `docs/formats.md` documents and `write_csv` writes): one header row, one row per frame.
- optional `frame` column (ignored) and `time` column (seconds; also `t`, `timestamp`, `time_s`);
- per keypoint `<name>_x, <name>_y[, <name>_z][, <name>_c]` (separator `_`, `.`, `:` or space; confidence
  suffix `c`, `conf`, `confidence`, `score`, `likelihood` or `visibility`);
- names: BODY_25 names, the names of a `skeleton` option (e.g. `mediapipe33`: `left_shoulder`, ...), numbers
  `0..K-1` in a skeleton's order, or anything the marker map resolves (`right_knee`, `RKNE`, ...);
- with `_z` columns the table is 3D (units: `units` option, else guessed from the size; up axis: `up_axis`,
  else detected from the body, else z, except MediaPipe world landmarks which are y-down); without, it is 2D
  pixels of one camera. Empty cells and NaN are gaps.
Also read: Vicon Nexus "Trajectories" exports (rate line, `Subject:Marker` row, `Frame,Sub Frame,X,Y,Z` row,
units row) and DeepLabCut CSVs (`scorer` / `bodyparts` / `coords` header rows).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.io.common import DEFAULT_VIDEO_FPS, orient, read_text, resolve_fps, session2d, session3d
from egosim.io.markers import map_named_points, pelvis_up
from egosim.io.skeletons import get_skeleton, map_to_body25, skeleton_for_count
from egosim.io.table import parse_rows, sniff_delimiter, split
from egosim.io.units import guess_unit, unit_scale
from egosim.session import Session, Session2D

_COLUMN = re.compile(r"^(?P<name>.+?)[_.: ](?P<field>x|y|z|c|conf|confidence|score|likelihood|visibility)$", re.I)
_TIME = ("time", "t", "timestamp", "time_s", "times", "seconds")


def read_csv(
    path: str | os.PathLike[str],
    fps: float | None = None,
    *,
    units: str | None = None,
    up_axis: str | None = None,
    marker_map=None,
    skeleton: str | None = None,
    **_: object,
) -> Session | Session2D:
    name = Path(path).name
    lines = read_text(path).splitlines()
    first = lines[0].strip().strip(",;\t").lower()
    if first == "trajectories":
        return _read_vicon(path, lines, fps, units, up_axis, marker_map)
    if first.startswith("scorer"):
        return _read_dlc(path, lines, fps, marker_map)
    if lines[0].lstrip().startswith("#"):  # a commented header row (OpenSim body kinematics CSV)
        lines[0] = lines[0].lstrip()[1:]
    lines = [line for line in lines if line.strip().strip(",;\t")]
    delim = sniff_delimiter(lines[:5]) or None
    columns = split(lines[0], delim)
    points: dict[str, dict[str, int]] = {}
    order: list[str] = []
    time_col = None
    for i, col in enumerate(columns):
        if col.lower() in _TIME and time_col is None:
            time_col = i
            continue
        m = _COLUMN.match(col)
        if m:
            field = m.group("field").lower()
            field = field if field in "xyz" else "c"
            key = m.group("name").strip()
            if key not in points:
                points[key] = {}
                order.append(key)
            points[key].setdefault(field, i)
    complete = [n for n in order if "x" in points[n] and "y" in points[n]]
    if not complete:
        raise InputError(
            f"{name}: no keypoint columns found; the CSV needs columns like Nose_x, Nose_y[, Nose_z][, Nose_c] "
            "(see docs/formats.md)"
        )
    if any(c.lower() == "time_ms" for c in columns) and any(c.lower().endswith("_onset") for c in columns):
        raise InputError(
            f"{name} is a TinyTouch touch-coding export (touch zones per frame), not keypoints; "
            "it cannot be imported as a session"
        )
    dims = 3 if all("z" in points[n] for n in complete) else 2
    needed = [i for n in complete for i in points[n].values()] + ([time_col] if time_col is not None else [])
    data = parse_rows(lines[1:], delim, len(columns), name, usecols=needed)
    del lines  # the text, as str objects, is as large as the file: not kept while the arrays are built (#19)
    values = np.stack([data[:, [points[n][a] for a in "xyz"[:dims]]] for n in complete], axis=1)
    conf = np.stack([data[:, points[n]["c"]] if "c" in points[n] else np.ones(len(data)) for n in complete], axis=1)
    times = data[:, time_col].copy() if time_col is not None else None
    del data
    notes: list[str] = []
    pos, c = _map(complete, values, conf, skeleton, marker_map, notes)
    del values, conf
    if dims == 2:
        rate = resolve_fps(fps, None, times, DEFAULT_VIDEO_FPS, notes)
        return session2d(pos, c, fps=rate, fmt="csv", path=path, notes=notes)
    unit = units or guess_unit(pos)
    if not units:
        notes.append(f"units {unit} guessed from the body size (pass units=m|cm|mm)")
    default_up = "-y" if skeleton is not None and get_skeleton(skeleton).name == "mediapipe33" else "z"
    pos = np.asarray(pos, dtype=np.float64)
    pos *= unit_scale(unit)  # in place: _map's array is this reader's own
    pos = orient(pos, up_axis, default_up, notes=notes)
    rate = resolve_fps(fps, None, times)
    return session3d(
        pos,
        c,
        fps=rate,
        fmt="csv",
        path=path,
        notes=notes,
        timestamps=times,
        options={"units": unit, "up_axis": up_axis, "skeleton": skeleton},
    )


def _map(
    names: list[str], values: np.ndarray, conf: np.ndarray, skeleton: str | None, marker_map, notes: list[str]
) -> tuple[np.ndarray, np.ndarray]:
    if skeleton is not None or all(n.isdigit() for n in names):
        skel = get_skeleton(skeleton) if skeleton is not None else None
        if skel is None:
            skel = skeleton_for_count(max(int(n) for n in names) + 1)
        source = list(skel.names)
        if all(n.isdigit() for n in names):
            names = [source[int(n)] if int(n) < len(source) else n for n in names]
        if not set(names) & set(source):
            raise InputError(f"no column names match skeleton {skel.name} (e.g. {source[0]}_x); check --skeleton")
        full = np.full(values.shape[:1] + (len(source), values.shape[2]), np.nan)
        full_c = np.zeros((values.shape[0], len(source)))
        for j, n in enumerate(names):
            if n in source:
                full[:, source.index(n)] = values[:, j]
                full_c[:, source.index(n)] = conf[:, j]
        notes.append(f"columns read as skeleton {skel.name}")
        return map_to_body25(full, full_c, tuple(source), skel.to_body25)
    pos, c, used = map_named_points(names, values, conf, marker_map)
    if set(used) != set(names) or any(k != v[0] for k, v in used.items()):
        notes.append(f"{len(used)} keypoints mapped from {len(names)} named columns")
    return pos, c


def _read_vicon(path, lines, fps, units, up_axis, marker_map) -> Session:
    name = Path(path).name
    if len(lines) < 6:
        raise InputError(f"{name}: the Vicon Trajectories header is incomplete")
    delim = sniff_delimiter(lines[:5]) or ","
    rate = split(lines[1], delim)[0]
    labels = split(lines[2], delim)
    markers = [(i, lab) for i, lab in enumerate(labels) if lab]
    if not markers:
        raise InputError(f"{name}: the Vicon Trajectories header names no markers")
    unit_row = split(lines[4], delim)
    n_cols = max(i for i, _ in markers) + 3
    data = parse_rows(lines[5:], delim, n_cols, name)
    values = np.stack([data[:, i : i + 3] for i, _ in markers], axis=1)
    notes: list[str] = []
    unit = units or next((u for u in unit_row if u), None) or guess_unit(values)
    pos, c, used = map_named_points([lab for _, lab in markers], values * unit_scale(unit), None, marker_map)
    notes.append(f"Vicon Trajectories CSV: {len(used)} keypoints mapped from {len(markers)} markers ({unit})")
    pos = orient(pos, up_axis, "z", notes=notes, hint=pelvis_up([lab for _, lab in markers], values))
    try:
        file_rate = float(rate)
    except ValueError:
        file_rate = None
    return session3d(
        pos,
        c,
        fps=resolve_fps(fps, file_rate),
        fmt="csv",
        path=path,
        notes=notes,
        options={"units": unit, "up_axis": up_axis},
    )


def _read_dlc(path, lines, fps, marker_map) -> Session2D:
    name = Path(path).name
    delim = sniff_delimiter(lines[:3]) or ","
    header = [split(line, delim) for line in lines[:3]]
    if len(header) < 3 or header[1][0].lower() != "bodyparts" or header[2][0].lower() != "coords":
        raise InputError(f"{name}: a DeepLabCut CSV needs scorer / bodyparts / coords header rows")
    parts: dict[str, dict[str, int]] = {}
    order: list[str] = []
    for i, (part, coord) in enumerate(zip(header[1], header[2], strict=False)):
        if i == 0 or not part:
            continue
        if part not in parts:
            parts[part] = {}
            order.append(part)
        parts[part][coord.lower()] = i
    order = [p for p in order if {"x", "y"} <= set(parts[p])]
    if not order:
        raise InputError(f"{name}: the DeepLabCut CSV has no x/y columns")
    data = parse_rows(lines[3:], delim, len(header[1]), name)
    values = np.stack([data[:, [parts[p]["x"], parts[p]["y"]]] for p in order], axis=1)
    conf = np.stack([data[:, parts[p]["likelihood"]] if "likelihood" in parts[p] else np.ones(len(data))
                     for p in order], axis=1)  # fmt: skip
    pos, c, used = map_named_points(order, values, conf, marker_map)
    notes = [f"DeepLabCut CSV: {len(used)} keypoints from {len(order)} body parts"]
    rate = resolve_fps(fps, None, None, DEFAULT_VIDEO_FPS, notes)
    return session2d(pos, c, fps=rate, fmt="csv", path=path, notes=notes)


def write_csv(session: Session, path: str | os.PathLike[str]) -> None:
    """The egosim CSV layout: frame, time, then <name>_x, _y, _z, _c per keypoint (metres, z up)."""
    cols = ["frame", "time"] + [f"{n}_{a}" for n in session.names for a in ("x", "y", "z", "c")]
    rows = [",".join(cols)]
    for i in range(session.n_frames):
        cells = [str(i), repr(float(session.timestamps[i]))]
        for k in range(session.n_keypoints):
            p = session.positions[i, k]
            cells += ["" if not np.isfinite(v) else repr(float(v)) for v in p]
            cells.append(repr(float(session.confidence[i, k])))
        rows.append(",".join(cells))
    Path(path).write_text("\n".join(rows) + "\n", encoding="utf-8")


__all__ = ["read_csv", "write_csv"]
