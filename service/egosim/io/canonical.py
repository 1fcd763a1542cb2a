"""The canonical files: 3D sessions via `egosim.session` (save_session / load_session), and the 2D form.

2D canonical `.npz` ("egosim session2d v1"): `pixels` (C, T, K, 2) float64, `confidence` (C, T, K) float32,
`names` (K,), `camera_names` (C,), `meta` (JSON: format tag, fps, source_format, subject, provenance, notes).
A calibration attached to a 2D session is not stored (triangulation takes it from --calibration).
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.session import Session2D, Subject

FORMAT_TAG_2D = "egosim-session2d-v1"


def is_canonical_2d(path: str | os.PathLike[str]) -> bool:
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
    except (zipfile.BadZipFile, OSError):
        return False
    return "pixels.npy" in names and "meta.npy" in names


def save_session2d(session: Session2D, path: str | os.PathLike[str]) -> None:
    path = Path(path)
    meta = {
        "format": FORMAT_TAG_2D,
        "fps": session.fps,
        "source_format": session.source_format,
        "subject": session.subject.__dict__,
        "provenance": session.provenance,
        "notes": session.notes,
    }
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez_compressed(
            fh,
            pixels=session.pixels,
            confidence=session.confidence,
            names=np.array(session.names),
            camera_names=np.array(session.camera_names),
            meta=np.array(json.dumps(meta)),
        )
    os.replace(tmp, path)


def load_session2d(path: str | os.PathLike[str]) -> Session2D:
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("format") != FORMAT_TAG_2D:
                raise InputError(f"{path}: not an egosim 2D session file (format tag {meta.get('format')!r})")
            return Session2D(
                pixels=data["pixels"],
                confidence=data["confidence"],
                fps=float(meta["fps"]),
                camera_names=tuple(str(n) for n in data["camera_names"]),
                names=tuple(str(n) for n in data["names"]),
                source_format=meta.get("source_format", "egosim"),
                subject=Subject(**meta.get("subject", {})),
                provenance=meta.get("provenance", {}),
                notes=meta.get("notes", []),
            )
    except InputError:
        raise
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise InputError(
            f"{path}: cannot read the egosim 2D session file ({exc}); re-create it with egosim import"
        ) from exc
