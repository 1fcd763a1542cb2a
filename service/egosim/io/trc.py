"""TRC (OpenSim / Pose2Sim / Cortex marker trajectories): reader and writer.

Layout: line 1 `PathFileType 4 (X/Y/Z) name`; lines 2-3 a key row (`DataRate CameraRate NumFrames NumMarkers
Units ...`) and its values; line 4 `Frame# Time M1 _ _ M2 ...`; line 5 `X1 Y1 Z1 ...`; then one row per frame.
Tab-separated by OpenSim, comma-separated when re-saved by a spreadsheet (blank comma rows are skipped).
Units come from the `Units` field (mm/cm/m; guessed from the body size when absent). The up axis is the
`up_axis` option, else detected from the body (trunk/legs clearly vertical), else Y (OpenSim's convention).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.io.common import orient, read_text, resolve_fps, session3d
from egosim.io.markers import map_named_points, pelvis_up
from egosim.io.table import parse_rows, sniff_delimiter, split
from egosim.io.units import guess_unit, unit_scale
from egosim.session import Session


def read_trc(
    path: str | os.PathLike[str],
    fps: float | None = None,
    *,
    units: str | None = None,
    up_axis: str | None = None,
    marker_map=None,
    **_: object,
) -> Session:
    name = Path(path).name
    lines = read_text(path).splitlines()
    if len(lines) < 6 or not lines[0].strip().lower().startswith("pathfiletype"):
        raise InputError(f"{name}: not a TRC file (the first line must start with PathFileType); check --format")
    delim = sniff_delimiter(lines[:5])
    keys, values = split(lines[1], delim), split(lines[2], delim)
    header = {k.lower(): v for k, v in zip(keys, values, strict=False) if k}
    labels = split(lines[3], delim)
    if len(labels) < 3 or not labels[0].lower().startswith("frame"):
        raise InputError(f"{name}: line 4 must be 'Frame# Time marker names...'; the TRC header is damaged")
    markers = [m for m in labels[2:] if m]
    if not markers:
        raise InputError(f"{name}: the TRC names no markers")
    start = 5 if len(lines) > 4 and _is_axis_row(split(lines[4], delim)) else 4
    data = parse_rows(lines[start:], delim, 2 + 3 * len(markers), name)
    points = data[:, 2:].reshape(len(data), len(markers), 3)
    notes: list[str] = []
    unit = units or header.get("units") or guess_unit(points)
    if not (units or header.get("units")):
        notes.append(f"TRC names no units: {unit} guessed from the body size")
    points = points * unit_scale(unit)
    positions, confidence, used = map_named_points(markers, points, None, marker_map)
    _note_mapping(notes, markers, used)
    positions = orient(positions, up_axis, "y", notes=notes, hint=pelvis_up(markers, points))
    rate = resolve_fps(fps, _number(header.get("datarate")), data[:, 1])
    return session3d(
        positions,
        confidence,
        fps=rate,
        fmt="trc",
        path=path,
        notes=notes,
        timestamps=data[:, 1],
        options={"units": unit, "up_axis": up_axis},
    )


def _is_axis_row(fields: list[str]) -> bool:
    return any(f[:1].upper() in "XYZ" and f[1:].isdigit() for f in fields if f)


def _number(text: str | None) -> float | None:
    try:
        return float(text) if text not in (None, "") else None
    except ValueError:
        return None


def _note_mapping(notes: list[str], markers: list[str], used: dict[str, list[str]]) -> None:
    consumed = {m for ms in used.values() for m in ms}
    unmapped = [m for m in markers if m not in consumed]
    notes.append(
        f"{len(used)} keypoints mapped from {len(markers)} markers"
        + (f"; unmapped: {', '.join(unmapped[:12])}{' ...' if len(unmapped) > 12 else ''}" if unmapped else "")
    )


def write_trc(session: Session, path: str | os.PathLike[str]) -> None:
    """TRC with canonical names, metres, z up (tab-separated, NaN as empty cells)."""
    if not hasattr(session, "positions"):
        raise InputError("TRC holds 3D markers: triangulate the 2D session first, or write a .npz instead")
    path = Path(path)
    t, k = session.n_frames, session.n_keypoints
    head = [
        "\t".join(["PathFileType", "4", "(X/Y/Z)", path.name]),
        "\t".join(
            [
                "DataRate",
                "CameraRate",
                "NumFrames",
                "NumMarkers",
                "Units",
                "OrigDataRate",
                "OrigDataStartFrame",
                "OrigNumFrames",
            ]
        ),  # fmt: skip
        "\t".join(
            [f"{session.fps:.12g}", f"{session.fps:.12g}", str(t), str(k), "m", f"{session.fps:.12g}", "1", str(t)]
        ),
        "\t".join(["Frame#", "Time"] + [f"{n}\t\t" for n in session.names]).rstrip("\t"),
        "\t".join(["", ""] + [f"X{i}\tY{i}\tZ{i}" for i in range(1, k + 1)]),
        "",
    ]
    table = np.column_stack([np.arange(1, t + 1), session.timestamps, session.positions.reshape(t, k * 3)])
    # repr of a float round-trips exactly; NaN (the only repr containing "nan") becomes an empty cell
    rows = [str(int(r[0])) + "\t" + "\t".join(map(repr, r[1:])).replace("nan", "") for r in table.tolist()]
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("\n".join(head + rows) + "\n", encoding="utf-8")
    os.replace(tmp, path)
