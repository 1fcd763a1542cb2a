"""Several calibrated videos -> a 3D session: pose estimation per video, frame synchronisation, left/right-swap
repair, then egosim's triangulation (association, confidence-weighted DLT, per-keypoint camera exclusion by
reprojection error; `egosim.triangulation`).

`triangulate_videos(calibration, videos, ...)` -> (Session, TriangulationReport, details). `details` holds
what this layer did: per camera the video facts and pose-estimation timings, the offsets (`egosim.video.sync`),
the swaps repaired (`egosim.video.swaps`) and the time each step took.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from egosim.errors import InputError
from egosim.session import Session, Session2D, file_sha256
from egosim.triangulation.association import ASSOCIATION_PX
from egosim.triangulation.axes import rotation_to_z_up
from egosim.triangulation.camera_files import load_calibration
from egosim.triangulation.views import (
    Detections,
    match_cameras,
    resolve_up_axis,
    select_person,
    triangulate_detections,
)
from egosim.video import registry
from egosim.video.decode import probe
from egosim.video.swaps import repair_swaps
from egosim.video.sync import SyncResult, detect_offset, resample

#: a video whose size differs from its calibrated camera's by more than this fraction is refused
SIZE_TOLERANCE = 0.05
#: default search range of the offset detection
MAX_OFFSET_S = 0.5


def parse_offsets(items: Sequence[str] | None, camera_names: Sequence[str], fps: Sequence[float]) -> dict[int, float]:
    """`["cam02=3", "cam03=-0.05s"]` -> {camera index: seconds}; frames are the camera's own."""
    out: dict[int, float] = {}
    for item in items or []:
        name, sep, raw = str(item).partition("=")
        if not sep:
            raise InputError(f"--offset {item!r} must look like CAMERA=FRAMES or CAMERA=SECONDSs (e.g. cam02=3)")
        hits = [i for i, n in enumerate(camera_names) if n == name.strip()]
        if not hits:
            raise InputError(f"--offset {item!r}: no camera {name.strip()!r}; cameras: {', '.join(camera_names)}")
        raw = raw.strip()
        try:
            value = float(raw[:-1]) if raw.endswith("s") else float(raw) / fps[hits[0]]
        except ValueError:
            raise InputError(f"--offset {item!r}: {raw!r} is not a number of frames (or seconds ending in s)") from None
        if not np.isfinite(value):
            raise InputError(f"--offset {item!r} must be finite")
        out[hits[0]] = value
    return out


def estimate_all(videos: Sequence[str], estimator: str, options: Mapping[str, Any] | None,
                 max_frames: int | None, progress: Callable[[float, str], None] | None) -> list[Session2D]:  # fmt: skip
    from egosim.video.pose import estimate_video

    sessions = []
    for i, v in enumerate(videos):
        def step(fraction: float, message: str = "", i=i) -> None:
            if progress is not None:
                progress((i + fraction) / len(videos), message)

        sessions.append(estimate_video(v, estimator, options, max_frames=max_frames, progress=step))
    return sessions


def check_sizes(names: Sequence[str], infos: Sequence[dict[str, Any]], cameras) -> list[str]:
    """Refuse a video whose picture does not fit its camera's calibrated size (InputError), note small crops."""
    notes = []
    for name, info, cam in zip(names, infos, cameras):
        if cam.size is None or not info:
            continue
        cw, ch = float(cam.size[0]), float(cam.size[1])
        vw, vh = float(info["width"]), float(info["height"])
        if abs(vw - cw) > SIZE_TOLERANCE * cw or abs(vh - ch) > SIZE_TOLERANCE * ch:
            turned = abs(vw - ch) <= SIZE_TOLERANCE * ch and abs(vh - cw) <= SIZE_TOLERANCE * cw
            raise InputError(
                f"{name}: the video is {vw:g}x{vh:g} px but calibrated camera {cam.name} is {cw:g}x{ch:g}"
                + (" (turned by 90°: check the video's rotation metadata)" if turned else "")
                + "; pass the videos in the calibration's camera order or the matching calibration"
            )
        if (vw, vh) != (cw, ch):
            notes.append(f"{name}: video {vw:g}x{vh:g} px, calibrated {cw:g}x{ch:g}; pixels used as they are")
    return notes


