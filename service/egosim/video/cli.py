"""`egosim pose VIDEO [--estimator mediapipe] -o OUT` and the video path of `egosim triangulate` (CONTRACT §11)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from egosim.errors import InputError
from egosim.video.decode import is_video_path

#: camera exclusion threshold for videos: MediaPipe's keypoints scatter more than OpenPose's (docs/video.md)
VIDEO_MAX_REPROJECTION_PX = 20.0


def _estimator_options(pairs) -> dict[str, Any]:
    from egosim.cli import parse_option_pairs

    return parse_option_pairs(pairs)


def cmd_pose(args: argparse.Namespace) -> int:
    from egosim.cli import print_json, print_notes, progress_printer
    from egosim.io.canonical import save_session2d
    from egosim.video.pose import estimate_video, summary

    out = Path(args.output)
    if out.suffix.lower() != ".npz":
        raise InputError(f"-o {args.output}: write the 2D session as .npz (the canonical 2D session file)")
    show = progress_printer(sys.stderr.isatty())
    session = estimate_video(args.video, args.estimator, _estimator_options(args.estimator_option),
                             camera_name=args.camera, max_frames=args.max_frames, progress=show)  # fmt: skip
    save_session2d(session, out)
    print_notes(session)
    print_json(summary(session))
    return 0


def is_video_views(views) -> bool:
    """True when the views are videos (all of them); a mix of videos and 2D folders is refused."""
    kinds = [is_video_path(v) for v in views]
    if any(kinds) and not all(kinds):
        raise InputError("pass either videos (one per camera) or 2D keypoint inputs to triangulate, not both")
    return bool(kinds) and all(kinds)


def cmd_triangulate_videos(args: argparse.Namespace) -> int:
    from egosim.cli import print_json, progress_printer
    from egosim.io import write_output
    from egosim.video.multiview import triangulate_videos, video_summary

    show = progress_printer(sys.stderr.isatty())
    if args.max_reprojection_px is None:
        args.max_reprojection_px = VIDEO_MAX_REPROJECTION_PX
    session, report, details = triangulate_videos(
        args.calibration, list(args.views), estimator=args.estimator,
        estimator_options=_estimator_options(args.estimator_option), offsets=args.offset, sync=args.sync,
        max_offset_s=args.max_offset_s, swap_repair=not args.no_swap_repair, min_confidence=args.min_confidence,
        max_reprojection_px=args.max_reprojection_px, up_axis=args.up_axis, person=args.person,
        association_px=args.association_px, max_frames=args.max_frames, progress=show,
    )  # fmt: skip
    write_output(session, args.output)
    if args.report:
        data = report.to_dict() | {"video": details}
        Path(args.report).write_text(json.dumps(data, indent=1, allow_nan=False, default=_jsonable) + "\n",
                                     encoding="utf-8")  # fmt: skip
    for line in report.warnings:
        print(f"egosim: warning: {' '.join(line.split())}", file=sys.stderr)
    print_json(video_summary(report, details))
    return 0


def _jsonable(value):
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _positive_int(text: str) -> int:
    value = int(text) if text.strip().lstrip("+").isdigit() else 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive whole number of frames")
    return value


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} is not a duration in seconds (0 or more)")
    return value


def add_video_arguments(p: argparse.ArgumentParser) -> None:
    """The video options of `egosim triangulate` (used when the views are video files)."""
    g = p.add_argument_group("videos (when the views are video files: pose estimation first; docs/video.md)")
    g.add_argument("--estimator", default="mediapipe", help="pose-estimator plugin (entry point egosim.pose_estimators)")
    g.add_argument("--estimator-option", action="append", dest="estimator_option", metavar="KEY=VALUE",
                   help="pose-estimator option (repeatable)")  # fmt: skip
    g.add_argument("--offset", action="append", metavar="CAMERA=N",
                   help="camera CAMERA's frame i+N shows the first video's frame i (N frames, or seconds as 0.05s); "
                   "repeatable; cameras given are not detected")  # fmt: skip
    g.add_argument("--sync", choices=["auto", "off"], default="auto",
                   help="auto (default): detect a constant frame offset per camera from the data; off: as recorded")
    g.add_argument("--max-offset-s", type=_non_negative, default=0.5, dest="max_offset_s",
                   help="largest offset the detection searches, seconds (default 0.5)")  # fmt: skip
    g.add_argument("--no-swap-repair", action="store_true", dest="no_swap_repair",
                   help="keep each camera's left/right labels as the estimator gave them")  # fmt: skip
    g.add_argument("--max-frames", type=_positive_int, dest="max_frames", help="only the first N frames of each video")


def add_pose_command(sub) -> None:
    p = sub.add_parser("pose", help="a video → a 2D keypoint session (pose-estimator plugin)")
    p.add_argument("video", help="a video file (MP4, MOV, MKV, WebM, AVI; H.264, HEVC, VP9, AV1, …)")
    p.add_argument("--estimator", default="mediapipe", help="pose-estimator plugin (default mediapipe)")
    p.add_argument("--estimator-option", action="append", dest="estimator_option", metavar="KEY=VALUE",
                   help="pose-estimator option (repeatable), e.g. static_image_mode=true")  # fmt: skip
    p.add_argument("--camera", help="camera name stored in the session (default: the file's name)")
    p.add_argument("--max-frames", type=_positive_int, dest="max_frames", help="only the first N frames")
    p.add_argument("-o", "--output", required=True, help="the 2D session file (.npz)")
    p.set_defaults(func=cmd_pose)
