"""Fuzzed uploads through the API, for every importer: 0 answers 5xx, and a job on any accepted upload either
succeeds or fails with a clear input reason (never an internal error). Seeded and bounded (well under 60 s on
2 cores): a few base files per format, each cut, bit-flipped and salted with NaN / inf / huge numbers."""

from __future__ import annotations

import json
import os
import random
import time
from pathlib import Path

import numpy as np
import pytest
from egosim.calibration import BodyCalibration
from egosim.io import write_output
from egosim.io.csv_table import write_csv
from egosim.session import save_session
from egosim.testing.motions import supine_motion

SHARED = Path(os.environ.get("EGOSIM_SHARED", Path(__file__).resolve().parents[2] / ".." / "shared")).resolve() / "data"
REAL = {  # small real files, used when the shared data is there
    "mot": "mocap_formats_c3d_trc_mot/pyomeca/inverse_kin.mot",
    "c3d": "mocap_formats_c3d_trc_mot/ezc3d/Optotrak.c3d",
    "bvh": "bvh_samples/test_freebvh.bvh",
    "nwb": "nwb_ndx_pose/ndx_pose_backcompat/0.3.0_poseestimation_one_camera.nwb",
}
TOKENS = [b"nan", b"inf", b"-inf", b"1e308", b"-1e300", b"NaN", b"0", b"-1", b"", b"\xff\xfe", b"1e999"]
MAX_JOBS = 25
BUDGET_S = float(os.environ.get("EGOSIM_FUZZ_BUDGET_S", "45"))


def base_files(folder: Path) -> dict[str, Path]:
    """One valid file per importer (generated; real shared files where present)."""
    folder.mkdir(parents=True, exist_ok=True)
    s = supine_motion(BodyCalibration.for_age(8.0), n_frames=24, fps=30.0, seed=5)
    out: dict[str, Path] = {}
    save_session(s, out.setdefault("egosim", folder / "canonical.npz"))
    write_output(s, out.setdefault("trc", folder / "walk.trc"))
    write_csv(s, out.setdefault("csv", folder / "walk.csv"))
    np.save(out.setdefault("npy", folder / "walk.npy"), s.positions * 1000)
    np.savez(out.setdefault("npz", folder / "walk.npz"), keypoints=np.concatenate([s.positions, s.confidence[..., None]], -1),
             fps=np.array(30.0), timestamps=s.timestamps)
    rng = np.random.default_rng(1)
    coco = {"categories": [{"id": 1, "name": "person", "keypoints": [f"k{i}" for i in range(17)]}],
            "images": [{"id": i, "file_name": f"f{i:04d}.png"} for i in range(6)],
            "annotations": [{"image_id": i, "category_id": 1, "num_keypoints": 17,
                             "keypoints": [float(v) for v in np.column_stack([rng.uniform(50, 400, (17, 2)), np.full(17, 2)]).ravel()]}
                            for i in range(6)]}
    (out.setdefault("coco", folder / "coco.json")).write_text(json.dumps(coco))
    vasc = np.zeros((1, 8, 2, 75))
    vasc[0, :, 0] = np.column_stack([rng.uniform(50, 400, (25, 2)), np.full(25, 0.9)]).ravel()
    np.savez(out.setdefault("vasc", folder / "allframedata.npz"), keypoints_array=vasc)
    for fmt, rel in REAL.items():
        if (SHARED / rel).is_file():
            out[fmt] = SHARED / rel
    return out


def mutations(src: bytes, rng: random.Random, n: int) -> list[bytes]:
    """Cut, flip bytes, swap numeric tokens for NaN / inf / huge values."""
    found = []
    for _ in range(n):
        data = bytearray(src)
        kind = rng.choice(("cut", "flip", "token", "token", "mix"))
        if kind in ("flip", "mix"):
            for _ in range(rng.randint(1, 12)):
                data[rng.randrange(len(data))] = rng.randrange(256)
        if kind in ("token", "mix"):
            for _ in range(rng.randint(1, 6)):
                at = rng.randrange(len(data))
                end = at
                while end < len(data) and chr(data[end]) in "0123456789.-e":
                    end += 1
                data[at:max(end, at + 1)] = rng.choice(TOKENS)
        if kind in ("cut", "mix"):
            data = data[: rng.randrange(1, len(data))]
        found.append(bytes(data))
    return found


def corpus(folder: Path, seed: int, per_file: int) -> list[tuple[str, str, bytes]]:
    """(format, file name, content) for every importer: the base file and `per_file` mutations of it."""
    rng = random.Random(seed)
    items = []
    for fmt, path in base_files(folder / "base").items():
        src = path.read_bytes()
        items.append((fmt, path.name, src))
        items += [(fmt, path.name, data) for data in mutations(src, rng, per_file)]
    return items


@pytest.fixture(scope="module")
def fuzz_server(tmp_path_factory, serve):
    from egosim.settings import Settings

    data_dir = tmp_path_factory.mktemp("egosim-fuzz")
    settings = Settings(data_dir=data_dir, broker_url=None, database_url=None, max_upload_bytes=8 * 1024 * 1024,
                        heartbeat_s=0.5, stale_after_s=3.0, workers=2)
    with serve(settings) as server:
        yield server


def test_fuzzed_uploads_never_5xx_and_their_jobs_never_fail_internally(fuzz_server, stick_plugin, tmp_path, wait_job):
    started = time.monotonic()
    items = corpus(tmp_path, seed=int(os.environ.get("EGOSIM_FUZZ_SEED", "19")), per_file=int(os.environ.get("EGOSIM_FUZZ_PER_FILE", "15")))
    statuses: dict[int, int] = {}
    jobs: list[tuple[str, str, str]] = []
    root = str(fuzz_server.settings.data_dir)
    with fuzz_server.client() as client:
        for fmt, name, data in items:
            if time.monotonic() - started > BUDGET_S:
                break
            r = client.post("/api/v1/sessions", files={"file": (name, data, "application/octet-stream")})
            statuses[r.status_code] = statuses.get(r.status_code, 0) + 1
            assert r.status_code < 500, (fmt, name, r.status_code, r.text)
            if r.status_code >= 400:
                detail = r.json()["detail"]
                assert isinstance(detail, str) and detail, (fmt, r.text)
                assert root not in detail and "/tmp" not in detail and "Traceback" not in detail, (fmt, detail)
                continue
            if len(jobs) < MAX_JOBS and not r.json()["duplicate"]:
                body = {"session_id": r.json()["id"], "embodiment": stick_plugin, "frames": {"stop": 40}}
                j = client.post("/api/v1/jobs", json=body)
                assert j.status_code == 202, (fmt, j.text)
                jobs.append((fmt, name, j.json()["id"]))
        for fmt, name, job_id in jobs:
            job = wait_job(client, job_id, timeout=60)
            error = job.get("error") or ""
            assert job["status"] == "succeeded" or not error.startswith("internal error"), (fmt, name, job)
            assert root not in error and "/tmp" not in error, (fmt, error)
    print("fuzz statuses", statuses, "jobs", len(jobs))
    accepted = statuses.get(201, 0)
    assert accepted >= 8 and sum(v for k, v in statuses.items() if 400 <= k < 500) >= 20, statuses
