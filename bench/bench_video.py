"""Benchmark: the Pose2Sim demo videos (4 calibrated cameras, 60 fps, 100 frames; cam02 VP9) -> MediaPipe 2D ->
synchronisation, left/right-swap repair, triangulation; against the demo's TRC (Pose2Sim's own triangulation of
OpenPose BODY_25B on the same videos) on the 13 keypoints both define directly.

Run: .venv/bin/python bench/bench_video.py [--variants] [--no-write]
Needs `scripts/dev setup` (mediapipe and the cached demo videos) and ../shared/data/pose2sim_demo. Writes the
"Multi-view videos" section of docs/benchmarks/video.md (the lifting section is bench_lift.py's).
Alignment (../shared/reference/video.md): video frame f is TRC row f - 1, so video frame 0 is left out.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import time
from pathlib import Path

import numpy as np
from egosim.keypoints import INDEX, mirror
from egosim.session import Session2D
from egosim.testing.video_data import demo_videos
from egosim.triangulation import load_calibration
from egosim.video.multiview import triangulate_videos
from egosim.video.pose import estimate_video

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("EGOSIM_SHARED", ROOT / ".." / "shared")).resolve()
DEMO = SHARED / "data" / "pose2sim_demo" / "S00_Demo_Session"
TRIAL = DEMO / "S00_P00_SingleParticipant" / "S00_P00_T01_BalancingTrial"
CALIBRATION = DEMO / "S00_Calibration" / "Calib_qualisys.toml"
RESULTS = ROOT / "docs" / "benchmarks" / "video.md"
START, END = "<!-- bench_video:start -->", "<!-- bench_video:end -->"
MATCHING = ("Nose", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist", "RHip", "RKnee", "RAnkle",
            "LHip", "LKnee", "LAnkle")  # fmt: skip
NAMES = ("cam01.mp4", "cam02.mp4", "cam03.mp4", "cam04.mp4")
LIMB_PAIRS = ("Wrist", "Elbow", "Ankle", "Knee")


def trc_points(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    names = [n for n in lines[3].split("\t")[2:] if n.strip()]
    rows = [line.split("\t")[2 : 2 + 3 * len(names)] for line in lines[5:] if line.strip()]
    return names, np.array(rows, dtype=float).reshape(len(rows), len(names), 3)[..., [2, 0, 1]]  # y up -> z up


def accuracy(positions: np.ndarray, names: list[str], ref: np.ndarray) -> dict:
    ours, truth = positions[1:], ref[: len(positions) - 1]
    err = np.stack([np.linalg.norm(ours[:, INDEX[k]] - truth[:, names.index(k)], axis=-1) for k in MATCHING], 1) * 1000
    swapped = np.zeros(len(ours), dtype=bool)  # a limb pair nearer the reference with its labels exchanged
    for joint in LIMB_PAIRS:
        r, left = INDEX["R" + joint], INDEX["L" + joint]
        tr, tl = truth[:, names.index("R" + joint)], truth[:, names.index("L" + joint)]
        same = np.linalg.norm(ours[:, r] - tr, axis=-1) + np.linalg.norm(ours[:, left] - tl, axis=-1)
        cross = np.linalg.norm(ours[:, r] - tl, axis=-1) + np.linalg.norm(ours[:, left] - tr, axis=-1)
        swapped |= cross < same - 0.05
    return {"median": float(np.nanmedian(err)), "p90": float(np.nanpercentile(err, 90)),
            "per_keypoint": {k: float(np.nanmedian(err[:, i])) for i, k in enumerate(MATCHING)},
            "missing": float(np.isnan(err).mean()), "swapped_frames": int(swapped.sum())}  # fmt: skip


def swapped_views(pixels: np.ndarray, names: list[str], ref: np.ndarray, cameras) -> np.ndarray:
    """(C, T-1) camera frames whose arm or leg labels are mirrored against the reference projected into the view."""
    out = np.zeros((len(cameras), pixels.shape[1] - 1), dtype=bool)
    for c, cam in enumerate(cameras):
        for joints in (("Wrist", "Elbow"), ("Ankle", "Knee")):
            same = cross = 0.0
            for j in joints:
                r, left = INDEX["R" + j], INDEX["L" + j]
                pr = cam.project(ref[: pixels.shape[1] - 1, names.index("R" + j)])
                pl = cam.project(ref[: pixels.shape[1] - 1, names.index("L" + j)])
                ours_r, ours_l = pixels[c, 1:, r], pixels[c, 1:, left]
                same = same + np.linalg.norm(ours_r - pr, axis=-1) + np.linalg.norm(ours_l - pl, axis=-1)
                cross = cross + np.linalg.norm(ours_r - pl, axis=-1) + np.linalg.norm(ours_l - pr, axis=-1)
            out[c] |= (cross < 0.6 * same) & (same - cross > 40)
    return out


def apply_repair(sessions, details) -> np.ndarray:
    from egosim.video.swaps import GROUPS

    px = np.concatenate([s.pixels for s in sessions]).copy()
    rep = details["swap_repair"]
    for c, cam in enumerate(details["videos"]):
        for t in rep["frames"][cam]:
            for names in GROUPS.values():
                for n in names:
                    r, left = INDEX[n], INDEX[mirror(n)]
                    px[c, t, [r, left]] = px[c, t, [left, r]]
    return px


def estimate(videos, options) -> tuple[list[Session2D], list[dict]]:
    sessions, rows = [], []
    for v in videos:
        w0, c0 = time.perf_counter(), time.process_time()
        s = estimate_video(v, options=options)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        tm = s.provenance["timings"]
        n = s.n_frames
        rows.append({"camera": Path(v).stem, "codec": s.provenance["video_info"]["codec"],
                     "size": f"{s.provenance['video_info']['width']}x{s.provenance['video_info']['height']}",
                     "detected": s.provenance["detected_frames"], "frames": n,
                     "decode_ms": 1000 * tm["decode_s"] / n, "decode_cpu_ms": 1000 * tm["decode_cpu_s"] / n,
                     "estimate_ms": 1000 * tm["estimate_s"] / n, "estimate_cpu_ms": 1000 * tm["estimate_cpu_s"] / n,
                     "total_ms": 1000 * wall / n, "total_cpu_ms": 1000 * cpu / n})  # fmt: skip
        sessions.append(s)
    return sessions, rows


def triangulation_runs(sessions, names, ref, cameras, repeats: int = 3) -> list[dict]:
    runs = []
    for label, kw in (("swap repair, exclusion > 20 px (default for videos)", {}),
                      ("no swap repair, exclusion > 20 px", {"swap_repair": False}),
                      ("swap repair, exclusion > 15 px (default for 2D views)", {"max_reprojection_px": 15.0})):  # fmt: skip
        walls, cpus = [], []
        for _ in range(repeats):
            w0, c0 = time.perf_counter(), time.process_time()
            session, report, details = triangulate_videos(CALIBRATION, NAMES, sessions2d=sessions, **kw)
            walls.append(time.perf_counter() - w0)
            cpus.append(time.process_time() - c0)
        acc = accuracy(session.positions, names, ref)
        raw = np.concatenate([s.pixels for s in sessions])
        views_before = swapped_views(raw, names, ref, cameras)
        views_after = swapped_views(apply_repair(sessions, details), names, ref, cameras) if details["swap_repair"] \
            else views_before  # fmt: skip
        n = len(session.positions)
        runs.append({"label": label, **acc, "reprojection_px": report.median_reprojection_px,
                     "per_camera_px": report.per_camera_median_px, "ms_per_frame": 1000 * float(np.median(walls)) / n,
                     "cpu_ms_per_frame": 1000 * float(np.median(cpus)) / n,
                     "repaired_frames": (details["swap_repair"] or {}).get("frames_repaired", 0),
                     "repaired_by_camera": {k: len(v) for k, v in (details["swap_repair"] or {"frames": {}})["frames"].items()},
                     "swapped_views_before": int(views_before.sum()), "swapped_views_after": int(views_after.sum()),
                     "swapped_views_by_camera": {Path(NAMES[c]).stem: int(views_before[c].sum()) for c in range(4)},
                     "sync": {k: (v["offset_frames"], v["how"]) for k, v in details["sync"].items()},
                     "timings": details["timings"]})  # fmt: skip
    return runs


def sync_checks(sessions) -> list[tuple[str, int, float, str]]:
    """Offsets put in by hand (a camera's first frames dropped) and what the detection finds."""
    out = []
    for c, late in ((1, 6), (2, 9), (3, 4)):
        views = list(sessions)
        s = views[c]
        views[c] = Session2D(pixels=s.pixels[:, late:], confidence=s.confidence[:, late:], fps=s.fps,
                             camera_names=s.camera_names, timestamps=s.timestamps[:, late:] - s.timestamps[0, late],
                             provenance=s.provenance)  # fmt: skip
        _, _, details = triangulate_videos(CALIBRATION, NAMES, sessions2d=views)
        got = details["sync"][Path(NAMES[c]).stem]
        out.append((Path(NAMES[c]).stem, -late, got["offset_frames"], got["how"]))
    return out


def openpose_control(names, ref) -> dict:
    from egosim.io.openpose import read_openpose

    views = []
    for i in (1, 2, 3, 4):
        s = read_openpose(TRIAL / "pose" / f"cam0{i}_json", fps=60.0)
        s.timestamps = np.arange(s.n_frames)[None] / 60.0
        views.append(s)
    out = {}
    for label, kw in (("as Pose2Sim (15 px, no sync, no repair)", {"max_reprojection_px": 15.0, "sync": "off",
                                                                 "swap_repair": False}),
                      ("video defaults (20 px, sync, repair)", {})):  # fmt: skip
        session, _, _ = triangulate_videos(CALIBRATION, NAMES, sessions2d=views, **kw)
        ours = session.positions  # the JSON frames are the TRC rows (no video frame shift)
        err = np.stack([np.linalg.norm(ours[:, INDEX[k]] - ref[:, names.index(k)], axis=-1) for k in MATCHING],
                       1) * 1000  # fmt: skip
        out[label] = {"median": float(np.nanmedian(err)), "p90": float(np.nanpercentile(err, 90))}
    return out


def fmt(x, d=1):
    return "—" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.{d}f}"


