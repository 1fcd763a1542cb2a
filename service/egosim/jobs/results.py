"""Turn a finished job's report and files into queryable rows (reports, keypoint errors, annotations, artifacts),
and store annotation sets (a job's detected self-touch / hand-regard episodes, or an uploaded coding) as events."""

from __future__ import annotations

import hashlib
import logging
import math
from pathlib import Path
from typing import Any

from sqlalchemy import insert, select
from sqlalchemy.orm import Session

from egosim.annotation.episodes import Coding, Episode
from egosim.annotation.summary import distributions
from egosim.annotation.topics import BEHAVIOUR_TOPICS
from egosim.db.models import (
    Annotation,
    AnnotationEvent,
    AnnotationSet,
    Artifact,
    Job,
    KeypointError,
    Report,
    SessionRecord,
    new_id,
)
from egosim.jobs.storage import media_type

log = logging.getLogger("egosim.jobs")

#: annotation rows kept per job (the MCAP keeps everything)
MAX_ANNOTATIONS = 100_000
#: the behaviour annotation's topics are no marker rows: their episodes are stored as events from
#: report["annotations"], and the per-frame states would be one row per frame (BEHAVIOUR_TOPICS)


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
        if p.is_file() and not p.is_symlink() and not p.name.startswith(".")  # links: never served; dotfiles: temporary
    ]


def read_annotations(mcap_path: Path, limit: int = MAX_ANNOTATIONS) -> list[dict[str, Any]]:
    """JSON messages on ``/annotations/...`` topics of a job's streams, as annotation rows."""
    from mcap.reader import make_reader

    from egosim.streams import iter_messages

    items: list[dict[str, Any]] = []
    if not mcap_path.is_file():
        return items
    with open(mcap_path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = [
            c.topic for c in summary.channels.values() if c.topic.startswith("/annotations/") and c.topic not in BEHAVIOUR_TOPICS
        ] if summary else []
        if not topics:
            return items
    try:
        for topic, t_ns, data in iter_messages(mcap_path, topics):
            if not isinstance(data, dict):
                continue
            data.setdefault("kind", topic.removeprefix("/annotations/"))
            data.setdefault("start_s", t_ns / 1e9)
            data["topic"] = topic
            items.append(data)
            if len(items) >= limit:
                break
    except ValueError:  # a message that is not JSON/protobuf (a foreign writer): the rows read so far
        pass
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
    raw = report.get("annotations")
    # Older pipelines reported a list of rows; the behaviour annotation (CONTRACT §8) reports a dict.
    reported = raw if isinstance(raw, list) else []
    for item in _annotations({**report, "annotations": [*reported, *streamed]}):
        db.add(Annotation(job_id=job_id, lab_id=lab_id, **item))
    if isinstance(raw, dict):
        record_detected(db, job_id, lab_id, report, raw)
    record_artifacts(db, job_id, files)


def record_artifacts(db: Session, job_id: str, files: list[dict[str, Any]]) -> None:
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


# -- annotation sets ------------------------------------------------------------------------------------
def coding_summary(coding: Coding) -> dict[str, Any]:
    """What listings show of a set (stored with it: sets never change, so no listing reads events)."""
    regards = coding.regards()
    return {
        "episodes": coding.episode_counts(),
        "distribution": distributions(coding),
        "hand_regard": {"episodes": len(regards), "seconds": round(sum(e.duration_s for e in regards), 4)},
        "events": len(coding.episodes),
    }


def store_annotation_set(
    db: Session,
    *,
    lab_id: str,
    session_id: str,
    coding: Coding,
    job_id: str | None = None,
    set_id: str | None = None,
    upload_key: str | None = None,
    storage_key: str | None = None,
) -> AnnotationSet:
    """Add `coding` as an annotation set with one event row per episode (flushed, not committed)."""
    from egosim.jobs.runner import json_safe  # the runner imports this module

    record = AnnotationSet(
        id=set_id or new_id(), lab_id=lab_id, session_id=session_id, job_id=job_id, source=coding.source,
        format=str(coding.format or "")[:64], fps=_number(coding.fps), duration_s=_number(coding.duration_s),
        meta=json_safe(dict(coding.meta)), files=[str(f) for f in coding.files], summary=coding_summary(coding),
        upload_key=upload_key, storage_key=storage_key,
    )
    db.add(record)
    db.flush()  # the set row first: the bulk insert below bypasses the unit of work
    rows = [
        {
            "set_id": record.id, "lab_id": lab_id, "kind": e.kind, "limb": e.limb, "location": e.location,
            "region": e.region, "path": list(e.locations), "onset_s": float(e.onset_s), "offset_s": float(e.offset_s),
            "duration_s": float(e.duration_s), "data": json_safe(dict(e.data)),
        }
        for e in coding.episodes
    ]
    if rows:
        db.execute(insert(AnnotationEvent), rows)
    return record


def coding_of(db: Session, set_id: str) -> Coding | None:
    """A stored set back as a `Coding` (what the pipeline compares with), or None if it was deleted."""
    record = db.get(AnnotationSet, set_id)
    if record is None:
        return None
    events = db.scalars(
        select(AnnotationEvent).where(AnnotationEvent.set_id == set_id).order_by(AnnotationEvent.onset_s, AnnotationEvent.id)
    )
    episodes = [
        Episode(limb=e.limb, onset_s=e.onset_s, offset_s=e.offset_s, locations=tuple(e.path or ()), kind=e.kind,
                data=dict(e.data or {}))
        for e in events
    ]
    return Coding(
        episodes=episodes, fps=record.fps, duration_s=record.duration_s, source=record.source, format=record.format,
        files=tuple(record.files or ()), meta=dict(record.meta or {}),
    )


def record_detected(db: Session, job_id: str, lab_id: str, report: dict[str, Any], annotations: dict[str, Any]) -> AnnotationSet | None:
    """The job's detected episodes (report["annotations"]["episodes"]) as a set with source "detected"."""
    job = db.get(Job, job_id)
    session = db.get(SessionRecord, job.session_id) if job is not None else None
    if job is None or session is None:
        return None
    episodes: list[Episode] = []
    skipped = 0
    raw = annotations.get("episodes")
    for item in raw if isinstance(raw, list) else []:
        try:
            episodes.append(Episode.from_dict(item))
        except (KeyError, TypeError, ValueError, AttributeError):  # one bad entry must not lose the job's result
            skipped += 1
    if skipped:
        log.warning("job %s: %d annotation episode(s) could not be read and were left out", job_id, skipped)
    frames = _number(report.get("frames"))
    duration = _number(annotations.get("duration_s"))
    if duration is None and frames and session.fps:
        duration = frames / session.fps
    meta: dict[str, Any] = {"compared_with": job.coding_id}
    if isinstance(annotations.get("options"), dict):
        meta["options"] = annotations["options"]
    if skipped:
        meta["skipped_episodes"] = skipped
    coding = Coding(
        episodes=episodes[:MAX_ANNOTATIONS], fps=session.fps, duration_s=duration, source="detected",
        format="egosim", meta=meta,
    )
    return store_annotation_set(db, lab_id=lab_id, session_id=session.id, coding=coding, job_id=job_id)
