"""NumPy keypoint arrays: `.npy` (one array) and generic `.npz` (named arrays).

Array shapes (K keypoints in a skeleton's order: `skeleton` option, else the usual skeleton for K, see
`egosim.io.skeletons.BY_COUNT`):
- (T, K, 2): 2D pixels of one camera; (T, K, 3): 3D x, y, z (or 2D x, y, confidence with `dims=2`);
  (T, K, 4): 3D x, y, z, confidence;
- (T, K*D): the same, flattened per frame (D found from K being a known count, or `dims`);
- (T, P, K, D): P people per frame: one subject is tracked and chosen (`subject` option).
`.npz` keys: the first of `positions keypoints poses joints points landmarks data kps keypoints_3d keypoints_2d`
is the array; optional `confidence` (or `scores`, `conf`, `visibility`, `likelihood`), `fps` (or `frame_rate`,
`framerate`, `rate`), `timestamps` (or `times`, `time`), `names` (or `keypoint_names`, `joint_names`,
`bodyparts`: keypoints are then matched by name). 3D units: `units` option, else guessed from the size; up
axis: `up_axis`, else detected from the body, else z (MediaPipe world landmarks: -y).
The canonical egosim `.npz` (written by `egosim import`) and VASC arrays have their own readers.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.io.common import DEFAULT_VIDEO_FPS, check_frames, orient, resolve_fps, session2d, session3d
from egosim.io.markers import map_named_points
from egosim.io.skeletons import BY_COUNT, get_skeleton, map_to_body25, skeleton_for_count
from egosim.io.tracking import select_subject
from egosim.io.units import guess_unit, unit_scale
from egosim.session import Session, Session2D, check_npy_header, check_npz_members

ARRAY_KEYS = ("positions", "keypoints", "poses", "joints", "points", "landmarks", "data", "kps", "keypoints_3d",
              "keypoints_2d", "joints3d", "joints_3d", "pose_3d", "pose")  # fmt: skip
CONF_KEYS = ("confidence", "scores", "score", "conf", "visibility", "likelihood")
FPS_KEYS = ("fps", "frame_rate", "framerate", "rate", "mocap_framerate")
TIME_KEYS = ("timestamps", "times", "time")
NAME_KEYS = ("names", "keypoint_names", "joint_names", "bodyparts", "labels")


def _load(path) -> np.ndarray | np.lib.npyio.NpzFile:
    name = Path(path).name
    try:
        with open(path, "rb") as fh:
            magic = fh.read(6)
            fh.seek(0)
            if magic == b"\x93NUMPY":
                check_npy_header(fh, os.path.getsize(path), name, widen=True)
        # declared sizes, before anything is decompressed; counted as the float64 arrays made of them
        check_npz_members(path, name, widen=True)
    except (OSError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"{name}: not a readable NumPy file ({str(exc)[:100]})") from exc
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(f"{name}: not a readable NumPy file ({str(exc)[:100]})") from exc


def read_npy(path: str | os.PathLike[str], fps: float | None = None, **options) -> Session | Session2D:
    arr = _load(path)
    if not isinstance(arr, np.ndarray):
        raise InputError(f"{Path(path).name} is an .npz archive, not a single .npy array; use --format npz")
    return from_array(arr, path=path, fmt="npy", fps=fps, **options)


def read_npz(path: str | os.PathLike[str], fps: float | None = None, **options) -> Session | Session2D:
    name = Path(path).name
    archive = _load(path)
    if isinstance(archive, np.ndarray):
        return from_array(archive, path=path, fmt="npz", fps=fps, **options)
    try:
        with archive as z:
            keys = list(z.files)
            key = next((k for k in ARRAY_KEYS if k in keys), None)
            if key is None:
                numeric = [k for k in keys if z[k].dtype.kind in "fiu" and z[k].ndim >= 2]
                if len(numeric) != 1:
                    raise InputError(
                        f"{name}: cannot tell which array holds keypoints (keys: {', '.join(keys[:8])}); "
                        f"name it one of {', '.join(ARRAY_KEYS[:6])}"
                    )
                key = numeric[0]
            arr = z[key]
            conf = next((z[k] for k in CONF_KEYS if k in keys), None)
            file_fps = next((float(np.ravel(z[k])[0]) for k in FPS_KEYS if k in keys and z[k].size), None)
            times = next((z[k] for k in TIME_KEYS if k in keys), None)
            names = next(([str(n) for n in np.ravel(z[k])] for k in NAME_KEYS if k in keys), None)
    except (ValueError, OSError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"{name}: damaged .npz ({str(exc)[:100]})") from exc
    return from_array(
        arr, path=path, fmt="npz", fps=fps, confidence=conf, file_fps=file_fps, timestamps=times, names=names, **options
    )


def from_array(
    arr: np.ndarray,
    *,
    path,
    fmt: str,
    fps: float | None = None,
    confidence=None,
    file_fps=None,
    timestamps=None,
    names: list[str] | None = None,
    skeleton: str | None = None,
    units: str | None = None,
    up_axis: str | None = None,
    dims: int | None = None,
    subject="auto",
    marker_map=None,
    **_: object,
) -> Session | Session2D:
    name = Path(path).name
    if arr.dtype.kind not in "fiub":
        raise InputError(f"{name}: the keypoint array has dtype {arr.dtype}, expected numbers")
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim == 2:
        arr = _unflatten(arr, skeleton, names, dims, name)
    if arr.ndim not in (3, 4) or arr.shape[-1] not in (2, 3, 4) or min(arr.shape) == 0:
        raise InputError(
            f"{name}: keypoint array shape {arr.shape} is not (frames, keypoints, 2|3|4) or "
            "(frames, people, keypoints, 2|3|4)"
        )
    check_frames(arr.shape[0], name)
    d = arr.shape[-1]
    coords = 2 if d == 2 or (d == 3 and dims == 2) else 3
    values = arr[..., :coords]
    if d > coords:
        conf = arr[..., coords]
    elif confidence is not None:
        conf = np.asarray(confidence, dtype=np.float64)
        if conf.shape != arr.shape[:-1]:
            raise InputError(f"{name}: confidence shape {conf.shape} does not match keypoints {arr.shape[:-1]}")
    else:
        conf = np.ones(arr.shape[:-1])
    notes: list[str] = []
    if values.ndim == 4:
        if coords == 2:  # zero rows mean "no detection" in detector dumps
            values = np.where((values == 0).all(-1, keepdims=True), np.nan, values)
        values, conf, note = select_subject(values, conf, subject)
        notes.append(note)
    k = values.shape[1]
    if names is not None and len(names) == k and skeleton is None:
        pos, c, _ = map_named_points(names, values, conf, marker_map)
        notes.append("keypoints matched by name")
    else:
        skel = skeleton_for_count(k, skeleton)
        pos, c = map_to_body25(values, conf, skel.names, skel.to_body25)
        notes.append(
            f"skeleton {skel.name}" + ("" if skeleton else f" (the usual one for {k} keypoints; pass skeleton=...)")
        )
        skeleton = skel.name
    if coords == 2:
        rate = resolve_fps(fps, file_fps, timestamps, DEFAULT_VIDEO_FPS, notes)
        return session2d(pos, c, fps=rate, fmt=fmt, path=path, notes=notes)
    unit = units or guess_unit(pos)
    if not units:
        notes.append(f"units {unit} guessed from the body size (pass units=m|cm|mm)")
    default_up = "-y" if skeleton == "mediapipe33" else "z"
    pos = orient(pos * unit_scale(unit), up_axis, default_up, notes=notes)
    rate = resolve_fps(fps, file_fps, timestamps)
    return session3d(
        pos,
        c,
        fps=rate,
        fmt=fmt,
        path=path,
        notes=notes,
        timestamps=timestamps,
        options={"units": unit, "up_axis": up_axis, "skeleton": skeleton},
    )


def _unflatten(arr: np.ndarray, skeleton, names, dims, name) -> np.ndarray:
    cols = arr.shape[1]
    if skeleton is not None:
        k = len(get_skeleton(skeleton).names)
    elif names is not None:
        k = len(names)
    else:
        k = next((cols // per for per in ((dims + 1, dims) if dims else (3, 2, 4))
                  if cols % per == 0 and cols // per in BY_COUNT), None)  # fmt: skip
    if not k or cols % k or cols // k not in (2, 3, 4):
        raise InputError(
            f"{name}: cannot split {cols} values per frame into keypoints; pass skeleton=... (and dims=2|3)"
        )
    return arr.reshape(arr.shape[0], k, cols // k)
