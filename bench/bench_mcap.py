"""streams.mcap through the Foxglove SDK (today's `egosim.streams.McapSink`) against the JSON writer it replaced
(`bench/legacy_json_sink.py`, egosim before issue #15): file size and write time for the same streams.

    .venv/bin/python bench/bench_mcap.py [--embodiment mimo] [--frames A:B] [--repeat 3] [--json OUT]

One real job (`egosim.pipeline.run_retarget`, the bundled synthetic_infant sample, all modalities) runs with a
recording sink: every write call the pipeline and the plugin make is kept (arrays copied). The calls are then
replayed, in the same process and alternately, into

- the legacy JSON sink — the calls it knows, i.e. the streams a job wrote before (JSON everywhere, RawImage as
  base64 in JSON);
- today's sink with those same calls ("same streams": FrameTransforms, CompressedImage PNG, JSON with schemas);
- today's sink with every call ("full": plus the skeletons, the body's geometry, canonical touch, the error);
- today's sink, same streams, JPEG eyes (quality 90), and with raw eyes (`foxglove.RawImage` rgb8 protobuf).

Write time is process CPU time (`time.process_time`: compression happens in this thread, the SDK's zstd is told
to use no worker threads) over the replay alone, best of `--repeat`. Results: docs/benchmarks/mcap.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
SAMPLE = ROOT / "service" / "egosim" / "samples" / "synthetic_infant.npz"
LEGACY_METHODS = {"write_transforms", "write_json", "write_image", "write_joint_states", "write_points"}
#: topics today's pipeline adds through write_json (the legacy replay leaves them out with the new methods' calls)
NEW_JSON_TOPICS = {"/touch/regions", "/touch/locations", "/keypoints/error"}


def _copy(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, (list, tuple)) and value and isinstance(value[0], np.ndarray):
        return type(value)(v.copy() for v in value)
    return value


def record_job(embodiment: str, frames: tuple[int | None, int | None] | None, out: Path) -> tuple[list, dict]:
    """Run the job with a sink that keeps every write call; returns (calls, report)."""
    import egosim.pipeline as pipeline
    from egosim.session import load_session
    from egosim.streams import McapSink

    calls: list[tuple[str, tuple, dict]] = []

    class Recording(McapSink):
        pass

    for name in ("write_transforms", "write_json", "write_image", "write_joint_states", "write_points",
                 "write_skeleton", "write_scene"):  # fmt: skip
        def method(self, *args, _name=name, **kwargs):
            calls.append((_name, tuple(_copy(a) for a in args), {k: _copy(v) for k, v in kwargs.items()}))
            return getattr(McapSink, _name)(self, *args, **kwargs)

        setattr(Recording, name, method)
    original = pipeline.McapSink
    pipeline.McapSink = Recording
    try:
        report = pipeline.run_retarget(load_session(SAMPLE), embodiment, out, frames=frames, exports=())
    finally:
        pipeline.McapSink = original
    return calls, report


def _legacy_call(name: str, args: tuple, kwargs: dict) -> bool:
    if name not in LEGACY_METHODS:
        return False
    return not (name == "write_json" and args[0] in NEW_JSON_TOPICS)


def replay(make_sink, calls: list, select) -> tuple[float, int, int]:
    """(CPU seconds, file bytes, messages) of writing the selected calls into a fresh sink."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "streams.mcap"
        chosen = [c for c in calls if select(*c)]
        start = time.process_time()
        sink = make_sink(path)
        for name, args, kwargs in chosen:
            getattr(sink, name)(*args, **kwargs)
        sink.close()
        seconds = time.process_time() - start
        return seconds, path.stat().st_size, sum(sink.counts.values())


def main() -> None:
    from egosim.streams import McapSink
    from legacy_json_sink import LegacyJsonSink

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--embodiment", default="mimo")
    parser.add_argument("--frames", default=None, help="A:B, default the whole sample")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--json", type=Path, default=None)
    a = parser.parse_args()
    frames = None
    if a.frames:
        lo, hi = a.frames.split(":")
        frames = (int(lo) if lo else None, int(hi) if hi else None)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        calls, report = record_job(a.embodiment, frames, Path(tmp) / "job")
        job_seconds = time.perf_counter() - t0
    variants = {
        "legacy JSON (before #15)": (lambda p: LegacyJsonSink(p, {"plugin": a.embodiment}), _legacy_call),
        "foxglove-sdk, same streams": (lambda p: McapSink(p, {"plugin": a.embodiment}), _legacy_call),
        "foxglove-sdk, same streams, JPEG eyes": (lambda p: McapSink(p, {"plugin": a.embodiment}, image_format="jpeg"),
                                                  _legacy_call),
        "foxglove-sdk, same streams, raw eyes": (lambda p: McapSink(p, {"plugin": a.embodiment}, image_format="raw"),
                                                 _legacy_call),
        "foxglove-sdk, full (today's job)": (lambda p: McapSink(p, {"plugin": a.embodiment}), lambda *c: True),
    }  # fmt: skip
    best: dict[str, dict[str, float]] = {}
    for _ in range(max(1, a.repeat)):
        for label, (make, select) in variants.items():  # alternately, so load drifts hit all alike
            seconds, size, messages = replay(make, calls, select)
            row = best.setdefault(label, {"cpu_s": seconds, "bytes": size, "messages": messages})
            row["cpu_s"] = min(row["cpu_s"], seconds)
    base = best["legacy JSON (before #15)"]
    for row in best.values():
        row["size_ratio"] = row["bytes"] / base["bytes"]
        row["cpu_ratio"] = row["cpu_s"] / base["cpu_s"]
    result = {"embodiment": a.embodiment, "frames": report["frames"], "sample": SAMPLE.name,
              "job_seconds": round(job_seconds, 1), "calls": len(calls), "repeat": a.repeat, "variants": best}  # fmt: skip
    print(f"{a.embodiment}, {report['frames']} frames ({SAMPLE.name}), {len(calls)} write calls")
    print(f"{'variant':42} {'MB':>8} {'size ×':>7} {'CPU s':>7} {'CPU ×':>6} {'messages':>9}")
    for label, row in best.items():
        print(f"{label:42} {row['bytes'] / 1e6:8.2f} {row['size_ratio']:7.3f} {row['cpu_s']:7.2f} "
              f"{row['cpu_ratio']:6.2f} {int(row['messages']):9d}")  # fmt: skip
    if a.json:
        a.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
