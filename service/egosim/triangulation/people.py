"""Several people in view -> one 3D session per person, and the choice of who is retargeted.

`triangulate_people` reads every person detection of every view, associates them across cameras and frames
(`egosim.triangulation.association`), then triangulates each person from the views assigned to them with the
usual DLT and per-keypoint camera exclusion (`egosim.triangulation.dlt`). `People.choose(person)` picks who is
retargeted (CONTRACT §12, `--person auto|infant|all|N`):
- `N`: person N (people are numbered by how many camera views they were triangulated from, most first);
- `infant`: the person whose body is clearly the smallest — bone lengths of the 3D track (`egosim.calibration`),
  not image size: the smallest body scale at most `INFANT_RATIO` times the next one (a single person counts when
  its scale is child-sized, below `INFANT_MAX_SCALE`);
- `auto`: the infant when there is one, else the person seen by most cameras (person 0); a warning lists the others;
- `all`: everyone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from egosim.calibration import age_defaults, bone_measurements
from egosim.errors import InputError
from egosim.session import Session
from egosim.triangulation.association import REASON_TEXT, Association
from egosim.triangulation.report import TriangulationReport, finite_median, rounded

#: Bones whose lengths give a body's scale (calibration fields -> bone pairs, `egosim.calibration.MEASURED_BY`).
SCALE_BONES = ("hip_width", "shoulder_width", "trunk_length", "upper_arm", "forearm", "thigh", "shank")
#: Body scale is relative to these age-typical lengths (1.0 = a typical 12-month-old; adults are about 2.5-3).
SCALE_REFERENCE_MONTHS = 12.0
#: The infant's scale is at most this fraction of the next-smallest person's ("clearly the smallest").
INFANT_RATIO = 0.8
#: A lone person counts as the infant only below this scale (child-sized).
INFANT_MAX_SCALE = 1.8
#: Share of a person's views flagged as conflicting or ambiguous above which a warning says the views disagree.
DISAGREEMENT_WARN = 0.01


def body_scale(session: Session) -> tuple[float, int]:
    """Median over SCALE_BONES of measured length / age-typical length (NaN when none is measured), and how
    many bones were measured."""
    from egosim.calibration import MEASURED_BY

    measured = bone_measurements(session)
    reference = age_defaults(SCALE_REFERENCE_MONTHS)
    ratios = []
    for name in SCALE_BONES:
        lengths = [measured[f"{a}-{b}"].length for a, b in MEASURED_BY[name] if f"{a}-{b}" in measured]
        if lengths:
            ratios.append(float(np.mean(lengths)) / reference[name])
    return (float(np.median(ratios)) if ratios else math.nan), len(ratios)


@dataclass
class Person:
    id: int
    session: Session
    report: TriangulationReport
    body_scale: float
    bones_measured: int
    views: int  # camera views (frame x camera) the person was triangulated from
    single_views: int  # frames x cameras where only that camera saw the person
    infant: bool = False

    def summary(self) -> dict[str, Any]:
        used = self.report.frame_cameras
        return {
            "id": self.id,
            "frames": int(sum(1 for cams in used if cams)),
            "cameras_used": [c for c in self.report.camera_names if any(c in cams for cams in used)],
            "median_reprojection_px": rounded(self.report.median_reprojection_px),
            "views": self.views,
            "single_views": self.single_views,
            "body_scale": rounded(self.body_scale),
            "infant": self.infant,
        }


@dataclass
class People:
    people: list[Person]
    association: Association
    camera_names: tuple[str, ...]
    notes: list[str] = field(default_factory=list)

    def summaries(self) -> list[dict[str, Any]]:
        return [p.summary() for p in self.people]

    def infant(self) -> tuple[int | None, str]:
        """The id of the clearly smallest person (None when there is none) and why."""
        scaled = sorted((p for p in self.people if math.isfinite(p.body_scale)), key=lambda p: p.body_scale)
        if not scaled:
            return None, "no person has enough keypoints seen to measure bone lengths"
        sizes = ", ".join(f"person {p.id} {p.body_scale:.2f}" for p in scaled)
        if len(scaled) == 1:
            p = scaled[0]
            if len(self.people) == 1 and p.body_scale <= INFANT_MAX_SCALE:
                return p.id, f"the only person, child-sized (body scale {p.body_scale:.2f})"
            if len(self.people) == 1:
                return None, f"the only person is adult-sized (body scale {p.body_scale:.2f}, 1 = a 12-month-old)"
            return None, f"only person {p.id} has measurable bones (body scale {p.body_scale:.2f})"
        if scaled[0].body_scale <= INFANT_RATIO * scaled[1].body_scale:
            return scaled[0].id, f"clearly the smallest body (body scale {sizes}; 1 = a 12-month-old)"
        return None, f"no body is clearly the smallest (body scale {sizes})"

    def choose(self, person: str | int | None) -> tuple[list[int], str, list[str]]:
        """Who `--person` selects: (ids, how, warnings). InputError (exit 2) when that person does not exist."""
        n = len(self.people)
        choice = "auto" if person is None else str(person).strip().lower()
        listing = "; ".join(_describe(p) for p in self.people)
        if choice.lstrip("-").isdigit():
            k = int(choice)
            if not 0 <= k < n:
                raise InputError(f"--person {k} but {n} {'person was' if n == 1 else 'people were'} found "
                                 f"(0..{n - 1}: {listing}); pass one of them, infant, auto or all")  # fmt: skip
            return [k], f"person {k} (given)", []
        if choice == "all":
            return list(range(n)), f"all {n} people", []
        if choice not in ("auto", "infant"):
            raise InputError(f"--person {person!r} unknown; use auto, infant, all or a person number 0..{n - 1}")
        infant, why = self.infant()
        if choice == "infant":
            if infant is None:
                raise InputError(f"--person infant: {why}; pass --person N (people: {listing})")
            return [infant], f"person {infant}, the infant: {why}", []
        if infant is not None:
            chosen, how = infant, f"person {infant}, the infant: {why}"
        else:
            chosen, how = 0, f"person 0, seen by the most cameras ({why})"
        warnings = []
        if n > 1:
            others = "; ".join(_describe(p) for p in self.people if p.id != chosen)
            warnings.append(f"{n} people in view: used {how}; others: {others} (choose with --person N|infant|all)")
        return [chosen], how, warnings


def _describe(p: Person) -> str:
    s = p.summary()
    scale = "?" if s["body_scale"] is None else f"{s['body_scale']:.2f}"
    return f"person {p.id}: {s['frames']} frames, {s['views']} views, cameras {','.join(s['cameras_used'])}, body scale {scale}"


def person_report(people: People, person: Person, warnings: list[str], how: str) -> TriangulationReport:
    """The chosen person's report, with who else was seen and what was discarded, and quality flags."""
    report = person.report
    assoc = people.association
    n = person.id
    views = int(person.views)
    conflicts = int(assoc.conflicts[n].sum())
    ambiguous = int((assoc.ambiguous[n] & (assoc.assignment[n] >= 0)).sum())
    flags = []
    warn = list(warnings)
    disagreeing = conflicts + ambiguous
    if disagreeing and disagreeing > DISAGREEMENT_WARN * max(views, 1):
        frames = int((assoc.conflicts[n] | assoc.ambiguous[n]).any(axis=0).sum())
        flags.append("views_disagree")
        warn.append(f"views disagree about who is who for person {n} in {frames} frames ({conflicts} views tracking "
                    f"gave them that the other cameras contradicted, {ambiguous} views with a close rival); "
                    "check the calibration and the synchronisation (details: --report)")  # fmt: skip
    unused = [c for i, c in enumerate(people.camera_names) if not any(c in cams for cams in report.frame_cameras)]
    if unused:
        flags.append("cameras_unused")
        detail = "; ".join(f"{c}: {_camera_fate(people, i)}" for i, c in enumerate(people.camera_names) if c in unused)
        warn.append(f"camera(s) {', '.join(unused)} contributed nothing to person {n} ({detail})")
    if len(people.people) > 1:
        flags.append("several_people")
    report.person = n
    report.people = people.summaries()
    report.choice = how
    report.association = association_summary(people)
    report.quality = {"flags": flags, "identity_conflicts": conflicts, "ambiguous_views": ambiguous,
                      "merged_frames": int(assoc.merged[n].sum()), "views": views}  # fmt: skip
    report.warnings = warn
    return report


