"""The Pose2Sim demo videos (four calibrated cameras, 60 fps, 100 frames; cam02 is VP9) for the video tests and
benchmark. `scripts/dev setup` fetches the `pose2sim==0.10.49` wheel from PyPI (`pip download --no-deps`, 51 MB,
BSD-3-Clause) into a cache outside the repository and unpacks its `Pose2Sim/Demo_SinglePerson/videos/`; the
calibration, OpenPose JSON and reference TRC of the same trial are in `../shared/data/pose2sim_demo`.
"""

from __future__ import annotations

import os
from pathlib import Path

POSE2SIM_VERSION = "0.10.49"
CAMERAS = ("cam01", "cam02", "cam03", "cam04")


def video_cache() -> Path:
    """Where `scripts/dev setup` keeps them: $EGOSIM_VIDEO_CACHE, else $XDG_CACHE_HOME/egosim, else ~/.cache/egosim."""
    base = os.environ.get("EGOSIM_VIDEO_CACHE") or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "egosim"
    return Path(base) / f"pose2sim-{POSE2SIM_VERSION}" / "videos"


def demo_videos() -> list[Path] | None:
    """The four demo videos in camera order, or None when the setup step has not fetched them."""
    folder = video_cache()
    paths = [folder / f"{c}.mp4" for c in CAMERAS]
    return paths if all(p.is_file() for p in paths) else None


def require_demo_videos() -> list[Path]:
    """The demo videos, or skip (fail under EGOSIM_REQUIRE_SERVICES=1) naming the setup step."""
    from egosim.testing.services import unavailable

    paths = demo_videos()
    if paths is None:
        unavailable(f"the Pose2Sim demo videos are not in {video_cache()}; run `scripts/dev setup` (it fetches "
                    f"pose2sim=={POSE2SIM_VERSION} from PyPI once)")  # fmt: skip
    return paths  # type: ignore[return-value]


def require_mediapipe() -> None:
    """Skip (fail in CI) when the mediapipe estimator is not installed."""
    from egosim.testing.services import unavailable
    from egosim.video import registry

    registry.refresh()
    if "mediapipe" not in registry.available():
        info = {i.name: i for i in registry.discover()}.get("mediapipe")
        unavailable(f"the mediapipe pose estimator is unavailable ({info.error if info else 'not registered'}); "
                    "run `scripts/dev setup`")  # fmt: skip
