"""Video tests: sockets are blocked in every test here (a stray model download fails), the demo videos come
from the cache `scripts/dev setup` fills, and small synthetic videos are written with PyAV."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from egosim.testing.pose_conformance import no_network  # noqa: F401 - fixture
from egosim.testing.video_data import require_demo_videos, require_mediapipe

SHARED = Path(os.environ.get("EGOSIM_SHARED", Path(__file__).resolve().parents[2] / ".." / "shared")).resolve()
DEMO = SHARED / "data" / "pose2sim_demo" / "S00_Demo_Session"
TRIAL = DEMO / "S00_P00_SingleParticipant" / "S00_P00_T01_BalancingTrial"
CALIBRATION = DEMO / "S00_Calibration" / "Calib_qualisys.toml"


@pytest.fixture(autouse=True)
def _offline(no_network):  # noqa: F811 - the imported fixture, used by name
    yield


def offline_env() -> dict[str, str]:
    """The environment for `egosim` subprocesses: every HTTP(S) request goes to a closed local port, so a model
    download in the child fails too (the socket patch above only covers this process)."""
    env = dict(os.environ)
    for key in ("HTTP_PROXY", "HTTPS_PROXY", "http_proxy", "https_proxy", "ALL_PROXY", "all_proxy"):
        env[key] = "http://127.0.0.1:9"
    env.pop("NO_PROXY", None)
    env.pop("no_proxy", None)
    return env


@pytest.fixture(scope="session")
def demo_videos() -> list[Path]:
    return require_demo_videos()


@pytest.fixture(scope="session")
def mediapipe_ready() -> None:
    require_mediapipe()


@pytest.fixture(scope="session")
def demo_trial() -> Path:
    from egosim.testing.services import unavailable

    if not (TRIAL / "pose").is_dir():
        unavailable(f"the Pose2Sim demo is not at {DEMO} (set EGOSIM_SHARED to the shared data folder)")
    return TRIAL


def write_video(path: Path, frames: list[np.ndarray], *, codec: str = "libx264", fps: int = 30,
                pts: list[int] | None = None, time_base=None) -> Path:  # fmt: skip
    """Encode RGB frames with PyAV (optionally with explicit presentation times in `time_base` units)."""
    from fractions import Fraction

    import av

    h, w = frames[0].shape[:2]
    with av.open(str(path), mode="w") as out:
        stream = out.add_stream(codec, rate=fps)
        stream.width, stream.height = w, h
        stream.pix_fmt = "yuv420p"
        if time_base is not None:
            stream.time_base = time_base
        if codec == "libx264":
            stream.options = {"preset": "ultrafast", "bf": "0"}
        for i, rgb in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
            if pts is not None:
                frame.pts = pts[i]
                frame.time_base = time_base or Fraction(1, fps)
            for packet in stream.encode(frame):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    return path
