"""Which importer reads a path: decided from content first (magic bytes, first lines), then the extension."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

from egosim.errors import InputError, UnsupportedFormatError

FORMATS: tuple[str, ...] = ("egosim", "openpose", "coco", "csv", "npz", "npy", "trc", "mot", "c3d", "bvh", "nwb",
                            "vasc", "mediapipe")  # fmt: skip
_BY_EXTENSION = {".trc": "trc", ".mot": "mot", ".sto": "mot", ".c3d": "c3d", ".bvh": "bvh", ".nwb": "nwb",
                 ".npy": "npy", ".npz": "npz", ".csv": "csv", ".tsv": "csv", ".txt": "csv", ".json": "coco"}  # fmt: skip
_HDF5 = b"\x89HDF\r\n\x1a\n"


def detect_format(path: str | os.PathLike[str]) -> str:
    """The format name (one of FORMATS) of a file or folder; UnsupportedFormatError when it cannot be told."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file or folder")
    if p.is_dir():
        if any(q.suffix.lower() == ".json" for q in _walk(p, depth=2)):
            return "openpose"
        raise UnsupportedFormatError(f"{p} is a folder without OpenPose JSON files; pass a file or an OpenPose folder")
    try:
        with open(p, "rb") as fh:
            head = fh.read(4096)
    except OSError as exc:
        raise InputError(f"cannot read {p}: {exc.strerror or exc}") from exc
    if not head:
        raise InputError(f"{p.name} is empty: nothing to import")
    if head.startswith(b"PK\x03\x04"):
        return _zip_kind(p)
    if head.startswith(b"\x93NUMPY"):
        return "npy"
    if head.startswith(_HDF5):
        return "nwb"
    ext = p.suffix.lower()
    if len(head) >= 2 and head[1] == 0x50 and (ext == ".c3d" or b"\x00" in head[:512]):
        return "c3d"
    if b"\x00" in head:
        raise UnsupportedFormatError(
            f"{p.name} is binary data of no known keypoint format; pass --format one of {', '.join(FORMATS)}"
        )
    text = head.decode("utf-8", errors="replace").lstrip("\ufeff \t\r\n")
    first = text.split("\n", 1)[0].strip().lower()
    if first.startswith("hierarchy"):
        return "bvh"
    if first.startswith("pathfiletype"):
        return "trc"
    if any(line.strip().strip(",\t").lower() == "endheader" for line in text.splitlines()[:60]):
        return "mot"
    if text[:1] in "{[":
        return _json_kind(p)
    if ext in _BY_EXTENSION and ext not in (".npy", ".npz", ".nwb", ".c3d"):
        return _BY_EXTENSION[ext]
    if "," in first or "\t" in first:
        return "csv"
    raise UnsupportedFormatError(f"cannot tell the format of {p.name}; pass --format one of {', '.join(FORMATS)}")


def _walk(folder: Path, depth: int):
    try:
        for q in folder.iterdir():
            yield q
            if depth > 1 and q.is_dir():
                yield from _walk(q, depth - 1)
    except OSError:
        return


def _zip_kind(p: Path) -> str:
    try:
        with zipfile.ZipFile(p) as zf:
            names = set(zf.namelist())
    except (zipfile.BadZipFile, OSError) as exc:
        raise InputError(f"{p.name}: damaged zip/.npz archive ({exc})") from exc
    if "meta.npy" in names and ("positions.npy" in names or "pixels.npy" in names):
        return "egosim"
    if "keypoints_array.npy" in names:
        return "vasc"
    return "npz"


def _json_kind(p: Path) -> str:
    from egosim.io.coco import is_coco, load_json

    doc = load_json(p)
    if isinstance(doc, dict) and isinstance(doc.get("people"), list):
        return "openpose"
    if is_coco(doc):
        return "coco"
    raise UnsupportedFormatError(f"{p.name}: JSON that is neither COCO keypoints nor OpenPose; pass --format")
