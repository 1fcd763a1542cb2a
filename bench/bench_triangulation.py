"""Benchmark: triangulation speed and accuracy on the Pose2Sim demo (4 cameras, 100 frames) and synthetic rigs.

Run: .venv/bin/python bench/bench_triangulation.py [--repeats N] [--no-append]
Appends a section to docs/benchmarks/triangulation.md (load average included: the machine may be shared).
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
from egosim.io.openpose import read_openpose
from egosim.keypoints import BODY_25
from egosim.triangulation import load_calibration, triangulate_detailed, triangulate_views
from egosim.triangulation.synthetic import project_all, ring_rig

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("EGOSIM_SHARED", ROOT / ".." / "shared")).resolve()
DEMO = SHARED / "data" / "pose2sim_demo" / "S00_Demo_Session"
TRIAL = DEMO / "S00_P00_SingleParticipant" / "S00_P00_T01_BalancingTrial"
RESULTS = ROOT / "docs" / "benchmarks" / "triangulation.md"
SAME_POINT = ("RHip", "RKnee", "RAnkle", "RBigToe", "RSmallToe", "RHeel", "LHip", "LKnee", "LAnkle", "LBigToe",
              "LSmallToe", "LHeel", "Nose", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist")  # fmt: skip


def timed(fn, repeats: int) -> tuple[float, object]:
    """Median wall time (s) over `repeats` calls, after one warm-up call."""
    out = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def trc_points(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    names = [n for n in lines[3].split("\t")[2:] if n.strip()]
    rows = [line.split("\t")[2 : 2 + 3 * len(names)] for line in lines[5:] if line.strip()]
    return names, np.array(rows, dtype=float).reshape(len(rows), len(names), 3)[..., [2, 0, 1]]  # y up -> z up


def demo_rows(repeats: int) -> list[str]:
    calibration = DEMO / "S00_Calibration" / "Calib_qualisys.toml"
    views = [str(TRIAL / "pose" / f"cam0{i}_json") for i in (1, 2, 3, 4)]
    t_read, session2d = timed(lambda: read_openpose(TRIAL / "pose"), repeats)
    cams = load_calibration(calibration).cameras
    t_dlt, result = timed(lambda: triangulate_detailed(session2d.pixels, session2d.confidence, cams), repeats)
    t_all, (session, report) = timed(lambda: triangulate_views(calibration, views), repeats)
    names, ref = trc_points(TRIAL / "pose-3d" / "S00_P00_T01_BalancingTrial_0-100.trc")
    err = np.stack([np.linalg.norm(session.positions[:, BODY_25.index(n)] - ref[:, names.index(n)], axis=-1)
                    for n in SAME_POINT], axis=1)  # fmt: skip
    per_kp = np.nanmedian(err, axis=0) * 1000
    frames = session.n_frames
    return [
        f"| Pose2Sim demo, 4 cams × {frames} frames × 25 kp: read 400 OpenPose JSON files | {1000 * t_read:.1f} ms |",
        f"| … confidence-weighted DLT + camera exclusion only (`triangulate_detailed`) | {1000 * t_dlt:.1f} ms "
        f"({1000 * t_dlt / frames * 100:.1f} ms / 100 frames) |",
        f"| … whole `triangulate_views` (calibration, 4 folders, DLT, report, session) | {1000 * t_all:.1f} ms |",
        f"| accuracy vs the demo TRC ({len(SAME_POINT)} same-point keypoints): median / worst per-keypoint median "
        f"| {np.nanmedian(err) * 1000:.3f} mm / {per_kp.max():.3f} mm |",
        f"| … p95 over all points (frames where Pose2Sim interpolated or chose other cameras) | {np.nanpercentile(err, 95) * 1000:.2f} mm |",
        f"| median reprojection error (px) / camera views excluded / points rejected | {report.median_reprojection_px:.2f} px / "
        f"{int(report.cameras_excluded.sum())} / {int(report.rejected.sum())} |",
        f"| DLT points in that run | {int(np.isfinite(result.errors).sum())} of {result.errors.size} |",
    ]


def synthetic_rows(repeats: int) -> list[str]:
    rows = []
    rng = np.random.default_rng(0)
    for n_cams, frames in ((4, 1000), (8, 1000)):
        rig = ring_rig(n_cams, seed=1)
        points = rng.uniform([-0.4, -0.4, 0.0], [0.4, 0.4, 1.7], size=(frames, 25, 3))
        pixels = project_all(rig, points) + rng.normal(0, 1.5, size=(n_cams, frames, 25, 2))
        conf = rng.uniform(0.3, 1.0, size=pixels.shape[:3])
        outliers = rng.random(pixels.shape[:3]) < 0.05  # 5 % gross detection errors -> exclusion work
        pixels[outliers] += rng.normal(0, 80, size=(int(outliers.sum()), 2))
        t, result = timed(lambda rig=rig, pixels=pixels, conf=conf: triangulate_detailed(pixels, conf, rig), repeats)
        err = np.linalg.norm(result.points3d - points, axis=-1) * 1000
        rows.append(
            f"| synthetic {n_cams} cams × {frames} frames × 25 kp, 1.5 px noise, 5 % outliers | {1000 * t:.0f} ms "
            f"({1000 * t / frames * 100:.1f} ms / 100 frames), median error {np.nanmedian(err):.1f} mm |"
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-append", action="store_true")
    args = parser.parse_args()
    load = os.getloadavg()
    rows = demo_rows(args.repeats) if TRIAL.is_dir() else ["| Pose2Sim demo | not found (set EGOSIM_SHARED) |"]
    rows += synthetic_rows(max(1, args.repeats // 2))
    header = (
        f"\n## {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC — {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, median of {args.repeats} runs\n\n"
        "| what | result |\n|---|---|\n"
    )
    text = header + "\n".join(rows) + "\n"
    print(text)
    if not args.no_append:
        if not RESULTS.exists():
            RESULTS.write_text(
                "# Triangulation benchmarks\n\nWritten by `bench/bench_triangulation.py` (newest last).\n"
            )
        with RESULTS.open("a") as fh:
            fh.write(text)


if __name__ == "__main__":
    main()
