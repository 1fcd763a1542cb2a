"""OpenSim MOT / STO: read marker or keypoint positions when the file holds them.

Layout: free header lines up to `endheader`, then a row of column names (`time` first) and numeric rows,
tab-, comma- or space-separated. Positions are recognised as column triplets `<name>_x/_y/_z` (or `.x`,
`:X`, ` X`) and mapped with the marker map. OpenSim's usual MOT/STO hold joint angles, generalized
coordinates or forces, which are not keypoints: those files are refused with a message saying so.
Units: the header's `Units are S.I. units` means metres; otherwise the `units` option or a size guess.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.io.common import orient, read_text, resolve_fps, session3d
from egosim.io.markers import map_named_points
from egosim.io.table import parse_rows, sniff_delimiter, split
from egosim.io.units import guess_unit, unit_scale
from egosim.session import Session

_AXIS_SUFFIX = re.compile(r"^(?P<name>.+?)[_.: ](?P<axis>[xyzXYZ])$")


def position_triplets(columns: list[str]) -> list[tuple[str, tuple[int, int, int]]]:
    """[(name, (ix, iy, iz))] for every name that has x, y and z columns."""
    found: dict[str, dict[str, int]] = {}
    order: list[str] = []
    for i, col in enumerate(columns):
        m = _AXIS_SUFFIX.match(col.strip())
        if m:
            name = m.group("name")
            if name not in found:
                found[name] = {}
                order.append(name)
            found[name].setdefault(m.group("axis").lower(), i)
    return [(n, (found[n]["x"], found[n]["y"], found[n]["z"])) for n in order if len(found[n]) == 3]


def read_mot(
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
    end = next((i for i, line in enumerate(lines[:200]) if line.strip().strip(",\t").lower() == "endheader"), None)
    if end is None:
        raise InputError(f"{name}: no 'endheader' line, so this is not an OpenSim MOT/STO file; check --format")
    header = "\n".join(lines[:end]).lower()
    body = [line for line in lines[end + 1 :] if line.strip().strip(",\t")]
    if not body:
        raise InputError(f"{name}: the MOT/STO has a header but no column names or data")
    delim = sniff_delimiter(body[:5])
    columns = split(body[0], delim)
    while columns and not columns[-1]:
        columns.pop()
    triplets = position_triplets(columns)
    if not triplets:
        shown = ", ".join(c for c in columns[1:6] if c)
        if any(c.endswith(("_moment", "_force")) for c in columns):
            kind = "forces / moments"
        elif "coordinates" in header or "indegrees" in header:
            kind = "joint angles / generalized coordinates"
        else:
            kind = "non-positional data"
        raise InputError(
            f"{name} holds {kind} ({shown}, ...), not keypoint or marker positions; "
            "import the marker TRC/C3D of the same trial instead"
        )
    data = parse_rows(body[1:], delim, len(columns), name)
    points = np.stack([data[:, list(cols)] for _, cols in triplets], axis=1)
    notes: list[str] = []
    unit = units or ("m" if "s.i. units" in header else None) or guess_unit(points)
    positions, confidence, used = map_named_points(
        [n for n, _ in triplets], points * unit_scale(unit), None, marker_map
    )
    notes.append(f"{len(used)} keypoints mapped from {len(triplets)} position columns (units {unit})")
    positions = orient(positions, up_axis, "y", notes=notes)
    time_col = next((i for i, c in enumerate(columns) if c.lower() in ("time", "times", "t")), None)
    times = data[:, time_col] if time_col is not None else None
    rate = resolve_fps(fps, None, times)
    return session3d(
        positions,
        confidence,
        fps=rate,
        fmt="mot",
        path=path,
        notes=notes,
        timestamps=times,
        options={"units": unit, "up_axis": up_axis},
    )
