"""An annotation set (a job's detections, an uploaded or a reviewed coding) written in the coding tools' own
formats, for the dashboard's review page and any client: TinyTouch export (+ its sidecar), the lab's Datavyu
per-limb CSVs, or egosim's plain CSV. Lab-isolated like every annotation route."""

from __future__ import annotations

import io
import tempfile
import zipfile
from pathlib import Path
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Query
from fastapi import Path as PathParam
from fastapi.responses import Response
from sqlalchemy import select

from egosim.api.deps import DbDep, LabDep
from egosim.api.schemas import Problem
from egosim.db.models import AnnotationEvent, AnnotationSet, SessionRecord

router = APIRouter(prefix="/codings", tags=["annotations"])


def _coding(db: DbDep, record: AnnotationSet):
    from egosim.annotation.episodes import Coding, Episode

    rows = db.scalars(select(AnnotationEvent).where(AnnotationEvent.set_id == record.id)
                      .order_by(AnnotationEvent.onset_s, AnnotationEvent.id)).all()
    episodes = [Episode(limb=r.limb, onset_s=r.onset_s, offset_s=r.offset_s, kind=r.kind,
                        locations=tuple(r.path or ([r.location] if r.location else [])), data=dict(r.data or {}))
                for r in rows]
    return Coding(episodes=episodes, fps=record.fps, duration_s=record.duration_s, source=record.source,
                  format=record.format)


@router.get("/{coding_id}/export", response_class=Response, responses={
    401: {"model": Problem}, 404: {"model": Problem},
    200: {"description": "plain: text/csv; tinytouch and datavyu: a zip of the files",
          "content": {"text/csv": {}, "application/zip": {}}}})
def export_coding(
    lab: LabDep, db: DbDep, coding_id: Annotated[str, PathParam(max_length=64)],
    format: Annotated[Literal["tinytouch", "datavyu", "plain"], Query(description="the coding tool's format")] = "tinytouch",
) -> Response:
    """The set's episodes as files the coding tools open: `tinytouch` (a v7 export CSV and its metadata
    sidecar, touches only, at the session's frame rate), `datavyu` (one CSV per limb), `plain` (egosim's CSV,
    touches and hand regard). Each re-imports through POST /sessions/{id}/codings to the same episodes."""
    from egosim.coding import write_datavyu, write_plain_csv, write_tinytouch

    record = db.get(AnnotationSet, coding_id) if len(coding_id) <= 64 else None
    if record is None or record.lab_id != lab.id:
        raise HTTPException(status_code=404, detail=f"no annotation set {coding_id!r}")
    session = db.get(SessionRecord, record.session_id)
    coding = _coding(db, record)
    stem = f"{(session.name if session else '') or 'session'}-{record.source}-{record.id[:8]}"
    stem = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in stem)[:80]
    with tempfile.TemporaryDirectory(prefix="egosim-export-") as tmp:
        folder = Path(tmp)
        if format == "plain":
            path = write_plain_csv(coding, folder / f"{stem}.csv")
            return Response(path.read_bytes(), media_type="text/csv",
                            headers={"Content-Disposition": f'attachment; filename="{path.name}"'})
        if format == "tinytouch":
            fps = record.fps or (session.fps if session else None)
            frames = session.frames if session else int(max((e.offset_s for e in coding.episodes), default=0) * (fps or 30)) + 1
            write_tinytouch(coding, folder / f"{stem}_export.csv", fps=float(fps or 30.0), n_frames=int(frames))
        else:
            write_datavyu(coding, folder, stem)
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(folder.iterdir()):
                archive.write(path, path.name)
    return Response(buffer.getvalue(), media_type="application/zip",
                    headers={"Content-Disposition": f'attachment; filename="{stem}-{format}.zip"'})
