"""Pose-estimator discovery through entry points (group ``egosim.pose_estimators``), manifest first.

As for embodiments (`egosim.registry`): discovery imports only each estimator's manifest module; a broken
manifest, a missing required module or a duplicated name is listed with status "error", never a crash.
`EGOSIM_POSE_ESTIMATORS` (comma list) is an allow-list.
"""

from __future__ import annotations

import importlib.util
import os
import warnings
from dataclasses import dataclass
from functools import lru_cache
from importlib.metadata import EntryPoint, entry_points

from egosim.errors import InputError, PluginError
from egosim.video.estimator import ENTRY_POINT_GROUP, SUPPORTED_API_VERSIONS, EstimatorManifest, PoseEstimator

DEFAULT_ESTIMATOR = "mediapipe"


@dataclass(frozen=True)
class EstimatorInfo:
    name: str
    status: str  # "ok" | "error" | "disabled"
    manifest: EstimatorManifest | None = None
    error: str | None = None
    distribution: str | None = None

    @property
    def version(self) -> str:
        return self.manifest.version if self.manifest else "?"

    def to_dict(self) -> dict[str, object]:
        data: dict[str, object] = {"name": self.name, "version": self.version, "status": self.status,
                                   "distribution": self.distribution}  # fmt: skip
        if self.manifest:
            data |= {k: v for k, v in self.manifest.to_dict().items() if k not in data}
        if self.error:
            data["error"] = self.error
        return data


def _inspect(ep: EntryPoint) -> EstimatorInfo:
    dist = ep.dist.name if ep.dist else None
    try:
        manifest = ep.load()
    except Exception as exc:  # a broken estimator is listed, never a crash
        return EstimatorInfo(ep.name, "error", error=f"cannot load manifest {ep.value}: {type(exc).__name__}: {exc}",
                             distribution=dist)  # fmt: skip
    if not isinstance(manifest, EstimatorManifest):
        return EstimatorInfo(ep.name, "error", error=f"{ep.value} is not an egosim.video.estimator.EstimatorManifest",
                             distribution=dist)  # fmt: skip
    if manifest.name != ep.name:
        return EstimatorInfo(ep.name, "error", manifest,
                             f"manifest name {manifest.name!r} differs from entry point {ep.name!r}", dist)  # fmt: skip
    if manifest.api_version not in SUPPORTED_API_VERSIONS:
        return EstimatorInfo(ep.name, "error", manifest, f"estimator API version {manifest.api_version}, egosim "
                             f"speaks {list(SUPPORTED_API_VERSIONS)}", dist)  # fmt: skip
    missing = [m for m in manifest.requires if importlib.util.find_spec(m) is None]
    if missing:
        hint = f"; {manifest.install_hint}" if manifest.install_hint else ""
        return EstimatorInfo(ep.name, "error", manifest, f"missing required module(s): {', '.join(missing)}{hint}", dist)
    return EstimatorInfo(ep.name, "ok", manifest, distribution=dist)


@lru_cache(maxsize=1)
def discover() -> tuple[EstimatorInfo, ...]:
    """Every pose estimator registered in the environment, in name order (cached; see `refresh`)."""
    allowed = {p.strip() for p in os.environ.get("EGOSIM_POSE_ESTIMATORS", "").split(",") if p.strip()} or None
    found: dict[str, EstimatorInfo] = {}
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        if ep.name in found:
            warnings.warn(f"egosim pose estimator {ep.name!r} is registered twice; keeping the first", RuntimeWarning,
                          stacklevel=2)  # fmt: skip
            continue
        info = _inspect(ep)
        if allowed is not None and ep.name not in allowed:
            info = EstimatorInfo(ep.name, "disabled", info.manifest, "not in EGOSIM_POSE_ESTIMATORS", info.distribution)
        found[ep.name] = info
    return tuple(found.values())


def refresh() -> tuple[EstimatorInfo, ...]:
    discover.cache_clear()
    return discover()


def available() -> list[str]:
    return [p.name for p in discover() if p.status == "ok"]


def get(name: str) -> EstimatorInfo:
    """The estimator called `name`, or an InputError naming the available ones (exit 2)."""
    for info in discover():
        if info.name == name:
            if info.status != "ok":
                raise InputError(f"pose estimator {name!r} is unavailable ({info.error}); available: "
                                 f"{', '.join(available()) or 'none'}")  # fmt: skip
            return info
    raise InputError(f"unknown pose estimator {name!r}; available: {', '.join(available()) or 'none'}")


def load(name: str) -> type[PoseEstimator]:
    """Import the runtime class of estimator `name`."""
    info = get(name)
    assert info.manifest is not None
    try:
        return info.manifest.load()
    except Exception as exc:
        raise PluginError(f"pose estimator {name!r} failed to import its runtime: {type(exc).__name__}: {exc}") from exc
