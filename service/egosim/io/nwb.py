"""NWB files with ndx-pose `PoseEstimation` containers.

Read with h5py directly rather than through pynwb/ndx-pose: the layout (a `PoseEstimation` group holding one
`PoseEstimationSeries` per body part, each with `data` (T, 2|3), `confidence` (T,), `timestamps` or
`starting_time` + `rate`) is the same in ndx-pose 0.1-0.4, and files written by ndx-pose < 0.4 that link two
camera devices (which ndx-pose 0.4 refuses to open) read fine this way. Each `PoseEstimation` is one camera
view; body-part names (a DeepLabCut `ind1_` individual prefix removed) go through the marker map. Series with
unit `pixels` (or 2 columns) give a 2D session, 3-column series in other units a 3D one.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.io.common import check_frames, orient, resolve_fps, session2d, session3d
from egosim.io.markers import map_named_points
from egosim.io.units import guess_unit, unit_scale
from egosim.session import Session, Session2D, max_array_bytes

_INDIVIDUAL = re.compile(r"^ind\d+_")


def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _pose_groups(h5) -> list:
    found = []

    def visit(_, obj):
        if _text(obj.attrs.get("neurodata_type", "")) == "PoseEstimation":
            found.append(obj)

    h5.visititems(visit)
    return found


def _check_dataset(obj, part: str, key: str, total: list[float]) -> None:
    """Before reading (and decompressing) a dataset: its declared shape must fit the frame limit, and all the
    datasets read so far the size limit (`total` accumulates their float64 bytes)."""
    if part not in obj or not hasattr(obj[part], "shape"):
        return
    shape = tuple(obj[part].shape or ())
    if shape:
        check_frames(shape[0], f"series {key} {part}")
    total[0] += float(np.prod(shape, dtype=np.float64)) * 8  # read as float64
    if total[0] > max_array_bytes():
        raise InputError(
            f"series {key} {part} {shape}: the pose series would take {total[0] / 2**20:.0f} MiB, more than the "
            f"{max_array_bytes() / 2**20:.0f} MiB egosim accepts; split the session"
        )


def _series(group) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray | None, float | None, str]]:
    out, total = [], [0.0]
    series = [(key, group[key]) for key in sorted(group.keys())]
    series = [(k, o) for k, o in series if _text(getattr(o, "attrs", {}).get("neurodata_type", "")) == "PoseEstimationSeries"]
    for key, obj in series:  # every series' declared shapes, before any is read (and decompressed)
        for part in ("data", "confidence", "timestamps"):
            _check_dataset(obj, part, key, total)
    for key, obj in series:
        data = np.asarray(obj["data"][()], dtype=np.float64)
        if data.ndim != 2 or data.shape[1] not in (2, 3):
            raise InputError(f"PoseEstimationSeries {key} has data shape {data.shape}, expected (frames, 2 or 3)")
        check_frames(data.shape[0], f"series {key}")
        data = data * float(obj["data"].attrs.get("conversion", 1.0))
        conf = np.asarray(obj["confidence"][()], dtype=np.float64) if "confidence" in obj else np.ones(len(data))
        times = np.asarray(obj["timestamps"][()], dtype=np.float64) if "timestamps" in obj else None
        rate = float(obj["starting_time"].attrs.get("rate")) if "starting_time" in obj else None
        out.append((_INDIVIDUAL.sub("", key), data, conf, times, rate, _text(obj["data"].attrs.get("unit", ""))))
    return out


def read_nwb(
    path: str | os.PathLike[str],
    fps: float | None = None,
    *,
    units: str | None = None,
    up_axis: str | None = None,
    marker_map=None,
    **_: object,
) -> Session | Session2D:
    import h5py

    name = Path(path).name
    try:
        h5 = h5py.File(path, "r")
    except (OSError, ValueError) as exc:
        raise InputError(f"{name}: not a readable NWB/HDF5 file ({str(exc)[:100]})") from exc
    try:
        with h5:
            groups = _pose_groups(h5)
            if not groups:
                raise InputError(f"{name} has no ndx-pose PoseEstimation data: nothing to import")
            views = [(g.name.rsplit("/", 1)[-1], _series(g)) for g in groups]
    except InputError:
        raise
    except Exception as exc:  # h5py reports corruption as OSError, RuntimeError, KeyError, TypeError, ...
        raise InputError(f"{name}: the NWB/HDF5 file is damaged ({type(exc).__name__}: {str(exc)[:100]})") from exc
    views = [(n, s) for n, s in views if s]
    if not views:
        raise InputError(
            f"{name}: its PoseEstimation holds zero PoseEstimationSeries (no body parts): nothing to import"
        )
    notes: list[str] = []
    lengths = {len(d) for _, ss in views for _, d, _, _, _, _ in ss}
    if len(lengths) > 1:
        notes.append(f"series have different lengths {sorted(lengths)}: truncated to the shortest")
    t = min(lengths)
    planar = any(u.lower().startswith("pixel") or d.shape[1] == 2 for _, ss in views for _, d, _, _, _, u in ss)
    dims = 2 if planar else 3
    mapped, confs = [], []
    for view, ss in views:
        names = [s[0] for s in ss]
        values = np.stack([d[:t, :dims] for _, d, _, _, _, _ in ss], axis=1)
        conf = np.stack([c[:t] for _, _, c, _, _, _ in ss], axis=1)
        pos, c, used = map_named_points(names, values, conf, marker_map)
        notes.append(
            f"{view}: {len(used)} keypoints from body parts "
            + ", ".join(f"{k}<-{'+'.join(v)}" for k, v in used.items())
        )
        mapped.append(pos)
        confs.append(c)
    first = views[0][1][0]
    rate = resolve_fps(fps, first[4], first[3][:t] if first[3] is not None else None)
    if dims == 2:
        return session2d(
            np.stack(mapped),
            np.stack(confs),
            fps=rate,
            fmt="nwb",
            path=path,
            notes=notes,
            camera_names=tuple(v for v, _ in views),
        )
    if len(views) > 1:
        notes.append(f"{len(views)} 3D PoseEstimation containers: using {views[0][0]}")
    unit = units or (first[5] if first[5] in ("m", "cm", "mm", "meters", "metres") else None) or guess_unit(mapped[0])
    positions = orient(mapped[0] * unit_scale(unit), up_axis, "z", notes=notes)
    times = first[3][:t] if first[3] is not None else None
    return session3d(positions, confs[0], fps=rate, fmt="nwb", path=path, notes=notes, timestamps=times)
