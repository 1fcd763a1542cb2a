"""Benchmark: batch throughput with 1, 2, 4 … Celery worker processes (#13, #20) — the ratio is what scaling out buys.

Run: .venv/bin/python bench/bench_batch.py [--sessions 6] [--frames 300] [--embodiment mimo] [--workers 1,2]
                                           [--storage local|s3]

For each worker count, the API (in this process) on a fresh PostgreSQL schema and the shared Redis (queues of
its own), that many `egosim worker --concurrency 1` processes, and one batch of --sessions different synthetic
sessions (--frames frames each) × --embodiment with proprioception only, submitted through POST /api/v1/batches;
the time from submission until every job succeeded. Prints a markdown table with jobs/minute and the ratio to the
first worker count. Needs PostgreSQL and Redis (EGOSIM_TEST_POSTGRES_URL, EGOSIM_TEST_REDIS_URL).
`--storage s3`: sessions and artifacts in a SeaweedFS bucket (a `weed server` this benchmark starts, as the tests
do: tests/service/conftest.py `SeaweedFS`) instead of the local data dir; a fresh bucket per worker count.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_faults import POSTGRES_URL, Stack  # the sibling benchmark's API + worker topology
from egosim.testing.services import postgres_schema

REDIS_URL = os.environ.get("EGOSIM_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")
ROOT = Path(__file__).resolve().parents[1]


def sessions(directory: Path, count: int, frames: int) -> list[Path]:
    from egosim.calibration import BodyCalibration
    from egosim.session import save_session
    from egosim.testing.motions import supine_motion

    out = []
    for seed in range(count):
        path = directory / f"infant{seed}.npz"
        save_session(supine_motion(BodyCalibration.for_age(6.0), n_frames=frames, fps=30.0, seed=seed), path)
        out.append(path)
    return out


def seaweedfs(folder: Path):  # tests/service/conftest.py's SeaweedFS, started
    import importlib.util

    spec = importlib.util.spec_from_file_location("egosim_test_conftest", ROOT / "tests" / "service" / "conftest.py")
    conftest = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = conftest
    spec.loader.exec_module(conftest)
    for name, value in (("AWS_ACCESS_KEY_ID", "egosim-test"), ("AWS_SECRET_ACCESS_KEY", "egosim-test"),
                        ("AWS_REGION", "us-east-1")):
        os.environ.setdefault(name, value)  # workers inherit them (Stack passes the environment on)
    store = conftest.SeaweedFS(folder)
    store.start()
    return store


def run(workers: int, files: list[Path], embodiment: str, root: Path, store=None) -> float:
    overrides = {"storage_url": f"s3://{store.new_bucket()}/batch", "s3_endpoint_url": store.endpoint} if store else {}
    overrides["requeue_after_s"] = "600"  # the fault bench's 2 s would re-send jobs that are only waiting their turn
    with postgres_schema(POSTGRES_URL, "egosim_batch") as url, Stack(root / f"w{workers}", url, REDIS_URL, **overrides) as stack:
        for _ in range(workers):
            stack.start_worker()
        ids = [stack.upload(path) for path in files]
        deadline = time.monotonic() + 120  # the clock starts once every worker consumes (Celery's "ready." line)
        while not all(log.exists() and " ready." in log.read_text(errors="replace") for log in stack.logs):
            if time.monotonic() > deadline:
                raise SystemExit(f"workers not ready: {stack.worker_logs()[-2000:]}")
            time.sleep(0.2)
        started = time.perf_counter()
        response = stack.http.post("/api/v1/batches", json={"session_ids": ids, "embodiments": [embodiment],
                                                             "modalities": ["proprioception"]})  # fmt: skip
        if response.status_code != 202:
            raise SystemExit(f"batch refused: {response.status_code} {response.text[:300]}")
        batch = response.json()["id"]
        deadline = time.monotonic() + 1800
        while True:
            state = stack.http.get(f"/api/v1/batches/{batch}").json()
            if state["status"] not in ("queued", "running"):
                break
            if time.monotonic() > deadline:
                raise SystemExit(f"batch did not finish in 30 minutes: {state}")
            time.sleep(0.2)
        seconds = time.perf_counter() - started
        if state["status"] != "succeeded":
            raise SystemExit(f"batch {state['status']}: {stack.worker_logs()[-2000:]}")
        return seconds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=6)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--embodiment", default="mimo")
    parser.add_argument("--workers", default="1,2", help="comma list of worker process counts")
    parser.add_argument("--storage", default="local", choices=["local", "s3"], help="s3: a SeaweedFS it starts")
    args = parser.parse_args(argv)
    counts = [int(x) for x in args.workers.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        files = sessions(root, args.sessions, args.frames)
        store = seaweedfs(root / "weed") if args.storage == "s3" else None
        try:
            times = {w: run(w, files, args.embodiment, root, store) for w in counts}
        finally:
            if store is not None:
                store.stop()
    base = times[counts[0]]
    print(f"{args.sessions} sessions × {args.embodiment} ({args.frames} frames, proprioception), storage "
          f"{args.storage}, load average {os.getloadavg()[0]:.1f} at the end; {os.cpu_count()} CPUs")  # fmt: skip
    print("| worker processes | batch seconds | jobs per minute | throughput ratio |")
    print("|---|---|---|---|")
    for w in counts:
        print(f"| {w} | {times[w]:.1f} | {60 * args.sessions / times[w]:.1f} | {base / times[w]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
