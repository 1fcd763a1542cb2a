"""One retargeting job, in the project's one direction of flow:

session → clean → calibrate → retarget (plugin) → metrics → replay (plugin) → streams.mcap + report.json.

Used identically by the CLI (`egosim retarget`), the in-process worker and Celery tasks. Outputs are written
under temporary names and renamed into place, so a crash never leaves a half-written artifact visible.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import egosim
from egosim import registry
from egosim.annotation.compare import compare
from egosim.annotation.detect import AnnotationOptions, annotate_streams
from egosim.annotation.episodes import Coding
from egosim.calibration import calibrate
from egosim.cleaning import CleaningOptions, clean
from egosim.errors import InputError
from egosim.exports import parse_exports
from egosim.fit_floor import fit_floor
from egosim.keypoints import BONES
from egosim.metrics import coverage, evaluate
from egosim.plausibility import plausibility, vector3
from egosim.plugin import CONTACTS_TOPIC, HAND_VIEW_TOPIC, MODALITIES, Motion, Retargeted
from egosim.session import Session, Session2D
from egosim.streams import BODY_SCENE_TOPIC, IMAGE_FORMATS, INPUT_COLOR, RETARGETED_COLOR, McapSink
from egosim.timings import Stopwatch
from egosim.touch_streams import write_canonical_touch

ProgressFn = Callable[[float, str], None]

#: A frame is flagged when its error exceeds this many times the session's median frame error ...
FLAG_ERROR_RATIO = 3.0
#: ... and is at least this large (mm), so near-perfect sessions are not flagged for noise.
FLAG_ERROR_FLOOR_MM = 10.0
#: A frame with a joint at its limit is flagged only when the limit costs accuracy: its error is above this many
#: times the session's median frame error and at least LIMIT_ERROR_FLOOR_MM. An infant resting with a straight
#: elbow or a bent knee sits at a limit with nothing wrong (that flag once fired on 84-100 % of frames, #15).
LIMIT_ERROR_RATIO = 1.5
LIMIT_ERROR_FLOOR_MM = 3.0
#: Keypoints with confidence at or below this are ignored by the metrics (gap-filled samples sit below it).
METRIC_MIN_CONFIDENCE = 0.1
#: The topic whose head accelerometer `egosim.plausibility` checks at rest (CONTRACT §7).
VESTIBULAR_TOPIC = "/vestibular/imu"


def _quiet(fraction: float, message: str = "") -> None:
    pass


def parse_frames(spec: str | None) -> tuple[int | None, int | None] | None:
    """'A:B' (Python slice semantics, either side optional) → (A, B)."""
    if not spec:
        return None
    if ":" not in spec:
        raise InputError(f"--frames {spec!r} needs the form A:B (e.g. 0:{spec} for the first {spec} frames, {spec}: for the rest)")
    try:
        a, _, b = spec.partition(":")
        return (int(a) if a.strip() else None, int(b) if b.strip() else None)
    except ValueError:
        raise InputError(f"--frames {spec!r} is not A:B with integers (e.g. 0:300)") from None


def resolve_modalities(requested: Sequence[str] | None, available: Sequence[str]) -> list[str]:
    if requested is None:
        return list(available)
    unknown = [m for m in requested if m not in MODALITIES]
    if unknown:
        raise InputError(f"unknown modality {unknown[0]!r}; choose from {','.join(MODALITIES)}")
    missing = [m for m in requested if m not in available]
    if missing:
        raise InputError(f"this embodiment has no {missing[0]!r} stream; it offers {','.join(available)}")
    return list(dict.fromkeys(requested))


def _flagged_frames(per_frame_mm: np.ndarray, limit_hits: np.ndarray | None) -> dict[str, int | float | None]:
    """report["quality"]: frames whose error is far above the session's, and frames where a joint pinned at its
    limit keeps the body from the data (thresholds above; docs/report.md)."""
    finite = per_frame_mm[np.isfinite(per_frame_mm)]
    median = float(np.median(finite)) if finite.size else math.nan
    threshold = max(FLAG_ERROR_FLOOR_MM, FLAG_ERROR_RATIO * median) if finite.size else math.inf
    limit_threshold = max(LIMIT_ERROR_FLOOR_MM, LIMIT_ERROR_RATIO * median) if finite.size else math.inf
    error = np.nan_to_num(per_frame_mm, nan=0.0)
    error_flags = error > threshold
    at_limit = (np.asarray(limit_hits) > 0) if limit_hits is not None else np.zeros_like(error_flags)
    limit_flags = at_limit & (error > limit_threshold)
    return {
        "flagged_frames": int((error_flags | limit_flags).sum()),
        "high_error_frames": int(error_flags.sum()),
        "joint_limit_frames": int(limit_flags.sum()),
        "frames_at_joint_limits": int(at_limit.sum()),
        "error_threshold_mm": round(threshold, 3) if math.isfinite(threshold) else None,
        "limit_error_threshold_mm": round(limit_threshold, 3) if math.isfinite(limit_threshold) else None,
    }


def _json_safe(value: Any) -> Any:
    """NaN/inf become null and numpy scalars plain numbers, so report.json is strict JSON."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    return value


