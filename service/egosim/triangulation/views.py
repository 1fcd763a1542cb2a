"""`triangulate_views`: per-camera 2D keypoint inputs + a calibration file -> a canonical 3D session.

Views are matched to calibrated cameras by name (`cam01_json` matches a camera named `cam_01`, `cam01` or
`1`: the names must share their letters-and-digits or their number), else by order when the counts agree.
Outputs are metres, z up (see `axes.py` for the up-axis rule). Every person detection of every view is kept and
associated across cameras and frames (`association.py`); each person is triangulated from their own views
(`people.py` chooses who is returned).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.keypoints import BODY_25
from egosim.session import Session, Session2D, Subject, file_sha256
from egosim.triangulation.association import ASSOCIATION_PX, associate
from egosim.triangulation.axes import detect_up_axis, parse_axis, rotation_to_z_up
from egosim.triangulation.camera_files import CameraSet, load_calibration
from egosim.triangulation.dlt import triangulate_detailed
from egosim.triangulation.people import People, Person, body_scale, person_report
from egosim.triangulation.report import TriangulationReport, finite_median, rounded


def triangulate_views(
    calibration_path: str | os.PathLike[str],
    view_paths: list[str],
    fps: float | None = None,
    min_confidence: float = 0.3,
    max_reprojection_px: float = 15.0,
    up_axis: str | None = None,
    person: str | int | None = None,
    association_px: float = ASSOCIATION_PX,
) -> tuple[Session, TriangulationReport]:
    """Triangulate 2D keypoint views (OpenPose JSON folders or any 2D input) with a calibration file: the people in
    view are associated across cameras and frames, and one is returned (`person`: auto, infant or N; see
    `egosim.triangulation.people`; `triangulate_people` gives them all)."""
    people = triangulate_people(calibration_path, view_paths, fps=fps, min_confidence=min_confidence,
                                max_reprojection_px=max_reprojection_px, up_axis=up_axis,
                                association_px=association_px)  # fmt: skip
    if str(person).strip().lower() == "all":
        raise InputError("person='all' gives several sessions; use triangulate_people(...) for them")
    ids, how, warnings = people.choose(person)
    return select_person(people, ids[0], how, warnings)


def select_person(people: People, n: int, how: str, warnings: list[str]) -> tuple[Session, TriangulationReport]:
    """Person n's session and report, with the choice, the others and the discarded views written into both."""
    chosen = people.people[n]
    report = person_report(people, chosen, warnings, how)
    report.notes.append(f"person: {how}")
    session = chosen.session
    session.notes = list(report.notes)
    session.provenance["triangulation"] = report.summary() | report.settings
    session.provenance["person"] = n
    return session, report


def triangulate_people(
    calibration_path: str | os.PathLike[str],
    view_paths: list[str],
    fps: float | None = None,
    min_confidence: float = 0.3,
    max_reprojection_px: float = 15.0,
    up_axis: str | None = None,
    association_px: float = ASSOCIATION_PX,
) -> People:
    """Every person in view, each triangulated from the camera views associated with them."""
    if not view_paths:
        raise InputError("no camera views given; pass one 2D keypoint folder per camera")
    if not (0.0 <= min_confidence < 1.0):
        raise InputError(f"min_confidence must be in [0, 1), got {min_confidence}")
    if not (max_reprojection_px > 0):
        raise InputError(f"max_reprojection_px must be positive, got {max_reprojection_px}")
    if not (association_px > 0):
        raise InputError(f"association_px must be positive, got {association_px}")
    calibration = load_calibration(calibration_path)
    views = merge_detections([read_view_people(p, fps) for p in view_paths])
    order, match_note = match_cameras(views.camera_names, calibration.names)
    cameras = calibration.subset(order)
    notes = list(views.notes) + list(calibration.notes) + [match_note]

    up, up_note = resolve_up_axis(up_axis, cameras)
    notes.append(up_note)
    rotation = rotation_to_z_up(up)
    cams = [c.transformed(rotation) for c in cameras.cameras]

    provenance = {
        "calibration": str(calibration_path),
        "calibration_sha256": file_sha256(calibration_path),
        "views": [str(p) for p in view_paths],
        "view_format": views.source_format,
        "cameras": list(cameras.names),
    }
    return triangulate_detections(views, cams, min_confidence=min_confidence, max_reprojection_px=max_reprojection_px,
                                  association_px=association_px, up=up, rotation=rotation, notes=notes,
                                  provenance=provenance)  # fmt: skip


