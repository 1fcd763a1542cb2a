"""C3D motion-capture files (read with ezc3d).

ezc3d runs in a child process (`egosim.io.c3d_child`): it can crash or hang on damaged files.
Points are `data.points` (4, markers, frames), labels `POINT:LABELS` (continued in `LABELS2`, ... when over
255), rate `POINT:RATE`, units `POINT:UNITS` (a single string, or a per-point list as Optotrak writes: the
first entry is used when they agree). Points with a negative residual are invalid (NaN). Labels drop a
`Subject:` prefix and are mapped with the marker map. Up axis: `up_axis` option, else detected from the
body, else z (the lab convention of C3D systems). A C3D with zero points (analog-only) holds no keypoints.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.io.common import check_frames, orient, resolve_fps, session3d
from egosim.io.markers import map_named_points, pelvis_up
from egosim.io.trc import _note_mapping
from egosim.io.units import guess_unit, unit_scale
from egosim.session import Session

#: Seconds the ezc3d child may take before the file is declared unreadable.
CHILD_TIMEOUT_S = 120.0


def check_header(head: bytes, size: int, name: str) -> None:
    """Cheap sanity checks of the 512-byte C3D header, so junk never reaches ezc3d."""
    if len(head) < 512 or head[1] != 0x50 or head[0] < 2:
        raise InputError(f"{name}: not a C3D file (bad header); check --format")
    n_points, first, last, data_start = (struct.unpack_from("<H", head, off)[0] for off in (2, 6, 8, 16))
    if (head[0] - 1) * 512 >= size or not 2 <= data_start or (data_start - 1) * 512 > size:
        raise InputError(f"{name}: the C3D header points past the end of the file; the file is truncated")
    if last and first and last < first:
        raise InputError(
            f"{name}: the C3D header has last frame {last} before first frame {first}; the file is damaged"
        )


def _extract(path: Path) -> tuple[np.ndarray, np.ndarray, dict]:
    with tempfile.TemporaryDirectory(prefix="egosim-c3d-") as tmp:
        out = Path(tmp) / "points.npz"
        try:
            proc = subprocess.run([sys.executable, "-m", "egosim.io.c3d_child", str(path), str(out)],
                                  capture_output=True, text=True, timeout=CHILD_TIMEOUT_S)  # fmt: skip
        except subprocess.TimeoutExpired:
            raise InputError(
                f"{path.name}: ezc3d did not finish reading this C3D in {CHILD_TIMEOUT_S:g} s; "
                "the file is probably damaged"
            ) from None
        if proc.returncode != 0 or not out.exists():
            why = (proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"])[-1][:120]
            raise InputError(f"{path.name}: ezc3d cannot read this C3D ({why}); the file may be truncated or damaged")
        with np.load(out, allow_pickle=False) as data:
            return data["points"], data["residuals"], json.loads(str(data["meta"]))


def read_c3d(
    path: str | os.PathLike[str],
    fps: float | None = None,
    *,
    units: str | None = None,
    up_axis: str | None = None,
    marker_map=None,
    **_: object,
) -> Session:
    path = Path(path)
    name = path.name
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(512)
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from exc
    check_header(head, size, name)
    points, residuals, meta = _extract(path)
    if points.ndim != 3 or points.shape[1] == 0:
        raise InputError(f"{name} holds no 3D markers (0 points, {meta['analogs']} analog channels): nothing to import")
    check_frames(points.shape[2], name)
    labels = meta["labels"][: points.shape[1]]
    labels += [f"point_{i}" for i in range(len(labels), points.shape[1])]
    xyz = np.transpose(points[:3], (2, 1, 0)).copy()  # (T, M, 3)
    if residuals.shape == (1, points.shape[1], points.shape[2]):
        xyz[residuals[0].T < 0] = np.nan
    xyz[(xyz == 0).all(axis=-1)] = np.nan  # some writers store gaps as exact zeros
    notes: list[str] = []
    unit = units or _unit(meta["units"], notes) or guess_unit(xyz)
    xyz = xyz * unit_scale(unit)
    positions, confidence, used = map_named_points(labels, xyz, None, marker_map)
    _note_mapping(notes, labels, used)
    positions = orient(positions, up_axis, "z", notes=notes, hint=pelvis_up(labels, xyz))
    rate = resolve_fps(fps, meta["rate"] or None)
    return session3d(
        positions, confidence, fps=rate, fmt="c3d", path=path, notes=notes, options={"units": unit, "up_axis": up_axis}
    )


def _unit(value, notes: list[str]) -> str | None:
    values = [str(v).strip() for v in (value if isinstance(value, list | tuple) else [value]) if str(v).strip()]
    if not values:
        return None
    if len(set(values)) > 1:
        notes.append(f"POINT:UNITS lists several units ({', '.join(sorted(set(values)))}); using {values[0]}")
    return values[0]