def synchronise(sessions: Sequence[Session2D], cams, offsets: dict[int, float], detect: bool,
                max_offset_s: float, min_confidence: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, SyncResult]:  # fmt: skip
    """All cameras on camera 0's timeline -> (C, T, K, 2), (C, T, K), (T,) seconds from the first frame, offsets."""
    times = [s.timestamps[0] - s.timestamps[0, 0] if s.timestamps is not None else np.arange(s.n_frames) / s.fps
             for s in sessions]  # fmt: skip
    ref = 0
    ref_offset = offsets.get(ref, 0.0)
    grid = times[ref] - ref_offset
    keep = grid >= -1e-9
    grid = grid[keep]
    ref_px, ref_cf = resample(sessions[ref].pixels[0], sessions[ref].confidence[0], times[ref], grid,
                              sessions[ref].fps, ref_offset)  # fmt: skip
    pixels, conf = [ref_px], [ref_cf]
    result = SyncResult([ref_offset], [ref_offset * sessions[ref].fps], ["given" if ref in offsets else "reference"],
                        [{}])  # fmt: skip
    found: dict[int, tuple[float, str, dict[str, Any]]] = {c: (offsets.get(c, 0.0), "given" if c in offsets else "none", {})
                                                          for c in range(1, len(sessions))}  # fmt: skip
    # Greedy: every free camera is measured against the others at their current offsets; only the camera whose
    # shift improves its fit the most is moved, then the rest are measured again (an unsynchronised camera among
    # the "others" would bias them), until no camera moves.
    free = [c for c in range(1, len(sessions)) if c not in offsets] if detect else []
    settled: set[int] = set()
    while free:
        current = {0: ref_offset} | {c: f[0] for c, f in found.items()}
        trial = {}
        for c in free:
            s = sessions[c]
            others = None
            if len(sessions) >= 3:
                rest = [o for o in range(len(sessions)) if o != c]
                o_px, o_cf = zip(*(resample(sessions[o].pixels[0], sessions[o].confidence[0], times[o], grid,
                                            sessions[o].fps, current[o]) for o in rest))  # fmt: skip
                others = (np.stack(o_px), np.stack(o_cf), [cams[o] for o in rest])
            trial[c] = detect_offset(ref_px, ref_cf, grid, s.pixels[0], s.confidence[0], times[c], s.fps,
                                     cams[ref], cams[c], current[c], max_offset_s, min_confidence, others)  # fmt: skip
        moved = {c: t for c, t in trial.items() if abs(t[0] - current[c]) > 1e-9}
        if not moved:
            found |= trial
            break
        gain = {c: (t[2].get("cost_at_best_px") or 0.0) / max(t[2].get("cost_at_start_px") or 1e-9, 1e-9)
                for c, t in moved.items()}  # fmt: skip
        c_best = min(gain, key=gain.get)
        found[c_best] = moved[c_best]
        settled.add(c_best)
        free = [c for c in free if c != c_best]
        if not free:
            break
    for c in range(1, len(sessions)):
        s = sessions[c]
        start, how, details = found[c]
        px, cf = resample(s.pixels[0], s.confidence[0], times[c], grid, s.fps, start)
        pixels.append(px)
        conf.append(cf)
        result.offsets_s.append(start)
        result.offsets_frames.append(start * s.fps)
        result.how.append(how)
        result.costs.append(details)
    return np.stack(pixels), np.stack(conf).astype(np.float32), grid, result