def render(est_sets, tri_sets, syncs, control, seconds) -> str:
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    lines = [START, "## Multi-view videos → 3D (Pose2Sim demo)", "",
             f"Written by `bench/bench_video.py` on {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC — {platform.machine()}, "
             f"{os.cpu_count()} cores, load {load} (a shared machine: wall times are upper bounds; CPU times count "
             f"every thread of the process); {seconds:.0f} s in all.", "",
             "Pose2Sim's `Demo_SinglePerson` videos (pose2sim 0.10.49 wheel; 4 cameras, 60 fps, 100 frames, portrait "
             "1080/1088×1920; cam02 VP9, the others H.264) with `Calib_qualisys.toml`; reference: the demo's TRC "
             "(Pose2Sim's triangulation of OpenPose BODY_25B 2D on the same videos), 13 keypoints both define "
             "directly (nose, shoulders, elbows, wrists, hips, knees, ankles), video frame f against TRC row f − 1 "
             "(99 frames).", ""]  # fmt: skip
    for label, rows in est_sets:
        lines += [f"### Pose estimation: MediaPipe 0.10.14, {label}", "",
                  "| camera | codec | picture | person in | decode ms/frame (CPU) | estimate ms/frame (CPU) | total ms/frame (CPU) |",
                  "|---|---|---|---|---|---|---|"]  # fmt: skip
        for r in rows:
            lines.append(f"| {r['camera']} | {r['codec']} | {r['size']} | {r['detected']}/{r['frames']} | "
                         f"{fmt(r['decode_ms'])} ({fmt(r['decode_cpu_ms'])}) | {fmt(r['estimate_ms'])} "
                         f"({fmt(r['estimate_cpu_ms'])}) | {fmt(r['total_ms'])} ({fmt(r['total_cpu_ms'])}) |")  # fmt: skip
        lines.append("")
    for label, runs in tri_sets:
        lines += [f"### Triangulation of the MediaPipe 2D ({label})", "",
                  "| settings | median mm | p90 mm | swapped 3D frames left | swapped camera-frames (2D) before → after repair | frames repaired | median reprojection px | ms/frame (CPU) |",
                  "|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for r in runs:
            lines.append(f"| {r['label']} | **{fmt(r['median'])}** | **{fmt(r['p90'])}** | {r['swapped_frames']} | "
                         f"{r['swapped_views_before']} → {r['swapped_views_after']} | {r['repaired_frames']} | "
                         f"{fmt(r['reprojection_px'])} | {fmt(r['ms_per_frame'], 2)} ({fmt(r['cpu_ms_per_frame'], 2)}) |")  # fmt: skip
        d = runs[0]
        lines += ["", "Per keypoint (default settings), median mm: " + ", ".join(
            f"{k} {fmt(v, 0)}" for k, v in d["per_keypoint"].items()) + ".",
            "Per camera median reprojection px: " + ", ".join(f"{k} {fmt(v)}" for k, v in d["per_camera_px"].items())
            + "; swapped camera-frames in MediaPipe's raw output by camera: "
            + ", ".join(f"{k} {v}" for k, v in d["swapped_views_by_camera"].items())
            + "; repaired by camera: " + ", ".join(f"{k} {v}" for k, v in d["repaired_by_camera"].items()) + ".",
            "Offsets detected as recorded: " + ", ".join(f"{k} {v[0]:+.0f} ({v[1]})" for k, v in d["sync"].items())
            + ". Step times (s, wall / CPU): " + ", ".join(f"{k} {v:.3f}" for k, v in d["timings"].items()
                                                          if not k.startswith("pose")) + ".", ""]  # fmt: skip
    lines += ["### Synchronisation: offsets put in by hand (a camera's first frames dropped from its MediaPipe 2D)", "",
              "| camera | true offset (frames) | detected | how |", "|---|---|---|---|"]  # fmt: skip
    for cam, true, got, how in syncs:
        lines.append(f"| {cam} | {true:+d} | {got:+.0f} | {how} |")
    lines += ["", "Control: the same code on the demo's OpenPose JSON, against the TRC Pose2Sim made from it: "
              + "; ".join(f"{k}: median {v['median']:.3f} mm, p90 {v['p90']:.3f} mm" for k, v in control.items())
              + ". With Pose2Sim's settings the TRC is reproduced, so the millimetres above are MediaPipe's keypoints "
              "against OpenPose's, not the triangulation; the video defaults move a few OpenPose points (a wider "
              "exclusion threshold keeps views Pose2Sim dropped, and the repair relabels 1-2 frames).", "",
              "Targets (issue #16): median ≤ 30 mm, p90 ≤ 60 mm, no swapped frame left; ≤ 40 ms/frame/camera for "
              "estimation, ≤ 5 ms/frame triangulation.", END]  # fmt: skip
    return "\n".join(lines) + "\n"


def write(section: str) -> None:
    text = RESULTS.read_text() if RESULTS.exists() else "# Video benchmarks\n"
    if START in text and END in text:
        a, b = text.index(START), text.index(END) + len(END)
        text = text[:a] + section.rstrip("\n") + text[b:]
    else:
        text = text.rstrip("\n") + "\n\n" + section
    RESULTS.write_text(text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variants", action="store_true", help="also MediaPipe's smoothing and per-frame detection")
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args()
    videos = demo_videos()
    if videos is None or not CALIBRATION.exists():
        raise SystemExit("needs the demo videos (scripts/dev setup) and ../shared/data/pose2sim_demo")
    started = time.perf_counter()
    names, ref = trc_points(TRIAL / "pose-3d" / "S00_P00_T01_BalancingTrial_0-100.trc")
    cameras = load_calibration(CALIBRATION).cameras
    variants = [("tracking, no landmark smoothing (default)", {})]
    if args.variants:
        variants += [("tracking with MediaPipe's landmark smoothing", {"smooth_landmarks": True}),
                     ("detection on every frame (static_image_mode)", {"static_image_mode": True})]  # fmt: skip
    est_sets, tri_sets, syncs = [], [], None
    for label, options in variants:
        sessions, rows = estimate(videos, options)
        est_sets.append((label, rows))
        tri_sets.append((label, triangulation_runs(sessions, names, ref, cameras)))
        if syncs is None:
            syncs = sync_checks(sessions)
        print(label, {k: tri_sets[-1][1][0][k] for k in ("median", "p90", "swapped_frames")}, flush=True)
    control = openpose_control(names, ref)
    section = render(est_sets, tri_sets, syncs, control, time.perf_counter() - started)
    print(section)
    if not args.no_write:
        write(section)


if __name__ == "__main__":
    main()