def _camera_fate(people: People, c: int) -> str:
    assoc = people.association
    total = int(assoc.detections()[c])
    parts = [f"{int(assoc.assigned(p.id)[c].sum())} to person {p.id}" for p in people.people
             if assoc.assigned(p.id)[c].any()]  # fmt: skip
    parts += [f"{int(v[c])} {name}" for name, v in assoc.discarded().items() if v[c]]
    return f"{total} detections: " + (", ".join(parts) if parts else "none usable")


def association_summary(people: People) -> dict[str, Any]:
    """Per camera: detections given, views per person, and detections discarded by reason (they add up)."""
    assoc = people.association
    discarded = assoc.discarded()
    per_camera = {}
    for c, name in enumerate(people.camera_names):
        per_camera[name] = {
            "detections": int(assoc.detections()[c]),
            "assigned": {str(p.id): int(assoc.assigned(p.id)[c].sum()) for p in people.people},
            "discarded": {reason: int(v[c]) for reason, v in discarded.items()},
        }
    settings = assoc.settings
    return {
        "cameras": per_camera,
        "discarded_views": int(sum(int(v.sum()) for v in discarded.values())),
        "reasons": {k: v.format(n=settings.get("min_keypoints"), m=settings.get("min_track_frames"))
                    for k, v in REASON_TEXT.items()},  # fmt: skip
        "settings": settings,
    }


def combined_summary(people: People, ids: list[int]) -> dict[str, Any]:
    """The one-line JSON for several chosen people (`--person all`): the usual keys over all of them."""
    chosen = [people.people[i] for i in ids]
    errors = np.concatenate([p.report.per_keypoint_px.ravel() for p in chosen]) if chosen else np.array([])
    used = {c for p in chosen for cams in p.report.frame_cameras for c in cams}
    return {
        "frames": chosen[0].report.frames if chosen else 0,
        "cameras": len(used),
        "cameras_given": len(people.camera_names),
        "median_reprojection_px": rounded(finite_median(errors)),
        "person": "all",
        "people": people.summaries(),
        "discarded_views": association_summary(people)["discarded_views"],
    }
