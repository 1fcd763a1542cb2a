"""Turn a finished job's report and files into queryable rows (reports, keypoint errors, annotations, artifacts)."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from egosim.db.models import Annotation, Artifact, KeypointError, Report
from egosim.jobs.storage import media_type

#: annotation rows kept per job (the MCAP keeps everything)
MAX_ANNOTATIONS = 100_000


def _number(value: Any) -> float | None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def describe_files(workspace: Path) -> list[dict[str, Any]]:
    """Name, size, media type and hash of every file a job wrote (read before the workspace is renamed)."""
    return [
        {"name": p.name, "size": p.stat().st_size, "media_type": media_type(p.name), "sha256": _sha256(p)}
        for p in sorted(workspace.iterdir())
        if p.is_file() and not p.name.startswith(".")  # the pipeline's own temporary files
    ]


def read_annotations(mcap_path: Path, limit: int = MAX_ANNOTATIONS) -> list[dict[str, Any]]:
    """JSON messages on ``/annotations/...`` topics of a job's streams, as annotation rows."""
    from mcap.reader import make_reader

    items: list[dict[str, Any]] = []
    if not mcap_path.is_file():
        return items
    with open(mcap_path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = [c.topic for c in summary.channels.values() if c.topic.startswith("/annotations/")] if summary else []
        if not topics:
            return items
        for _, channel, message in reader.iter_messages(topics=topics):
            try:
                data = json.loads(message.data)
            except ValueError:
                continue
            if not isinstance(data, dict):
                continue
            data.setdefault("kind", channel.topic.removeprefix("/annotations/"))
            data.setdefault("start_s", message.log_time / 1e9)
            data["topic"] = channel.topic
            items.append(data)
            if len(items) >= limit:
                break
    return items


def record_results(
    db: Session, job_id: str, lab_id: str, report: dict[str, Any], files: list[dict[str, Any]], workspace: Path | None = None
) -> None:
    quality = report.get("quality") if isinstance(report.get("quality"), dict) else {}
    flagged = _number(quality.get("flagged_frames"))
    db.add(
        Report(
            job_id=job_id,
            lab_id=lab_id,
            embodiment=str(report.get("embodiment", "")),
            plugin_version=str(report.get("plugin_version", "")),
            frames=int(_number(report.get("frames")) or 0),
            mae_position_mm=_number(report.get("mae_position_mm")),
            mae_orientation_deg=_number(report.get("mae_orientation_deg")),
            mae_velocity_deg_per_step=_number(report.get("mae_velocity_deg_per_step")),
            position_scale=_number(report.get("position_scale")),
            retarget_seconds=_number(report.get("retarget_seconds")),
            frames_per_second=_number(report.get("frames_per_second")),
            flagged_frames=None if flagged is None else int(flagged),
        )
    )
    per_keypoint = report.get("per_keypoint_mae_mm")
    if isinstance(per_keypoint, dict):
        for name, value in per_keypoint.items():
            db.add(KeypointError(job_id=job_id, keypoint=str(name)[:64], mae_mm=_number(value)))
    streamed = read_annotations(workspace / "streams.mcap") if workspace is not None else []
    reported = report.get("annotations") if isinstance(report.get("annotations"), list) else []
    for item in _annotations({**report, "annotations": [*reported, *streamed]}):
        db.add(Annotation(job_id=job_id, lab_id=lab_id, **item))
    for f in files:
        db.add(Artifact(job_id=job_id, **f))


def _annotations(report: dict[str, Any]) -> list[dict[str, Any]]:
    """Annotation results the pipeline reported: ``report["annotations"]`` items and flagged-frame ranges."""
    items: list[dict[str, Any]] = []
    raw = report.get("annotations")
    if isinstance(raw, list):
        for entry in raw:
            if isinstance(entry, dict):
                items.append(
                    {
                        "kind": str(entry.get("kind", "annotation"))[:64],
                        "label": str(entry.get("label", ""))[:200],
                        "start_s": _number(entry.get("start_s")),
                        "end_s": _number(entry.get("end_s")),
                        "value": _number(entry.get("value")),
                        "data": {k: v for k, v in entry.items() if k not in {"kind", "label", "start_s", "end_s", "value"}},
                    }
                )
    quality = report.get("quality")
    ranges = quality.get("flagged_ranges") if isinstance(quality, dict) else None
    if isinstance(ranges, list):
        for entry in ranges:
            if isinstance(entry, list | tuple) and len(entry) >= 2:
                items.append(
                    {"kind": "quality", "label": "flagged", "start_s": _number(entry[0]), "end_s": _number(entry[1]), "value": None, "data": {}}
                )
    return items
