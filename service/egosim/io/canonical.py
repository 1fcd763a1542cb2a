"""The canonical files: 3D sessions via `egosim.session` (save_session / load_session), and the 2D form.

2D canonical `.npz` ("egosim session2d v1"): `pixels` (C, T, K, 2) float64, `confidence` (C, T, K) float32,
`names` (K,), `camera_names` (C,), `meta` (JSON: format tag, fps, source_format, subject, provenance, notes), and
`timestamps` (C, T) float64 seconds when the session has its own (a video's presentation times).
A calibration attached to a 2D session is not stored (triangulation takes it from --calibration).
"""

from __future__ import annotations

import os
import zipfile

import numpy as np

from egosim.session import Session2D, Subject, read_npz, refuse_infinite, session_meta, write_npz

FORMAT_TAG_2D = "egosim-session2d-v1"


def is_canonical_2d(path: str | os.PathLike[str]) -> bool:
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
    except (zipfile.BadZipFile, OSError):
        return False
    return "pixels.npy" in names and "meta.npy" in names


def save_session2d(session: Session2D, path: str | os.PathLike[str]) -> None:
    extra = {} if session.timestamps is None else {"timestamps": session.timestamps}
    write_npz(
        path,
        session_meta(session, FORMAT_TAG_2D),
        pixels=session.pixels,
        confidence=session.confidence,
        names=np.array(session.names),
        camera_names=np.array(session.camera_names),
        **extra,
    )


def load_session2d(path: str | os.PathLike[str]) -> Session2D:
    def build(data, meta) -> Session2D:
        refuse_infinite(data["pixels"], "pixel coordinates")
        refuse_infinite(data["confidence"], "confidence values")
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
            timestamps=data["timestamps"] if "timestamps" in data.files else None,
        )

    return read_npz(path, FORMAT_TAG_2D, build)
