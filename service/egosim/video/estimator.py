"""The pose-estimator plugin contract (entry-point group ``egosim.pose_estimators``; CONTRACT §11). Standard
library only, like `egosim.plugin`: listing estimators imports no model, no numpy, no video library.

A pose-estimator plugin is a distribution that registers a `EstimatorManifest` in a light module::

    [project.entry-points."egosim.pose_estimators"]
    mediapipe = "egosim_mediapipe.manifest:MANIFEST"

The manifest names its runtime class as ``"package.module:Class"``, imported only when a video is processed
(`EstimatorManifest.load`). The runtime subclasses `PoseEstimator`:

1. ``__init__(options)`` loads the model (options are checked against the manifest's ``default_options``);
2. ``process(rgb, timestamp_s)`` is called once per decoded frame, **in presentation order** (tracking
   estimators may use the previous frames), with an (H, W, 3) uint8 RGB array already turned upright (rotation
   metadata applied) and the frame's presentation time in seconds; it returns a `PoseFrame` with the one person
   it follows in canonical BODY_25 order — (25, 2) pixels (x right, y down, pixel centres at integers, NaN =
   not seen) and (25,) confidence in [0, 1] — or None when nobody is in the frame;
3. ``close()`` releases the model (always called).

Estimators must work **offline**: a model is shipped in a package, never downloaded at run time (the
conformance suite, `egosim.testing.pose_conformance`, blocks sockets while it runs one).
"""

from __future__ import annotations

import abc
import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

ENTRY_POINT_GROUP = "egosim.pose_estimators"
API_VERSION = 1
SUPPORTED_API_VERSIONS = (1,)
#: The keypoint set every estimator returns (egosim.keypoints.BODY_25, in that order).
KEYPOINT_SET = "BODY_25"
N_KEYPOINTS = 25


@dataclass(frozen=True)
class EstimatorManifest:
    """What egosim knows about a pose estimator without importing its model."""

    name: str
    version: str
    runtime: str  # "package.module:Class", a subclass of PoseEstimator, imported lazily
    display_name: str = ""
    description: str = ""
    #: what the estimator natively detects (e.g. "mediapipe33"); the runtime maps it onto BODY_25
    native_skeleton: str = ""
    #: BODY_25 names the estimator can ever fill (others stay missing)
    keypoints: tuple[str, ...] = ()
    #: importable top-level modules the runtime needs; missing ones make the estimator's status "error"
    requires: tuple[str, ...] = ()
    #: documented options with their defaults (JSON-able)
    default_options: Mapping[str, Any] = field(default_factory=dict)
    #: how to install what `requires` names, shown when it is missing
    install_hint: str = ""
    api_version: int = API_VERSION

    def __post_init__(self) -> None:
        if ":" not in self.runtime:
            raise ValueError(f"pose estimator {self.name!r}: runtime must be 'package.module:Class', got {self.runtime!r}")
        if not self.name or not self.version:
            raise ValueError("a pose estimator manifest needs a name and a version")

    def load(self) -> type[PoseEstimator]:
        """Import the runtime class (this is where the model library gets imported)."""
        module_name, _, attr = self.runtime.partition(":")
        cls = getattr(importlib.import_module(module_name), attr)
        if not (isinstance(cls, type) and issubclass(cls, PoseEstimator)):
            raise TypeError(f"pose estimator {self.name!r}: {self.runtime} is not an egosim PoseEstimator subclass")
        return cls

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "version": self.version,
            "display_name": self.display_name or self.name,
            "description": self.description,
            "native_skeleton": self.native_skeleton,
            "keypoints": list(self.keypoints),
            "default_options": dict(self.default_options),
            "api_version": self.api_version,
        }


@dataclass
class PoseFrame:
    """One frame's person: (25, 2) pixels and (25,) confidence, BODY_25 order (numpy arrays or nested lists)."""

    pixels: Any
    confidence: Any


class PoseEstimator(abc.ABC):
    """Base class of every pose-estimator runtime. Subclasses set `manifest` and implement `process`."""

    manifest: ClassVar[EstimatorManifest]

    def __init__(self, options: Mapping[str, Any] | None = None) -> None:
        merged = dict(self.manifest.default_options)
        unknown = set(options or {}) - set(merged)
        if unknown:
            from egosim.errors import InputError

            raise InputError(
                f"unknown option(s) {sorted(unknown)} for pose estimator {self.manifest.name!r}; "
                f"known: {sorted(merged) or 'none'}"
            )
        merged.update(options or {})
        self.options = merged

    @abc.abstractmethod
    def process(self, rgb: Any, timestamp_s: float) -> PoseFrame | None:
        """The person in this upright RGB frame (frames arrive in presentation order), or None."""

    def close(self) -> None:  # noqa: B027 - optional hook, deliberately not abstract
        """Release the model (called in all cases)."""

    def __enter__(self) -> PoseEstimator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
