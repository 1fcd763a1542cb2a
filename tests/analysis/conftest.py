"""Hand-made result folders for the invariance analysis: a `streams.mcap` written through egosim's own
`McapSink` (the same JSON schemas a plugin writes) and a minimal `report.json`, without any simulator."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from egosim.annotation.contacts import state_message
from egosim.annotation.topics import CONTACT_STATE_TOPIC
from egosim.streams import McapSink

FPS = 30.0


def write_result(
    folder: Path,
    embodiment: str,
    joints: np.ndarray,
    *,
    touch: list[dict] | None = None,
    images: np.ndarray | None = None,
    muscles: np.ndarray | None = None,
    extra: Callable[[McapSink, int, int], None] | None = None,
    proprioception: bool = True,
    fps: float = FPS,
    start_s: float = 0.0,
) -> Path:
    """A result folder: per frame `joints[t]` on /proprioception/joints (unless not `proprioception`; `joints`
    still sets the frame count), optional contact states (FrameState
    dicts), RGB `images[t]` on both eyes, muscle lengths; `extra(sink, t, t_ns)` writes anything else."""
    folder.mkdir(parents=True, exist_ok=True)
    n = len(joints)
    names = [f"j{i}" for i in range(joints.shape[1])]
    with McapSink(folder / "streams.mcap", {"plugin": embodiment}) as sink:
        for t in range(n):
            t_ns = int(round((start_s + t / fps) * 1e9))
            sink.write_points("/keypoints/input", t_ns, ["Nose"], np.array([[0.1, 0.2, 0.3]]))
            if proprioception:
                sink.write_joint_states("/proprioception/joints", t_ns, names, joints[t], np.zeros(len(names)))
            if muscles is not None:
                sink.write_json("/proprioception/muscles", t_ns, {"names": [f"m{i}" for i in range(muscles.shape[1])],
                                                                   "length_m": muscles[t].tolist()})  # fmt: skip
            if touch is not None:
                sink.write_json(CONTACT_STATE_TOPIC, t_ns, state_message(touch[t]), "egosim.ContactState")
            if images is not None:
                sink.write_image("/vision/left", t_ns, images[t], "eye_left")
                sink.write_image("/vision/right", t_ns, images[t][:, ::-1], "eye_right")
            if extra is not None:
                extra(sink, t, t_ns)
        counts = dict(sink.counts)
    report = {"embodiment": embodiment, "plugin_version": "0", "frames": n, "fps": fps, "streams": counts}
    (folder / "report.json").write_text(json.dumps(report))
    return folder


def smooth_motion(n: int, dims: int, seed: int) -> np.ndarray:
    """Random smooth joint trajectories (sums of slow sines)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FPS
    freq = rng.uniform(0.05, 0.6, size=(4, dims))
    phase = rng.uniform(0, 2 * np.pi, size=(4, dims))
    amp = rng.uniform(0.1, 0.6, size=(4, dims))
    return (amp[None] * np.sin(2 * np.pi * freq[None] * t[:, None, None] + phase[None])).sum(axis=1)


@pytest.fixture
def make_result():
    return write_result


@pytest.fixture
def motion():
    return smooth_motion
