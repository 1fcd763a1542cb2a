"""Benchmark: the API server's peak memory and throughput while it accepts session uploads (#19: peak RSS
≤ 2 × upload + 200 MB; #20: a ~1 GB session upload on both storage backends), and what small compressed files
that expand hugely (decompression bombs) cost it.

    .venv/bin/python bench/bench_upload_memory.py [--megabytes 10,200,1000] [--backends local,s3] [--bombs]
        [--label after] [--write-docs]

For each size and backend, a fresh `egosim serve` (embedded SQLite, in-process worker; `s3` = a SeaweedFS
`weed server` started here, as bench_storage.py does) gets one canonical `.npz` session of about that many
bytes (a supine motion with keypoint noise, so it hardly compresses), streamed by httpx. The server's peak
resident memory (VmHWM of its process) is read after start-up and after the answer, and its CPU time
(utime + stime) around the request. EGOSIM_MAX_UPLOAD_BYTES and EGOSIM_MAX_ARRAY_BYTES are raised to 8 GiB for
these rows (the default array limit, 256 MiB, refuses sessions above ~380 000 frames). `--bombs` adds small
files that declare (or decompress to) hundreds of MB, under the default limits: what matters there is the
answer (4xx, or 201 for a valid one) and the memory it cost. Generated files are cached in `--cache`.

Results are kept per `--label` in docs/benchmarks/upload-memory.json (run once at the old commit with
`--label before`, once with `--label after`); `--write-docs` regenerates, from that file, the tables between the
`<!-- upload-memory ... -->` markers in docs/benchmarks/storage.md and the summary between the
`<!-- upload-memory-summary ... -->` markers in docs/reliability.md.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import sys
import tempfile
import time
import uuid
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_load import make_key, served  # a sibling benchmark's server helpers

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

BYTES_PER_FRAME = 25 * 3 * 8 + 25 * 4 + 8  # float64 positions, float32 confidence and a float64 timestamp
RESULTS = ROOT / "docs" / "benchmarks" / "upload-memory.json"
STORAGE_MD = ROOT / "docs" / "benchmarks" / "storage.md"
RELIABILITY_MD = ROOT / "docs" / "reliability.md"
BIG_LIMITS = {"EGOSIM_MAX_UPLOAD_BYTES": str(8 * 1024**3), "EGOSIM_MAX_ARRAY_BYTES": str(8 * 1024**3)}


def big_session(path: Path, megabytes: float) -> Path:
    """A canonical session of about `megabytes` MB on disk: the supine sample motion tiled, with 1 mm noise."""
    from egosim.calibration import BodyCalibration
    from egosim.session import save_session
    from egosim.testing.motions import supine_motion

    frames = int(megabytes * 1e6 / BYTES_PER_FRAME)
    base = supine_motion(BodyCalibration.for_age(6.0), n_frames=600, fps=30.0, seed=1)
    reps = -(-frames // len(base.positions))
    positions = np.tile(base.positions, (reps, 1, 1))[:frames]
    positions += np.random.default_rng(0).normal(0, 1e-3, positions.shape)
    session = replace(base, positions=positions, confidence=np.tile(base.confidence, (reps, 1))[:frames],
                      timestamps=np.arange(frames) / base.fps)  # fmt: skip
    save_session(session, path)
    return path


def big_csv(path: Path, megabytes: float) -> Path:
    """An egosim-layout CSV (time + Name_x/_y/_z per BODY_25 keypoint, 5 decimals) of about `megabytes` MB."""
    from egosim.keypoints import BODY_25

    frames = int(megabytes * 1e6 / 645)  # ~645 bytes a row
    rng = np.random.default_rng(0)
    base = rng.normal(0, 0.2, 75)
    with open(path, "w") as fh:
        fh.write(",".join(["time"] + [f"{n}_{a}" for n in BODY_25 for a in "xyz"]) + "\n")
        for start in range(0, frames, 10_000):
            block = base + rng.normal(0, 1e-3, (min(10_000, frames - start), 75))
            np.savetxt(fh, np.hstack([(np.arange(start, start + len(block)) / 30.0)[:, None], block]), delimiter=",",
                       fmt="%.5f")  # fmt: skip
    return path


def _savez(path: Path, **arrays) -> Path:
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return path


def bombs(folder: Path) -> list[tuple[str, Path, float]]:
    """(what, file, MB it declares or decompresses to): small files that expand hugely, under default limits."""
    from egosim.keypoints import BODY_25

    out = []
    t = 300_000  # within the default 256 MiB: 300 000 canonical frames decompress to 212 MB
    meta = json.dumps({"format": "egosim-session-v1", "fps": 30.0, "source_format": "egosim", "subject": {},
                       "provenance": {}, "notes": []})  # fmt: skip
    still = np.tile(np.linspace(0, 0.5, 75).reshape(1, 25, 3), (t, 1, 1))  # a body that never moves
    path = folder / "canonical-still.npz"
    if not path.exists():
        _savez(path, meta=np.array(meta), positions=still, confidence=np.ones((t, 25), np.float32),
               timestamps=np.arange(t) / 30.0, names=np.array(BODY_25))  # fmt: skip
    out.append(("canonical `.npz`, 300 000 still frames (valid)", path, t * BYTES_PER_FRAME / 1e6))
    del still
    big = 1_900_000  # over the default 256 MiB, under MAX_FRAMES
    path = folder / "canonical-over-limit.npz"
    if not path.exists():
        _savez(path, meta=np.array(meta), positions=np.zeros((big, 25, 3)), confidence=np.ones((big, 25), np.float32),
               timestamps=np.arange(big) / 30.0, names=np.array(BODY_25))  # fmt: skip
    out.append(("canonical `.npz` of zeros, 1 900 000 frames (over the limit)", path, big * BYTES_PER_FRAME / 1e6))
    path = folder / "generic-uint8.npz"  # 190 MB of uint8, which the generic importer widens to float64
    if not path.exists():
        _savez(path, keypoints=np.ones((big, 25, 4), np.uint8))
    out.append(("generic `.npz`, (1 900 000, 25, 4) uint8 keypoints", path, big * 100 / 1e6))
    path = folder / "vasc-zeros.npz"  # VASC: (videos, frames, people, 75) float64 of zeros, 216 MB
    if not path.exists():
        _savez(path, keypoints_array=np.zeros((1, 30_000, 12, 75)))
    out.append(("VASC `.npz`, (1, 30 000, 12, 75) float64 zeros", path, 30_000 * 12 * 75 * 8 / 1e6))
    path = folder / "nwb-sparse.nwb"  # HDF5 datasets that declare 1.2 GB but store no chunks (fill value)
    if not path.exists():
        import h5py

        with h5py.File(path, "w") as h5:
            group = h5.create_group("processing/behavior/PoseEstimation")
            group.attrs["neurodata_type"] = "PoseEstimation"
            for part in ("nose", "left_shoulder", "right_shoulder", "left_hip", "right_hip"):
                series = group.create_group(part)
                series.attrs["neurodata_type"] = "PoseEstimationSeries"
                data = series.create_dataset("data", shape=(2_000_000, 3), dtype="f8", chunks=(65536, 3),
                                             compression="gzip", fillvalue=0.5)  # fmt: skip
                data.attrs["unit"] = "m"
                series.create_dataset("confidence", shape=(2_000_000,), dtype="f8", chunks=(65536,),
                                      compression="gzip", fillvalue=1.0)  # fmt: skip
                series.create_dataset("starting_time", data=0.0).attrs["rate"] = 30.0
    out.append(("NWB, 5 series declaring (2 000 000, 3) float64, no chunks stored", path, 5 * 2_000_000 * 32 / 1e6))
    return out


def status(pid: int) -> dict[str, float]:
    values = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(("VmHWM:", "VmRSS:")):
            values[line.split(":")[0]] = int(line.split()[1]) / 1024
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    values["cpu_s"] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return values


def peak_rss_mb(pid: int) -> float:
    return status(pid)["VmHWM"]


def upload(path: Path, env: dict[str, str], folder: Path) -> dict:
    """One fresh `egosim serve` with `env`, one upload of `path`: the answer, seconds, peak RSS and CPU."""
    with served(env, folder / "serve.log") as (url, pid):
        key = make_key(env.get("EGOSIM_DATABASE_URL") or f"sqlite:///{folder / 'data' / 'egosim.sqlite3'}")
        before = status(pid)
        started = time.perf_counter()
        with path.open("rb") as handle:
            response = httpx.post(f"{url}/api/v1/sessions", headers={"X-API-Key": key},
                                  files={"file": (path.name, handle)}, timeout=3600)  # fmt: skip
        seconds = time.perf_counter() - started
        after = status(pid)
    size_mb = path.stat().st_size / 1e6
    body = response.json() if response.headers.get("content-type", "").startswith("application/json") else {}
    return {"file_mb": round(size_mb, 3), "status": response.status_code, "frames": body.get("frames"),
            "detail": str(body.get("detail", ""))[:160] or None, "seconds": round(seconds, 2),
            "mb_per_s": round(size_mb / seconds, 1) if seconds else None,
            "server_cpu_s": round(after["cpu_s"] - before["cpu_s"], 2),
            "peak_before_mb": round(before["VmHWM"]), "peak_after_mb": round(after["VmHWM"]),
            "growth_mb": round(after["VmHWM"] - before["VmHWM"]),
            "target_mb": round(2 * size_mb + 200), "within_target": after["VmHWM"] <= 2 * size_mb + 200}  # fmt: skip


@contextlib.contextmanager
def backend(kind: str, folder: Path, store):
    env = {"EGOSIM_DATA_DIR": str(folder / "data")}
    if kind == "s3":
        env |= {"EGOSIM_STORAGE_URL": f"s3://{store.new_bucket()}/bench-{uuid.uuid4().hex[:6]}",
                "EGOSIM_S3_ENDPOINT_URL": store.endpoint}  # fmt: skip
    yield env


def seaweed(folder: Path):
    sys.path.insert(0, str(ROOT / "tests" / "service"))
    import importlib.util

    spec = importlib.util.spec_from_file_location("egosim_test_conftest", ROOT / "tests" / "service" / "conftest.py")
    conftest = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = conftest
    spec.loader.exec_module(conftest)
    for name, value in (("AWS_ACCESS_KEY_ID", "egosim-test"), ("AWS_SECRET_ACCESS_KEY", "egosim-test"),
                        ("AWS_REGION", "us-east-1")):  # fmt: skip
        os.environ.setdefault(name, value)
    store = conftest.SeaweedFS(folder / "weed")
    store.start()
    return store


def fmt_row(r: dict, *cols: str) -> str:
    return "| " + " | ".join("—" if r.get(c) is None else str(r[c]) for c in cols) + " |"


def write_docs(results: dict) -> None:
    labels = [lab for lab in ("before", "after") if lab in results] + [
        lab for lab in results if lab not in ("before", "after")]  # fmt: skip
    sessions, bombs_ = [], []
    for lab in labels:
        run = results[lab]
        for r in run["rows"]:
            (bombs_ if r.get("bomb") else sessions).append((lab, run, r))
    lines = ["| code | backend | format | upload MB | frames | answer | seconds | MB/s | server CPU s | peak RSS MB "
             "(start-up) | growth MB | target 2 × size + 200 MB |", "|---|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|"]
    for lab, run, r in sorted(sessions, key=lambda x: (x[2].get("format", "egosim"), x[2]["backend"], x[2]["file_mb"],
                                                       labels.index(x[0]))):  # fmt: skip
        lines.append(f"| {lab} ({run['commit']}) | {r['backend']} | {r.get('format', 'egosim')} | {r['file_mb']:.0f} | {r['frames'] or '—'} | "
                     f"{r['status']} | {r['seconds']} | {r['mb_per_s']} | {r['server_cpu_s']} | {r['peak_after_mb']} "
                     f"({r['peak_before_mb']}) | {r['growth_mb']} | {r['target_mb']} "
                     f"{'met' if r['within_target'] else '**not met**'} |")  # fmt: skip
    bomb_lines = ["| code | file | upload KB | declares / expands to MB | answer | growth MB | detail |",
                  "|---|---|---:|---:|---|---:|---|"]
    for lab, _run, r in sorted(bombs_, key=lambda x: (x[2]["bomb"], labels.index(x[0]))):
        bomb_lines.append(f"| {lab} | {r['bomb']} | {r['file_mb'] * 1000:.0f} | {r['expands_mb']:.0f} | {r['status']} | "
                          f"{r['growth_mb']} | {(r['detail'] or '').replace('|', '/')[:110]} |")  # fmt: skip
    runs = "; ".join(f"{lab}: {results[lab]['commit']} on {results[lab]['date']}, {results[lab]['machine']}"
                     for lab in labels)  # fmt: skip
    section = "\n".join(["<!-- upload-memory:begin (generated by bench/bench_upload_memory.py --write-docs) -->",
                         f"Runs: {runs}.", "", *lines, "", "Small files that expand hugely (default limits, local "
                         "backend):", "", *bomb_lines, "<!-- upload-memory:end -->"])  # fmt: skip
    pairs: dict[tuple, dict[str, dict]] = {}
    for lab, _run, r in sessions:
        pairs.setdefault((r.get("format", "egosim"), r["backend"], round(r["file_mb"])), {})[lab] = r
    summary = ["| backend | format | upload MB | growth MB, before → after | peak RSS after MB (target) | server CPU s, "
               "before → after |", "|---|---|---:|---:|---:|---:|"]  # fmt: skip
    for (fmt, kind, mb), by in sorted(pairs.items(), key=lambda x: (x[0][0] != "egosim", x[0][1], x[0][2])):
        if "before" in by and "after" in by:
            b, a = by["before"], by["after"]
            summary.append(f"| {kind} | {fmt} | {mb} | {b['growth_mb']} → {a['growth_mb']} | {a['peak_after_mb']} "
                           f"({a['target_mb']}{'' if a['within_target'] else ', not met'}) | {b['server_cpu_s']} → "
                           f"{a['server_cpu_s']} |")  # fmt: skip
    summary_section = "\n".join(["<!-- upload-memory-summary:begin (generated by bench/bench_upload_memory.py "
                                 "--write-docs; the full tables: docs/benchmarks/storage.md) -->", *summary,
                                 "<!-- upload-memory-summary:end -->"])  # fmt: skip
    for doc, start, end, text_ in ((STORAGE_MD, "<!-- upload-memory:begin", "<!-- upload-memory:end -->", section),
                                   (RELIABILITY_MD, "<!-- upload-memory-summary:begin",
                                    "<!-- upload-memory-summary:end -->", summary_section)):  # fmt: skip
        text = doc.read_text()
        if start not in text:
            print(f"{doc}: no {start} marker; not written", file=sys.stderr)
            continue
        head, rest = text.split(start, 1)
        tail = rest.split(end, 1)[1]
        doc.write_text(head + text_ + tail)
        print(f"wrote {doc.relative_to(ROOT)}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megabytes", default="10,200,1000", help="comma list of session sizes ('' for none)")
    parser.add_argument("--backends", default="local,s3", help="local and/or s3 (SeaweedFS started here)")
    parser.add_argument("--bombs", action="store_true", help="also the small files that expand hugely")
    parser.add_argument("--csv-mb", default="", help="comma list of CSV upload sizes (local backend)")
    parser.add_argument("--label", default="after", help="name of this run in the results file (before/after)")
    parser.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "egosim-bench-upload")
    parser.add_argument("--write-docs", action="store_true", help="regenerate the docs' tables from the results")
    parser.add_argument("--no-record", action="store_true", help="print only; do not touch the results file")
    parser.add_argument("--commit", help="the code measured, when not this checkout's HEAD (e.g. PYTHONPATH=old/service)")
    args = parser.parse_args(argv)
    args.cache.mkdir(parents=True, exist_ok=True)
    sizes = [float(x) for x in args.megabytes.split(",") if x]
    kinds = [k for k in args.backends.split(",") if k]
    rows = []
    with tempfile.TemporaryDirectory(prefix="egosim-bench-upload-") as tmp:
        tmp = Path(tmp)
        store = seaweed(tmp) if "s3" in kinds and sizes else None
        try:
            for megabytes in sizes:
                path = args.cache / f"session-{megabytes:g}mb.npz"
                if not path.exists():
                    big_session(path, megabytes)
                for kind in kinds:
                    folder = tmp / uuid.uuid4().hex
                    folder.mkdir()
                    with backend(kind, folder, store) as env:
                        row = {"backend": kind, "format": "egosim", **upload(path, env | BIG_LIMITS, folder)}
                    rows.append(row)
                    print(json.dumps(row), flush=True)
            for megabytes in (float(x) for x in args.csv_mb.split(",") if x):
                path = args.cache / f"session-{megabytes:g}mb.csv"
                if not path.exists():
                    big_csv(path, megabytes)
                folder = tmp / uuid.uuid4().hex
                folder.mkdir()
                row = {"backend": "local", "format": "csv", **upload(path, {"EGOSIM_DATA_DIR": str(folder / "data")}
                                                                      | BIG_LIMITS, folder)}  # fmt: skip
                rows.append(row)
                print(json.dumps(row), flush=True)
            if args.bombs:
                for what, path, expands in bombs(args.cache):
                    folder = tmp / uuid.uuid4().hex
                    folder.mkdir()
                    row = {"backend": "local", "bomb": what, "expands_mb": expands,
                           **upload(path, {"EGOSIM_DATA_DIR": str(folder / "data")}, folder)}  # fmt: skip
                    rows.append(row)
                    print(json.dumps(row), flush=True)
        finally:
            if store is not None:
                store.stop()
    if not args.no_record and rows:
        import subprocess

        results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
        commit = args.commit or subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                               text=True).stdout.strip()  # fmt: skip
        old = results.get(args.label, {}).get("rows", [])
        keep = [r for r in old if not any(r.get("backend") == n.get("backend") and r.get("bomb") == n.get("bomb")
                                          and r.get("format", "egosim") == n.get("format", "egosim")
                                          and (r.get("bomb") or abs(r["file_mb"] - n["file_mb"]) < 1) for n in rows)]  # fmt: skip
        results[args.label] = {"commit": commit, "date": datetime.now(UTC).strftime("%Y-%m-%d"),
                               "machine": f"{os.cpu_count()} cores, {platform.machine()}, load {os.getloadavg()[0]:.1f}",
                               "rows": keep + rows}  # fmt: skip
        RESULTS.write_text(json.dumps(results, indent=1) + "\n")
    if args.write_docs:
        write_docs(json.loads(RESULTS.read_text()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