def top_level(report: Mapping[str, Any]) -> dict[str, Any]:
    """The numbers the CLI prints on its last line."""
    keys = ("embodiment", "frames", "mae_position_mm", "mae_orientation_deg", "mae_velocity_deg_per_step",
            "position_scale", "retarget_seconds", "frames_per_second", "timings")
    return {k: report[k] for k in keys if k in report}


def _write_keypoints(sink: McapSink, session: Session, retargeted: Retargeted, per_frame_mm: np.ndarray) -> None:
    """The keypoint tables, the per-frame error (`/keypoints/error`, for a plot) and, for Foxglove's 3D panel,
    the same points as two skeletons (input orange, embodiment blue)."""
    for t, ts in enumerate(session.timestamps):
        t_ns = int(round(float(ts - session.timestamps[0]) * 1e9))
        sink.write_points("/keypoints/input", t_ns, session.names, session.positions[t])
        sink.write_points("/keypoints/retargeted", t_ns, session.names, retargeted.keypoints[t])
        sink.write_skeleton("/keypoints/input/skeleton", t_ns, session.names, session.positions[t], BONES, INPUT_COLOR,
                            entity_id="input")  # fmt: skip
        sink.write_skeleton("/keypoints/retargeted/skeleton", t_ns, session.names, retargeted.keypoints[t], BONES,
                            RETARGETED_COLOR, entity_id="retargeted")  # fmt: skip
        error = float(per_frame_mm[t]) if t < len(per_frame_mm) and math.isfinite(per_frame_mm[t]) else None
        sink.write_json("/keypoints/error", t_ns, {"mean_mm": None if error is None else round(error, 4)},
                        "egosim.KeypointError")  # fmt: skip


#: The detected touches as TinyTouch opens them (`<video>_export.csv` + `<video>_metadata.json`), so an expert
#: validates them in their own tool and sends them back as a reviewed coding (docs/annotation.md).
TOUCH_EXPORT = "self_touch_export.csv"


def _stage_exports(out: Path, annotated, fps: float, n_frames: int, kinds: Sequence[str], **data: Any) -> list[tuple[Path, Path]]:
    """Write the job's exports (egosim.exports, and the TinyTouch export of the detected touches) under a
    temporary folder; (temporary, final) paths."""
    from egosim.exports import write_exports

    staging = out / ".exports.tmp"
    staging.mkdir(exist_ok=True)
    if annotated is not None and annotated.states is not None:
        from egosim.coding import write_tinytouch

        write_tinytouch(annotated.coding, staging / TOUCH_EXPORT, fps=fps, n_frames=n_frames)
    write_exports(kinds, staging, fps=fps, **data)
    return [(p, out / p.name) for p in sorted(staging.iterdir())]


