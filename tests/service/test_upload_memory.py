"""Session uploads in bounded memory (#19, #20), measured on a real `egosim serve` process: its peak RSS (VmHWM)
grows by far less than the session's arrays while it accepts a canonical session that inflates to ~140 MB, and
small files that expand hugely are refused before they are inflated."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest
from egosim.testing.services import free_port

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_embedded_restart import _serve  # the same way of starting `egosim serve`

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="Linux /proc")]

FRAMES = 200_000  # 200 000 × (600 + 100 + 8) bytes = 142 MB of arrays once inflated


def _peak_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmHWM")


def _still_session(path: Path) -> Path:
    """A valid canonical session whose body hardly moves: a few hundred KB on the wire, 142 MB of arrays."""
    from egosim.keypoints import BODY_25
    from egosim.session import FORMAT_TAG

    pose = np.linspace(0.0, 0.5, 75).reshape(1, 25, 3)
    meta = {"format": FORMAT_TAG, "fps": 30.0, "source_format": "egosim", "subject": {"age_months": 6}, "provenance": {},
            "notes": []}  # fmt: skip
    with open(path, "wb") as fh:
        np.savez_compressed(fh, meta=np.array(json.dumps(meta)), positions=np.tile(pose, (FRAMES, 1, 1)),
                            confidence=np.ones((FRAMES, 25), np.float32), timestamps=np.arange(FRAMES) / 30.0,
                            names=np.array(BODY_25))  # fmt: skip
    return path


def test_server_memory_stays_bounded_while_it_imports_a_large_session(tmp_path, egosim_cli, new_session_file, upload_file):
    big = _still_session(tmp_path / "still.npz")
    inflated_mb = FRAMES * (25 * 3 * 8 + 25 * 4 + 8) / 2**20
    env = {k: v for k, v in os.environ.items() if not k.startswith("EGOSIM_")} | {"EGOSIM_DATA_DIR": str(tmp_path / "data")}
    created = subprocess.run([*egosim_cli, "keys", "create", "--lab", "memory-lab"], env=env, capture_output=True, text=True)
    assert created.returncode == 0, created.stderr
    key = created.stdout.strip().splitlines()[-1]
    port = free_port()
    with open(tmp_path / "serve.log", "ab") as log:
        server = _serve(egosim_cli, env, port, log)
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", headers={"X-API-Key": key}, timeout=300) as client:
                warm = upload_file(client, new_session_file(60, seed=11))  # the importers' modules loaded
                assert warm.status_code == 201, warm.text
                before = _peak_mb(server.pid)
                answer = upload_file(client, big)
                after = _peak_mb(server.pid)
                assert answer.status_code == 201, answer.text
                assert answer.json()["frames"] == FRAMES
                stored = client.get(f"/api/v1/sessions/{answer.json()['id']}").json()
                assert stored["frames"] == FRAMES and stored["age_months"] == 6
        finally:
            server.terminate()
            server.wait(timeout=30)
    # The whole-array import held the positions at least once (≥ 1 × the arrays, 1.5–2 × at its peak); the chunked
    # one holds a few 8 MB chunks. Half the arrays is far above the chunks and far below the old figure.
    growth = after - before
    assert growth < inflated_mb / 2, f"peak RSS grew {growth:.0f} MB importing {inflated_mb:.0f} MB of arrays"


def test_small_files_that_expand_hugely_are_refused_before_they_are_inflated(tmp_path, egosim_cli, upload_file):
    """A 190 KB generic `.npz` of uint8 keypoints that the importer would widen to 1.5 GB of float64 (it took the
    server 6.4 GB and 50 s before being refused for its missing frame rate), and an NWB file whose datasets
    declare 320 MB but store no chunks: both 422 at once, naming the limit, with little memory."""
    import h5py

    bomb = tmp_path / "keypoints.npz"
    with open(bomb, "wb") as fh:
        np.savez_compressed(fh, keypoints=np.ones((1_900_000, 25, 4), np.uint8))
    sparse = tmp_path / "pose.nwb"
    with h5py.File(sparse, "w") as h5:
        group = h5.create_group("processing/behavior/PoseEstimation")
        group.attrs["neurodata_type"] = "PoseEstimation"
        for part in ("nose", "left_shoulder", "right_shoulder", "left_hip", "right_hip"):
            series = group.create_group(part)
            series.attrs["neurodata_type"] = "PoseEstimationSeries"
            series.create_dataset("data", shape=(2_000_000, 3), dtype="f8", chunks=(65536, 3), compression="gzip")
            series.create_dataset("confidence", shape=(2_000_000,), dtype="f8", chunks=(65536,), compression="gzip")
    env = {k: v for k, v in os.environ.items() if not k.startswith("EGOSIM_")} | {"EGOSIM_DATA_DIR": str(tmp_path / "data")}
    created = subprocess.run([*egosim_cli, "keys", "create", "--lab", "bomb-lab"], env=env, capture_output=True, text=True)
    key = created.stdout.strip().splitlines()[-1]
    port = free_port()
    with open(tmp_path / "serve.log", "ab") as log:
        server = _serve(egosim_cli, env, port, log)
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", headers={"X-API-Key": key}, timeout=300) as client:
                before = _peak_mb(server.pid)
                answers = [upload_file(client, bomb), upload_file(client, sparse)]
                after = _peak_mb(server.pid)
        finally:
            server.terminate()
            server.wait(timeout=30)
    for answer, name in zip(answers, ("keypoints.npz", "pose.nwb"), strict=True):
        assert answer.status_code == 422, answer.text
        detail = answer.json()["detail"]
        assert name in detail and "MiB egosim accepts; split the session" in detail, detail
    assert "as float64" in answers[0].json()["detail"]
    assert after - before < 100, f"refusing them took {after - before:.0f} MB"