def triangulate_detections(
    views: Detections,
    cams: list,
    *,
    min_confidence: float = 0.3,
    max_reprojection_px: float = 15.0,
    association_px: float = ASSOCIATION_PX,
    up: str = "z",
    rotation: np.ndarray | None = None,
    notes: list[str] | None = None,
    provenance: dict | None = None,
) -> People:
    """Every person of these detections (cameras already in egosim's z-up world): association, then each person
    triangulated from their own views."""
    notes = list(notes or [])
    rotation = np.eye(3) if rotation is None else rotation
    assoc = associate(views.pixels, views.confidence, cams, views.fps, min_confidence=min_confidence,
                      association_px=association_px)  # fmt: skip
    if assoc.n_people == 0:
        raise InputError(
            f"no keypoint was seen by 2 cameras with confidence >= {min_confidence} and reprojected within "
            f"{association_px} px as one person; check that the views and the calibration belong together "
            "(or lower --min-confidence)"
        )
    counts = assoc.detections()
    notes.append(f"{assoc.n_people} {'person' if assoc.n_people == 1 else 'people'} associated across "
                 f"{len(cams)} cameras from {int(counts.sum())} detections")  # fmt: skip
    people = []
    c_idx, t_idx = np.meshgrid(np.arange(len(cams)), np.arange(views.n_frames), indexing="ij")
    for n in range(assoc.n_people):
        slots = assoc.assignment[n]
        has = slots >= 0
        pick = np.where(has, slots, 0)
        pixels = np.where(has[..., None, None], views.pixels[c_idx, t_idx, pick], np.nan)
        conf = np.where(has[..., None], views.confidence[c_idx, t_idx, pick], 0.0)
        result = triangulate_detailed(pixels, conf, cams, min_confidence=min_confidence,
                                      max_reprojection_px=max_reprojection_px)  # fmt: skip
        report = _report(result, views.camera_names, BODY_25, up, rotation, min_confidence, max_reprojection_px,
                         list(notes))  # fmt: skip
        report.settings["association_px"] = association_px
        frame_used = result.used.any(axis=-1)  # (C, T)
        report.frame_cameras = [[views.camera_names[c] for c in np.flatnonzero(frame_used[:, t])]
                                for t in range(views.n_frames)]  # fmt: skip
        session = Session(
            positions=result.points3d,
            confidence=result.confidence,
            fps=views.fps,
            names=BODY_25,
            source_format="triangulated",
            subject=views.subject,
            provenance=dict(provenance or {}),
            notes=list(notes),
        )
        scale, bones = body_scale(session)
        single = int((has & ~frame_used).sum())
        people.append(Person(n, session, report, scale, bones, int(frame_used.sum()), single))
    result_people = People(people, assoc, tuple(views.camera_names), notes)
    infant, _ = result_people.infant()
    if infant is not None:
        people[infant].infant = True
    return result_people


@dataclass
class Detections:
    """Every person detection of every camera: (C, T, P, K, 2) pixels, (C, T, P, K) confidence (BODY_25)."""

    pixels: np.ndarray
    confidence: np.ndarray
    camera_names: tuple[str, ...]
    fps: float
    source_format: str
    notes: list[str] = field(default_factory=list)
    subject: Subject = field(default_factory=Subject)

    @property
    def n_frames(self) -> int:
        return int(self.pixels.shape[1])


def read_view_people(path: str | os.PathLike[str], fps: float | None) -> Detections:
    """One view path -> every person of every frame: OpenPose folders keep all people; any other 2D input
    (`egosim.io.read_input`) gives one person per camera and frame."""
    from egosim.io.openpose import is_openpose_folder, read_openpose_people

    p = Path(path)
    if p.exists() and is_openpose_folder(p):
        d = read_openpose_people(p, fps=fps)
        return Detections(d.pixels, d.confidence, d.camera_names, d.fps, d.source_format, list(d.notes))
    s = read_view(p, fps)
    if tuple(s.names) != tuple(BODY_25):
        raise InputError(f"{p}: keypoints are not BODY_25; convert the view to the canonical names first")
    return Detections(s.pixels[:, :, None], s.confidence[:, :, None], tuple(s.camera_names), s.fps,
                      s.source_format, list(s.notes), s.subject)  # fmt: skip


def merge_detections(views: list[Detections]) -> Detections:
    """Stack views (each may hold several cameras); shorter views are padded with missing frames."""
    if len(views) == 1:
        return views[0]
    n_frames = max(v.n_frames for v in views)
    n_slots = max(v.pixels.shape[2] for v in views)
    notes: list[str] = []
    pixels, conf, names = [], [], []
    for v in views:
        pad_t, pad_p = n_frames - v.n_frames, n_slots - v.pixels.shape[2]
        if pad_t:
            notes.append(f"{', '.join(v.camera_names)}: {v.n_frames} frames, padded to {n_frames} with missing frames")
        pixels.append(np.pad(v.pixels, ((0, 0), (0, pad_t), (0, pad_p), (0, 0), (0, 0)), constant_values=np.nan))
        conf.append(np.pad(v.confidence, ((0, 0), (0, pad_t), (0, pad_p), (0, 0))))
        names.extend(v.camera_names)
        notes.extend(v.notes)
    rates = sorted({round(v.fps, 6) for v in views})
    if len(rates) > 1:
        notes.append(
            f"views disagree on the frame rate ({', '.join(map(str, rates))}); used {views[0].fps:g} (pass --fps)"
        )
    return Detections(np.concatenate(pixels), np.concatenate(conf), tuple(names), views[0].fps,
                      views[0].source_format, list(dict.fromkeys(notes)), views[0].subject)  # fmt: skip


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


def _report(result, camera_names, names, up, rotation, min_confidence, max_px, notes) -> TriangulationReport:
    per_frame = np.array([_nanmean(row) for row in result.errors])
    per_camera = {
        name: rounded(finite_median(np.where(result.used[c], result.camera_errors[c], np.nan)))
        for c, name in enumerate(camera_names)
    }
    triangulated = np.isfinite(result.errors)
    excluded = (result.observed & ~result.used).sum(axis=0) * triangulated
    return TriangulationReport(
        camera_names=tuple(camera_names),
        keypoint_names=tuple(names),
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
