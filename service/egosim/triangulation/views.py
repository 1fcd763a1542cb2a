"""`triangulate_views`: per-camera 2D keypoint inputs + a calibration file -> a canonical 3D session.

Views are matched to calibrated cameras by name (`cam01_json` matches a camera named `cam_01`, `cam01` or
`1`: the names must share their letters-and-digits or their number), else by order when the counts agree.
Outputs are metres, z up (see `axes.py` for the up-axis rule).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.session import Session, Session2D, file_sha256
from egosim.triangulation.axes import detect_up_axis, parse_axis, rotation_to_z_up
from egosim.triangulation.camera_files import CameraSet, load_calibration
from egosim.triangulation.dlt import triangulate_detailed
from egosim.triangulation.report import TriangulationReport, _nanmedian, _round


def triangulate_views(
    calibration_path: str | os.PathLike[str],
    view_paths: list[str],
    fps: float | None = None,
    min_confidence: float = 0.3,
    max_reprojection_px: float = 15.0,
    up_axis: str | None = None,
) -> tuple[Session, TriangulationReport]:
    """Triangulate 2D keypoint views (OpenPose JSON folders or any 2D input) with a calibration file."""
    if not view_paths:
        raise InputError("no camera views given; pass one 2D keypoint folder per camera")
    if not (0.0 <= min_confidence < 1.0):
        raise InputError(f"min_confidence must be in [0, 1), got {min_confidence}")
    if not (max_reprojection_px > 0):
        raise InputError(f"max_reprojection_px must be positive, got {max_reprojection_px}")
    calibration = load_calibration(calibration_path)
    views = merge_views([read_view(p, fps) for p in view_paths])
    order, match_note = match_cameras(views.camera_names, calibration.names)
    cameras = calibration.subset(order)
    notes = list(views.notes) + list(calibration.notes) + [match_note]

    up, up_note = resolve_up_axis(up_axis, cameras)
    notes.append(up_note)
    rotation = rotation_to_z_up(up)
    cams = [c.transformed(rotation) for c in cameras.cameras]

    result = triangulate_detailed(
        views.pixels, views.confidence, cams, min_confidence=min_confidence, max_reprojection_px=max_reprojection_px
    )
    if not np.isfinite(result.points3d).any():
        raise InputError(
            f"no keypoint was seen by 2 cameras with confidence >= {min_confidence} and reprojected within "
            f"{max_reprojection_px} px; check that the views and the calibration belong together "
            "(or lower --min-confidence / raise --max-reprojection-px)"
        )
    report = _report(result, views, up, rotation, min_confidence, max_reprojection_px, notes)
    session = Session(
        positions=result.points3d,
        confidence=result.confidence,
        fps=views.fps,
        names=views.names,
        source_format="triangulated",
        subject=views.subject,
        provenance={
            "calibration": str(calibration_path),
            "calibration_sha256": file_sha256(calibration_path),
            "views": [str(p) for p in view_paths],
            "view_format": views.source_format,
            "cameras": list(cameras.names),
            "triangulation": report.summary() | report.settings,
        },
        notes=notes,
    )
    return session, report


def read_view(path: str | os.PathLike[str], fps: float | None) -> Session2D:
    """One view path -> Session2D: OpenPose folders directly, anything else through `egosim.io.read_input`."""
    from egosim.io.openpose import is_openpose_folder, read_openpose

    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file or folder; pass one 2D keypoint folder per camera")
    if is_openpose_folder(p):
        return read_openpose(p, fps=fps)
    try:
        from egosim.io import read_input
    except ImportError:
        read_input = None
    if read_input is None:
        raise InputError(f"{p}: not an OpenPose JSON folder; pass one folder of *_keypoints.json per camera")
    session = read_input(str(p), fps=fps)
    if not isinstance(session, Session2D):
        raise InputError(f"{p}: holds 3D keypoints, not 2D pixels; triangulation needs one 2D view per camera")
    return session


def merge_views(views: list[Session2D]) -> Session2D:
    """Stack views (each may hold several cameras) into one Session2D; shorter views are padded with missing frames."""
    if len(views) == 1:
        return views[0]
    names = views[0].names
    for v in views[1:]:
        if tuple(v.names) != tuple(names):
            raise InputError("the views use different keypoint sets; convert them to the same skeleton first")
    n_frames = max(v.n_frames for v in views)
    notes: list[str] = []
    pixels, conf, cam_names = [], [], []
    for v in views:
        pad = n_frames - v.n_frames
        if pad:
            notes.append(f"{', '.join(v.camera_names)}: {v.n_frames} frames, padded to {n_frames} with missing frames")
        pixels.append(np.pad(v.pixels, ((0, 0), (0, pad), (0, 0), (0, 0)), constant_values=np.nan))
        conf.append(np.pad(v.confidence, ((0, 0), (0, pad), (0, 0))))
        cam_names.extend(v.camera_names)
        notes.extend(v.notes)
    rates = sorted({round(v.fps, 6) for v in views})
    if len(rates) > 1:
        notes.append(
            f"views disagree on the frame rate ({', '.join(map(str, rates))}); used {views[0].fps:g} (pass --fps)"
        )
    return Session2D(
        pixels=np.concatenate(pixels), confidence=np.concatenate(conf), fps=views[0].fps,
        camera_names=tuple(cam_names), names=names, source_format=views[0].source_format,
        subject=views[0].subject, notes=list(dict.fromkeys(notes)),
    )  # fmt: skip


def _alnum(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def _number(name: str) -> int | None:
    found = re.findall(r"\d+", name)
    return int(found[0]) if found else None


def match_cameras(view_names: tuple[str, ...], camera_names: tuple[str, ...]) -> tuple[list[int], str]:
    """Index of the calibrated camera for each view, and a note on how they were matched."""
    if len(view_names) < 2:
        raise InputError(f"triangulation needs at least 2 camera views, got {len(view_names)}")
    if len(view_names) > len(camera_names):
        raise InputError(
            f"{len(view_names)} views but the calibration has {len(camera_names)} cameras; "
            "pass one view per calibrated camera"
        )
    for rule, key in (("name", _alnum), ("number", _number)):
        order = _match_by(view_names, camera_names, key, contains=rule == "name")
        if order is not None:
            pairs = ", ".join(f"{v}->{camera_names[i]}" for v, i in zip(view_names, order))
            return order, f"views matched to cameras by {rule}: {pairs}"
    if len(view_names) != len(camera_names):
        raise InputError(
            f"{len(view_names)} views for {len(camera_names)} calibrated cameras and their names do not match "
            f"({', '.join(view_names)} vs {', '.join(camera_names)}); pass one view per camera, in calibration order"
        )
    return list(range(len(view_names))), "view names do not match camera names: matched by order"


def _match_by(views, cameras, key, contains: bool) -> list[int] | None:
    cam_keys = [key(c) for c in cameras]
    order = []
    for v in views:
        vk = key(v)
        if vk in (None, ""):
            return None
        hits = [i for i, ck in enumerate(cam_keys) if ck not in (None, "") and (ck == vk or (contains and ck in vk))]
        if len(hits) > 1:  # "cam1" is in "cam11json": prefer the exact or longest name
            hits = [max(hits, key=lambda i: (cam_keys[i] == vk, len(cam_keys[i])))]
        if len(hits) != 1:
            return None
        order.append(hits[0])
    return order if len(set(order)) == len(order) else None


def resolve_up_axis(up_axis: str | None, cameras: CameraSet) -> tuple[str, str]:
    """The calibration world's up axis (argument > file > cameras > z) and a note saying which rule chose it."""
    if up_axis is not None:
        return parse_axis(up_axis), f"up axis {parse_axis(up_axis)} (given); output rotated to z up"
    if cameras.up_axis is not None:
        return cameras.up_axis, f"up axis {cameras.up_axis} (declared by the calibration); output rotated to z up"
    detected, agreement = detect_up_axis([c.R for c in cameras.cameras])
    if detected is None:
        return "z", (f"cameras' image-up directions disagree (agreement {agreement:.2f}): kept the calibration's z "
                     "as up; pass --up-axis if the result lies on its side")  # fmt: skip
    return detected, f"up axis {detected} detected from the cameras' image-up directions (agreement {agreement:.2f})"


def _report(result, views: Session2D, up, rotation, min_confidence, max_px, notes) -> TriangulationReport:
    per_frame = np.array([_nanmean(row) for row in result.errors])
    per_camera = {
        name: _round(_nanmedian(np.where(result.used[c], result.camera_errors[c], np.nan)))
        for c, name in enumerate(views.camera_names)
    }
    triangulated = np.isfinite(result.errors)
    excluded = (result.observed & ~result.used).sum(axis=0) * triangulated
    return TriangulationReport(
        camera_names=tuple(views.camera_names),
        keypoint_names=tuple(views.names),
        per_keypoint_px=result.errors,
        per_frame_px=per_frame,
        cameras_used=result.used.sum(axis=0),
        cameras_excluded=excluded,
        rejected=result.rejected,
        per_camera_median_px=per_camera,
        up_axis=up,
        world_rotation=rotation,
        settings={"min_confidence": min_confidence, "max_reprojection_px": max_px, "undistorted": True},
        notes=[n for n in notes if n],
    )


def _nanmean(values: np.ndarray) -> float:
    values = values[np.isfinite(values)]
    return float(values.mean()) if values.size else float("nan")
