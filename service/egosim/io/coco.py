"""COCO keypoint JSON: dataset annotations or detector results -> a 2D session with one camera.

Accepted shapes:
- dataset file: `{"images": [{"id", "file_name"}...], "annotations": [{"image_id", "keypoints": [x, y, v, ...]}],
  "categories": [{"keypoints": [names]}]}`; images are frames, ordered by `frame_index`/`frame_id` when
  present, else by file name, else by id;
- results list: `[{"image_id", "keypoints": [...], "score"}]` (frames ordered by image_id).
A triple's third value is COCO visibility (0 = not labelled -> missing; 1, 2 -> present, confidence 1) in
dataset files and a score in results (used as confidence). The skeleton comes from the category's names
(COCO-17 names are standard) or from the count (17 COCO-17, 26 Halpe-26, 133 COCO-WholeBody, ...), or the
`skeleton` option. Several people per image are tracked and one subject chosen (`subject` option).
The frame rate is not stored: `--fps`, default 30 (noted).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from egosim.errors import InputError
from egosim.io.common import DEFAULT_VIDEO_FPS, check_frames, read_text, resolve_fps, session2d
from egosim.io.skeletons import COCO_17, map_to_body25, skeleton_for_count
from egosim.io.tracking import select_subject
from egosim.session import Session2D


def load_json(path: str | os.PathLike[str]):
    try:
        return json.loads(read_text(path))
    except json.JSONDecodeError as exc:
        raise InputError(
            f"{Path(path).name} is not valid JSON ({exc.msg} at line {exc.lineno}); the file may be truncated"
        ) from exc
    except RecursionError as exc:
        raise InputError(f"{Path(path).name}: JSON nested too deeply") from exc


def is_coco(doc) -> bool:
    if isinstance(doc, dict):
        anns = doc.get("annotations")
        return isinstance(anns, list) and any(isinstance(a, dict) and "keypoints" in a for a in anns[:50])
    if isinstance(doc, list):
        return bool(doc) and all(isinstance(a, dict) and "keypoints" in a and "image_id" in a for a in doc[:50])
    return False


def read_coco(
    path: str | os.PathLike[str],
    fps: float | None = None,
    *,
    skeleton: str | None = None,
    subject: str | int = "auto",
    **_: object,
) -> Session2D:
    name = Path(path).name
    doc = load_json(path)
    if not is_coco(doc):
        raise InputError(f"{name}: not a COCO keypoint file (no annotations with 'keypoints'); check --format")
    anns = doc["annotations"] if isinstance(doc, dict) else doc
    results = isinstance(doc, list)
    cat_names = _category_names(doc)
    frame_of = _frame_order(doc, anns)
    n_frames = check_frames(len(set(frame_of.values())), name)
    per_frame: dict[int, list[np.ndarray]] = {}
    k = None
    for a in anns:
        kp = a.get("keypoints")
        if not isinstance(kp, list) or len(kp) % 3 or not kp:
            raise InputError(f"{name}: an annotation's keypoints must be a flat list of x, y, v triples")
        if k is None:
            k = len(kp) // 3
        elif len(kp) // 3 != k:
            raise InputError(f"{name}: annotations have different keypoint counts ({k} and {len(kp) // 3})")
        try:
            arr = np.asarray(kp, dtype=np.float64).reshape(k, 3)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{name}: keypoints contain non-numeric values") from exc
        per_frame.setdefault(frame_of[_key(a.get("image_id"))], []).append(arr)
    names = cat_names if cat_names and len(cat_names) == k else None
    skel = COCO_17 if names is not None and tuple(names) == COCO_17.names else skeleton_for_count(k, skeleton)
    persons = max(len(v) for v in per_frame.values())
    people = np.full((n_frames, persons, k, 2), np.nan)
    conf = np.zeros((n_frames, persons, k))
    for f, dets in per_frame.items():
        for p, arr in enumerate(dets):
            vis = arr[:, 2]
            ok = (vis > 0) & np.isfinite(arr[:, :2]).all(-1)
            people[f, p][ok] = arr[ok, :2]
            conf[f, p] = np.where(ok, np.clip(vis, 0, 1) if results else 1.0, 0.0)
    xy, c, note = select_subject(people, conf, subject)
    notes = [f"skeleton {skel.name} mapped to BODY_25", note]
    pixels, confidence = map_to_body25(xy, c, skel.names, skel.to_body25)
    rate = resolve_fps(fps, None, None, DEFAULT_VIDEO_FPS, notes)
    return session2d(
        pixels,
        confidence,
        fps=rate,
        fmt="coco",
        path=path,
        notes=notes,
        options={"skeleton": skel.name, "subject": subject},
    )


def _key(image_id):
    return str(image_id)


def _category_names(doc) -> list[str] | None:
    if isinstance(doc, dict):
        for cat in doc.get("categories") or []:
            if isinstance(cat, dict) and isinstance(cat.get("keypoints"), list):
                return [str(n) for n in cat["keypoints"]]
    return None


def _frame_order(doc, anns) -> dict[str, int]:
    """image id -> frame index."""
    images = doc.get("images") if isinstance(doc, dict) else None
    if isinstance(images, list) and images and all(isinstance(i, dict) and "id" in i for i in images):

        def order(img):
            for field in ("frame_index", "frame_id", "frame"):
                if isinstance(img.get(field), int | float):
                    return (0, float(img[field]), "")
            return (1, 0.0, str(img.get("file_name", ""))) if "file_name" in img else (2, _num(img["id"]), "")

        ids = [_key(i["id"]) for i in sorted(images, key=order)]
        missing = {_key(a.get("image_id")) for a in anns} - set(ids)
        if missing:
            raise InputError(
                f"annotations refer to {len(missing)} image ids missing from 'images' (e.g. {sorted(missing)[0]})"
            )
        return {i: n for n, i in enumerate(ids)}
    ids = sorted({_key(a.get("image_id")) for a in anns}, key=lambda s: (_num(s), s))
    return {i: n for n, i in enumerate(ids)}


def _num(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("inf")