def run_retarget(
    session: Session | Session2D,
    embodiment: str,
    out_dir: str | os.PathLike[str],
    *,
    modalities: Sequence[str] | None = None,
    frames: tuple[int | None, int | None] | None = None,
    options: Mapping[str, Any] | None = None,
    age_months: float | None = None,
    cleaning: CleaningOptions | None = None,
    progress: ProgressFn = _quiet,
    import_seconds: float | None = None,
    coding: Coding | None = None,
    annotation: AnnotationOptions | None = None,
    exports: Sequence[str] | None = None,
    allow_partial: bool = True,
    image_format: str = "png",
) -> dict[str, Any]:
    """Run one job and return its report (also written to `out_dir/report.json`). `import_seconds`: how long
    the caller took to read the input, so the report's `timings` cover the whole job. `coding`: an expert's
    coding of this session; the report's annotations then compare the detected touches with it. `exports`:
    which of `egosim.exports.EXPORT_KINDS` to write beside the report (default all; () for none).
    `allow_partial=False` refuses an input the metrics cannot cover (`egosim.metrics.coverage`); either way the
    report's `warnings` say what they miss. `image_format`: the eyes in streams.mcap, "png" (lossless
    `foxglove.CompressedImage`), "jpeg" or "raw" (`foxglove.RawImage`; `egosim.streams.IMAGE_FORMATS`)."""
    if image_format not in IMAGE_FORMATS:
        raise InputError(f"image format {image_format!r} is not one of {', '.join(IMAGE_FORMATS)}; pick one of them")
    watch = Stopwatch({"import": import_seconds} if import_seconds is not None else None)
    export_kinds = parse_exports(exports)
    if isinstance(session, Session2D) and session.n_cameras != 1:  # one camera is lifted below
        raise InputError(
            "retarget needs 3D keypoints but this is a 2D session; triangulate it first "
            "(egosim triangulate --calibration CAL VIEW VIEW ...), which needs a calibration for ≥ 2 cameras"
        )
    info = registry.get(embodiment)
    manifest = info.manifest
    assert manifest is not None
    chosen = resolve_modalities(modalities, manifest.modalities)
    # the manifest's declared options are the schema (egosim.options): a misspelt, mistyped or out-of-range option
    # fails before a simulator loads; deprecated names are mapped to the current ones and said in the warnings
    options, deprecated = manifest.resolve_options(options)
    if isinstance(session, Session2D):  # one camera: fit the body to it first (CONTRACT §11, egosim.lifting)
        from egosim.lifting import lift_for_retarget

        with watch.step("lifting"):
            session = lift_for_retarget(session, age_months, frames)
        frames = None  # only the frames asked for were lifted
    if frames is not None:
        if not range(session.n_frames)[slice(*frames)]:
            raise InputError(
                f"--frames {frames[0]}:{frames[1]} selects no frames of this {session.n_frames}-frame session"
            )
        session = session.slice(*frames)
    gaps = coverage(session.valid(METRIC_MIN_CONFIDENCE), session.names)
    if gaps and not allow_partial:  # before any simulator loads: a wrong input fails in a moment
        raise InputError(f"{gaps[0]}; check the input's keypoint mapping (--marker-map), or pass --allow-partial to "
                         "run it anyway")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    progress(0.0, "cleaning")
    with watch.step("cleaning"):
        cleaned, cleaning_report = clean(session, cleaning)
    with watch.step("calibration"):
        calibration = calibrate(cleaned, age_months, min_confidence=METRIC_MIN_CONFIDENCE)
    with watch.step("model_build"):
        runtime = registry.load(embodiment)
        body = runtime(calibration, options)
    try:
        motion = Motion(
            positions=cleaned.positions,
            confidence=cleaned.confidence,
            timestamps=cleaned.timestamps - cleaned.timestamps[0],
            fps=cleaned.fps,
            names=cleaned.names,
            min_confidence=0.0,
        )
        progress(0.05, "retargeting")
        with watch.step("retarget"):
            retargeted = body.retarget(motion, lambda f, m="": progress(0.05 + 0.45 * f, m or "retargeting"))
        retarget_seconds = watch.steps["retarget"]
        expected = (session.n_frames, session.n_keypoints, 3)
        if retargeted.keypoints.shape != expected:
            raise RuntimeError(f"plugin {embodiment!r} returned keypoints of shape {retargeted.keypoints.shape}, expected {expected}")

        with watch.step("metrics"):
            accuracy = evaluate(
                session.positions,
                retargeted.keypoints,
                reference_confidence=session.confidence,
                min_confidence=METRIC_MIN_CONFIDENCE,
                scale_to_reference=not manifest.resizable,
            )
            floor = fit_floor(
                session.positions,
                session.valid(METRIC_MIN_CONFIDENCE),
                session.fps,
                session.names,
                accuracy.top_level()["per_keypoint_mae_mm"],
            )
        metadata = {
            "plugin": manifest.name,
            "plugin_version": manifest.version,
            "egosim_version": egosim.__version__,
            "options": dict(body.options),
            "modalities": chosen,
            "source_format": session.source_format,
        }
        tmp_mcap = out / ".streams.mcap.tmp"
        progress(0.5, "replaying")
        keep = (VESTIBULAR_TOPIC, CONTACTS_TOPIC, HAND_VIEW_TOPIC, *(("/proprioception/",) if "npz" in export_kinds else ()))
        with McapSink(tmp_mcap, metadata, keep=keep, image_format=image_format) as sink:
            with watch.step("keypoint_streams"):
                _write_keypoints(sink, session, retargeted, accuracy.per_frame_mm)
            with watch.step("replay"):
                replay_details = body.replay(
                    retargeted, chosen, sink, lambda f, m="": progress(0.5 + 0.45 * f, m or "replaying")
                )
            # A plugin may hand back top-level report sections and side files (e.g. icub: "safety", commands.jsonl).
            replay_details = dict(replay_details or {})
            extra_sections = dict(replay_details.pop("report_sections", None) or {})
            extra_files = dict(replay_details.pop("artifacts", None) or {})
            with watch.step("scene_streams"):  # the body's geometry and the canonical touch topics
                geometry = body.scene(retargeted)
                if geometry:
                    sink.write_scene(BODY_SCENE_TOPIC, 0, geometry)
                write_canonical_touch(sink, sink.kept[CONTACTS_TOPIC], body.body_map())
            with watch.step("annotation"):
                annotated = annotate_streams(
                    session.timestamps - session.timestamps[0],
                    body.body_map(),
                    sink.kept[CONTACTS_TOPIC],
                    sink.kept[HAND_VIEW_TOPIC],
                    annotation,
                )
                annotations = annotated.report() if annotated is not None else None
                if annotated is not None:
                    annotated.write(sink)
                    if coding is not None:
                        annotations["comparison"] = compare(
                            annotated.coding, coding, min_duration_s=annotated.options.touch.min_duration_s
                        )
            counts = dict(sink.counts)
            closing = time.perf_counter()
        watch.steps["mcap_close"] = time.perf_counter() - closing  # flushing the file and its index
    finally:
        body.close()
    with watch.step("plausibility"):
        imu = [
            (t_ns / 1e9, acc)
            for t_ns, message in sink.kept[VESTIBULAR_TOPIC]
            if (acc := vector3(message.get("linear_acceleration"))) is not None
        ]
        physical = plausibility(
            session.positions,
            session.valid(METRIC_MIN_CONFIDENCE),
            retargeted.keypoints,
            session.names,
            session.fps,
            session.timestamps - session.timestamps[0],
            imu,
            (replay_details or {}).get("plausibility"),
        )
    watch.split("retarget", retargeted.details.get("timings"))
    watch.split("replay", (replay_details or {}).get("timings"))

    report: dict[str, Any] = {
        "embodiment": manifest.name,
        "plugin_version": manifest.version,
        "egosim_version": egosim.__version__,
        "frames": session.n_frames,
        **accuracy.top_level(),
        "retarget_seconds": retarget_seconds,
        "frames_per_second": session.n_frames / retarget_seconds if retarget_seconds > 0 else None,
        "streams": counts,
        "quality": _flagged_frames(accuracy.per_frame_mm, retargeted.limit_hits),
        "warnings": deprecated + gaps,
        "fit_floor": floor,
        "plausibility": physical,
        **({"annotations": annotations} if annotations is not None else {}),
        "modalities": chosen,
        "fps": session.fps,
        "source_format": session.source_format,
        "cleaning": cleaning_report.to_dict(),
        "calibration": calibration.to_dict(),
        "embodiment_details": {**retargeted.details, **(replay_details or {})},
        "options": dict(body.options),
    }
    report.update({k: v for k, v in extra_sections.items() if k not in report})
    with watch.step("write"):
        report = _json_safe(report)
    with watch.step("exports"):
        staged = _stage_exports(out, annotated, session.fps, session.n_frames, export_kinds,
                                times=session.timestamps - session.timestamps[0], retargeted=retargeted,
                                names=session.names,
                                proprioception={t: m for t, m in sink.kept.items() if t.startswith("/proprioception/")})
    for name, text in extra_files.items():  # plugin side files, staged like the exports
        if Path(name).name != name or name.startswith(".") or (out / ".exports.tmp" / name).exists():
            raise RuntimeError(f"plugin {embodiment!r} returned an unsafe or duplicate artifact name {name!r}")
        (out / ".exports.tmp" / name).write_text(text)
        staged.append((out / ".exports.tmp" / name, out / name))
    report["exports"] = sorted(final.name for _, final in staged)
    # the timings close here: writing report.json itself (milliseconds) comes after them
    report["timings"] = watch.report()
    tmp_report = out / ".report.json.tmp"
    tmp_report.write_text(json.dumps(report, indent=2, allow_nan=False))
    os.replace(tmp_mcap, out / "streams.mcap")
    for tmp, final in staged:
        os.replace(tmp, final)
    (out / ".exports.tmp").rmdir()
    os.replace(tmp_report, out / "report.json")
    progress(1.0, "done")
    return report
