"""What triangulation measured: reprojection errors per keypoint, per frame and per camera, and camera use."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


def rounded(value: float, digits: int = 3) -> float | None:
    return None if value is None or not math.isfinite(value) else round(float(value), digits)


def finite_median(values: np.ndarray) -> float:
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    return float(np.median(values)) if values.size else math.nan


@dataclass
class TriangulationReport:
    """Shapes: T frames, K keypoints. Errors are mean pixel distances over the cameras used; NaN = not triangulated."""

    camera_names: tuple[str, ...]
    keypoint_names: tuple[str, ...]
    per_keypoint_px: np.ndarray  # (T, K)
    per_frame_px: np.ndarray  # (T,) mean over the keypoints triangulated in that frame
    cameras_used: np.ndarray  # (T, K) number of cameras in the final point
    cameras_excluded: np.ndarray  # (T, K) cameras that saw the keypoint but were switched off for its error
    rejected: np.ndarray  # (T, K) bool: above the error threshold even with the fewest cameras
    per_camera_median_px: dict[str, float | None]
    up_axis: str
    world_rotation: np.ndarray  # (3, 3) calibration world -> egosim z-up world
    settings: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    # several people (egosim.triangulation.people): who this is, who else was seen, what was left out and why
    frame_cameras: list[list[str]] = field(default_factory=list)  # per frame, the cameras that made this person
    person: int | None = None
    people: list[dict[str, Any]] = field(default_factory=list)
    choice: str | None = None
    association: dict[str, Any] = field(default_factory=dict)
    quality: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def frames(self) -> int:
        return int(self.per_keypoint_px.shape[0])

    @property
    def cameras(self) -> int:
        """Cameras that contributed at least one point (all views given when per-frame use is unknown)."""
        if not self.frame_cameras:
            return len(self.camera_names)
        return len({c for cams in self.frame_cameras for c in cams})

    @property
    def median_reprojection_px(self) -> float:
        return finite_median(self.per_keypoint_px)

    @property
    def per_keypoint_median_px(self) -> dict[str, float | None]:
        return {n: rounded(finite_median(self.per_keypoint_px[:, k])) for k, n in enumerate(self.keypoint_names)}

    def summary(self) -> dict[str, Any]:
        """The one-line JSON `egosim triangulate` prints (CONTRACT §1, §12): `cameras` = cameras actually used."""
        out = {
            "frames": self.frames,
            "cameras": self.cameras,
            "cameras_given": len(self.camera_names),
            "median_reprojection_px": rounded(self.median_reprojection_px),
        }
        if self.person is not None:
            out |= {"person": self.person, "people": self.people,
                    "discarded_views": self.association.get("discarded_views", 0)}  # fmt: skip
        if self.warnings:
            out["warnings"] = list(self.warnings)
        return out

    def to_dict(self) -> dict[str, Any]:
        """Everything, JSON-ready (NaN -> null); per-frame and per-keypoint arrays as nested lists."""
        triangulated = np.isfinite(self.per_keypoint_px)
        return self.summary() | {
            "camera_names": list(self.camera_names),
            "keypoint_names": list(self.keypoint_names),
            "up_axis": self.up_axis,
            "world_rotation": self.world_rotation.tolist(),
            "settings": self.settings,
            "triangulated_fraction": rounded(float(triangulated.mean()), 4),
            "excluded_camera_views": int(self.cameras_excluded.sum()),
            "rejected_points": int(self.rejected.sum()),
            "per_camera_median_px": self.per_camera_median_px,
            "per_keypoint_median_px": self.per_keypoint_median_px,
            "per_frame_px": [rounded(v) for v in self.per_frame_px],
            "per_keypoint_px": [[rounded(v) for v in row] for row in self.per_keypoint_px],
            "cameras_used": self.cameras_used.tolist(),
            "frame_cameras": self.frame_cameras,
            "choice": self.choice,
            "association": self.association,
            "quality": self.quality,
            "notes": list(self.notes),
        }

    def write(self, path: str | os.PathLike[str]) -> None:
        """Write `to_dict()` as JSON (the CLI's `--report`)."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n", encoding="utf-8")