def triangulate_videos(
    calibration_path: str | os.PathLike[str],
    videos: Sequence[str],
    *,
    estimator: str = registry.DEFAULT_ESTIMATOR,
    estimator_options: Mapping[str, Any] | None = None,
    offsets: Sequence[str] | None = None,
    sync: str = "auto",
    max_offset_s: float = MAX_OFFSET_S,
    swap_repair: bool = True,
    min_confidence: float = 0.3,
    max_reprojection_px: float = 20.0,
    up_axis: str | None = None,
    person: str | int | None = None,
    association_px: float = ASSOCIATION_PX,
    max_frames: int | None = None,
    sessions2d: Sequence[Session2D] | None = None,
    progress: Callable[[float, str], None] | None = None,
) -> tuple[Session, Any, dict[str, Any]]:
    """Videos (one per calibrated camera) -> 3D session, triangulation report, and what this layer did."""
    if sync not in ("auto", "off"):
        raise InputError(f"--sync {sync!r}: use auto (detect constant offsets) or off")
    if not (0.0 <= min_confidence < 1.0):
        raise InputError(f"min_confidence must be in [0, 1), got {min_confidence}")
    if len(videos) < 2:
        raise InputError(f"triangulation needs at least 2 videos (one per calibrated camera), got {len(videos)}")
    calibration = load_calibration(calibration_path)
    names = tuple(Path(v).stem for v in videos)
    if len(set(names)) != len(names):
        raise InputError(f"two videos share a name ({', '.join(names)}); name each after its camera (cam01.mp4, …)")
    order, match_note = match_cameras(names, calibration.names)
    cameras = calibration.subset(order)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    c0 = time.process_time()
    infos = [probe(v).to_dict() for v in videos] if sessions2d is None else [
        s.provenance.get("video_info", {}) for s in sessions2d]  # fmt: skip
    size_notes = check_sizes(names, infos, cameras.cameras)  # before the (slow) pose estimation
    if sessions2d is None:
        sessions2d = estimate_all(videos, estimator, estimator_options, max_frames, progress)
    timings["pose_s"] = time.perf_counter() - t0
    timings["pose_cpu_s"] = time.process_time() - c0
    notes = [n for s in sessions2d for n in s.notes] + list(calibration.notes) + [match_note]
    notes += size_notes

    up, up_note = resolve_up_axis(up_axis, cameras)
    notes.append(up_note)
    rotation = rotation_to_z_up(up)
    cams = [c.transformed(rotation) for c in cameras.cameras]

    t1, c1 = time.perf_counter(), time.process_time()
    given = parse_offsets(offsets, names, [s.fps for s in sessions2d])
    pixels, conf, grid, synced = synchronise(sessions2d, cams, given, sync == "auto", max_offset_s, min_confidence)
    timings["sync_s"] = time.perf_counter() - t1
    timings["sync_cpu_s"] = time.process_time() - c1
    moved = [f"{n} {synced.offsets_frames[c]:+.0f} frames ({synced.how[c]})" for c, n in enumerate(names)
             if abs(synced.offsets_frames[c]) > 1e-9]  # fmt: skip
    notes.append("frames synchronised: " + (", ".join(moved) if moved else "no offsets"))

    t2, c2 = time.perf_counter(), time.process_time()
    repair = None
    if swap_repair:
        pixels, conf, repair = repair_swaps(pixels, conf, cams, min_confidence=min_confidence)
        notes.append(f"left/right swaps repaired in {repair.frames_repaired()} frames "
                     f"({int(repair.swapped.any(axis=2).sum())} camera frames)")  # fmt: skip
    timings["swap_repair_s"] = time.perf_counter() - t2
    timings["swap_repair_cpu_s"] = time.process_time() - c2

    fps = float(sessions2d[0].fps)
    subject = sessions2d[0].subject
    views = Detections(pixels[:, :, None], conf[:, :, None], names, fps, f"video:{estimator}", list(notes), subject)
    provenance = {
        "calibration": str(calibration_path),
        "calibration_sha256": file_sha256(calibration_path),
        "views": [str(v) for v in videos],
        "view_format": f"video:{estimator}",
        "cameras": list(cameras.names),
        "videos": [{"camera": n, **s.provenance.get("video_info", {}),
                    "sha256": s.provenance.get("video_sha256")} for n, s in zip(names, sessions2d)],  # fmt: skip
        "estimator": sessions2d[0].provenance.get("estimator"),
    }
    t3, c3 = time.perf_counter(), time.process_time()
    people = triangulate_detections(views, cams, min_confidence=min_confidence, max_reprojection_px=max_reprojection_px,
                                    association_px=association_px, up=up, rotation=rotation, notes=notes,
                                    provenance=provenance)  # fmt: skip
    if str(person).strip().lower() == "all":
        raise InputError("--person all is for 2D keypoint folders; one person is estimated per video")
    ids, how, warnings = people.choose(person)
    session, report = select_person(people, ids[0], how, warnings)
    timings["triangulate_s"] = time.perf_counter() - t3
    timings["triangulate_cpu_s"] = time.process_time() - c3
    session.timestamps = grid.copy()
    n_frames = len(grid)
    details = {
        "videos": {n: {**s.provenance.get("video_info", {}), "frames_decoded": s.n_frames,
                       "detected_frames": s.provenance.get("detected_frames"),
                       "timings": s.provenance.get("timings", {})} for n, s in zip(names, sessions2d)},  # fmt: skip
        "estimator": sessions2d[0].provenance.get("estimator"),
        "sync": synced.to_dict(names),
        "swap_repair": repair.to_dict(names) if repair is not None else None,
        "per_keypoint_median_px": report.per_keypoint_median_px,
        "timings": {k: round(v, 4) for k, v in timings.items()},
        "frames": n_frames,
    }
    session.provenance["video"] = {"sync": {n: d["offset_frames"] for n, d in details["sync"].items()},
                                   "swaps_repaired_frames": repair.frames_repaired() if repair else None}  # fmt: skip
    return session, report, details


def video_summary(report, details: dict[str, Any]) -> dict[str, Any]:
    """The one-line JSON of `egosim triangulate` on videos: the usual keys, then offsets, swaps and speed."""
    n = max(int(details["frames"]), 1)
    timings = details["timings"]
    cams = len(details["videos"])
    decoded = sum(v["frames_decoded"] for v in details["videos"].values())
    return report.summary() | {
        "offsets_frames": {c: d["offset_frames"] for c, d in details["sync"].items()},
        "swaps_repaired_frames": (details["swap_repair"] or {}).get("frames_repaired"),
        "pose_ms_per_frame_per_camera": round(1000 * timings["pose_s"] / max(decoded, 1), 2),
        "pose_cpu_ms_per_frame_per_camera": round(1000 * timings["pose_cpu_s"] / max(decoded, 1), 2),
        "triangulation_ms_per_frame": round(1000 * (timings["sync_s"] + timings["swap_repair_s"]
                                                    + timings["triangulate_s"]) / n, 3),  # fmt: skip
        "triangulation_cpu_ms_per_frame": round(1000 * (timings["sync_cpu_s"] + timings["swap_repair_cpu_s"]
                                                        + timings["triangulate_cpu_s"]) / n, 3),  # fmt: skip
        "cameras_with_video": cams,
    }

