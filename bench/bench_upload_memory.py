"""Benchmark: the API server's peak memory while it accepts a large session upload (#19: ≤ 2 × upload + 200 MB).

Run: .venv/bin/python bench/bench_upload_memory.py [--megabytes 10,100,200]

For each size, a fresh `egosim serve` (embedded SQLite, in-process worker) gets one canonical `.npz` session of
about that many bytes (a supine motion with keypoint noise, so it hardly compresses), streamed by httpx. The
server's peak resident memory (VmHWM) is read before the upload (after start-up) and after the 201; the table
gives the file size, the peak and its growth, and whether the peak (start-up included) is within the target. Jobs are not run: this is the upload path only.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_load import make_key, served  # a sibling benchmark's server helpers

BYTES_PER_FRAME = 25 * 3 * 8 + 25 * 8 + 8  # float64 positions, confidence and a timestamp


def big_session(path: Path, megabytes: float) -> Path:
    from egosim.calibration import BodyCalibration
    from egosim.session import save_session
    from egosim.testing.motions import supine_motion

    frames = int(megabytes * 1e6 / BYTES_PER_FRAME)
    base = supine_motion(BodyCalibration.for_age(6.0), n_frames=600, fps=30.0, seed=1)
    reps = -(-frames // len(base.positions))
    session = replace(
        base,
        positions=np.tile(base.positions, (reps, 1, 1))[:frames]
        + np.random.default_rng(0).normal(0, 1e-3, (frames, *base.positions.shape[1:])),
        confidence=np.tile(base.confidence, (reps, 1))[:frames],
        timestamps=np.arange(frames) / base.fps,
    )
    save_session(session, path)
    return path


def peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmHWM in /proc status (Linux only)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megabytes", default="10,100,200", help="comma list of upload sizes")
    args = parser.parse_args(argv)
    rows = []
    for megabytes in (float(x) for x in args.megabytes.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            root = Path(tmp)
            path = big_session(root / "big.npz", megabytes)
            size_mb = path.stat().st_size / 1e6
            env = {"EGOSIM_DATA_DIR": str(root / "data"), "EGOSIM_MAX_UPLOAD_BYTES": str(4 * 1024**3)}
            with served(env, root / "serve.log") as (url, pid):
                key = make_key(f"sqlite:///{root / 'data' / 'egosim.sqlite3'}")
                before = peak_rss_mb(pid)
                started = time.perf_counter()
                with path.open("rb") as handle:
                    response = httpx.post(f"{url}/api/v1/sessions", headers={"X-API-Key": key},
                                          files={"file": (path.name, handle)}, timeout=600)  # fmt: skip
                seconds = time.perf_counter() - started
                after = peak_rss_mb(pid)
            if response.status_code != 201:
                raise SystemExit(f"{megabytes} MB: HTTP {response.status_code}: {response.text[:300]}")
            target = 2 * size_mb + 200
            rows.append(f"| {size_mb:.0f} | {response.json()['frames']} | {seconds:.1f} | {before:.0f} | {after:.0f} | "
                        f"{after - before:.0f} | {target:.0f} | {'yes' if after <= target else 'no'} |")  # fmt: skip
    print("| upload MB | frames | seconds | peak RSS before MB | peak RSS after MB | growth MB | target (2 × size + 200) MB "
          "| peak within target |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
