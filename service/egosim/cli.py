"""The `egosim` command line (CONTRACT §1).

Exit codes: 0 success; 2 bad input or usage (one line on stderr, no traceback); 1 internal error.
Each command prints its result as one line of JSON on stdout's last line.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import traceback
from collections.abc import Sequence
from typing import Any, NoReturn

from egosim.errors import InputError
from egosim.rendering import choose_mujoco_gl


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"egosim: {message} (see `{self.prog} --help`)\n")


def progress_printer(enabled: bool):
    """A progress callback that draws one updating line on a TTY's stderr."""
    if not enabled:
        return lambda fraction, message="": None

    started = time.monotonic()

    def show(fraction: float, message: str = "") -> None:
        width = 30
        fraction = max(0.0, min(1.0, fraction))
        done = int(fraction * width)
        elapsed = time.monotonic() - started
        # the remaining time at the pace so far, once there is a pace to go by
        eta = f"ETA {_clock(elapsed * (1 - fraction) / fraction)}" if 0.02 <= fraction < 1.0 else ""
        sys.stderr.write(f"\r[{'#' * done}{'.' * (width - done)}] {fraction * 100:5.1f}% {_clock(elapsed)} {eta:<10} "
                         f"{message[:36]:<36}")
        if fraction >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}" if seconds >= 3600 else f"{seconds // 60}:{seconds % 60:02d}"


def print_json(data: Any) -> None:
    print(json.dumps(data, separators=(", ", ": "), allow_nan=False))


def parse_option_pairs(pairs: Sequence[str] | None) -> dict[str, Any]:
    options: dict[str, Any] = {}
    for pair in pairs or []:
        key, sep, raw = pair.partition("=")
        if not sep or not key:
            raise InputError(f"--option {pair!r} must look like key=value (value may be JSON, e.g. touch_spacing=0.01)")
        try:
            options[key] = json.loads(raw)
        except json.JSONDecodeError:
            options[key] = raw
    return options


def _import_options(args: argparse.Namespace) -> dict[str, Any]:
    names = ("skeleton", "marker_map", "up_axis", "units", "person", "video")
    options = {n: getattr(args, n) for n in names if getattr(args, n, None) is not None}
    if isinstance(options.get("person"), str) and options["person"].lstrip("-").isdigit():
        options["person"] = int(options["person"])
    return options


def _read(args: argparse.Namespace):
    from egosim.io import read_input

    return read_input(args.input, format=args.format, fps=args.fps, age_months=args.age_months, **_import_options(args))


def print_notes(session) -> None:
    """What the importer guessed or derived (units, axes, midpoints, a defaulted age), on stderr."""
    for note in session.notes:
        print(f"egosim: note: {' '.join(str(note).split())}", file=sys.stderr)


def cmd_import(args: argparse.Namespace) -> int:
    from egosim.io import write_output

    session = _read(args)
    write_output(session, args.output)
    print_notes(session)  # after the work: a failure stays one line on stderr
    print_json(session.summary())
    return 0


def cmd_triangulate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from egosim.video.cli import cmd_triangulate_videos, is_video_views

    if is_video_views(args.views):  # CONTRACT §11: videos are pose-estimated first (docs/video.md)
        return cmd_triangulate_videos(args)
    if args.max_reprojection_px is None:
        args.max_reprojection_px = 15.0

    from egosim.io import write_output
    from egosim.triangulation import triangulate_people
    from egosim.triangulation.people import combined_summary
    from egosim.triangulation.views import select_person

    people = triangulate_people(
        args.calibration,
        list(args.views),
        fps=args.fps,
        min_confidence=args.min_confidence,
        max_reprojection_px=args.max_reprojection_px,
        up_axis=args.up_axis,
        association_px=args.association_px,
    )
    ids, how, warnings = people.choose(args.person)
    everyone = str(args.person).strip().lower() == "all"

    def numbered(path: str, n: int) -> str:  # OUT -> <stem>_p<N><ext> (CONTRACT §12)
        p = Path(path)
        return str(p.with_name(f"{p.stem}_p{n}{p.suffix}")) if everyone else path

    outputs, reports = [], []
    for n in ids:
        session, report = select_person(people, n, how, warnings)
        write_output(session, numbered(args.output, n))
        outputs.append(numbered(args.output, n))
        if args.report:
            report.write(numbered(args.report, n))
        reports.append(report)
    shown = set()
    for report in reports:
        for line in report.warnings:
            if line not in shown:
                shown.add(line)
                print(f"egosim: warning: {' '.join(line.split())}", file=sys.stderr)
    summary = combined_summary(people, ids) | {"outputs": outputs} if everyone else reports[0].summary()
    print_json(summary)
    return 0


def cmd_retarget(args: argparse.Namespace) -> int:
    from egosim.cleaning import CleaningOptions
    from egosim.exports import parse_exports
    from egosim.pipeline import parse_frames, run_retarget, top_level

    exports = parse_exports(args.export)  # a typo fails before the session is read
    started = time.perf_counter()
    session = _read(args)
    import_seconds = time.perf_counter() - started
    modalities = [m.strip() for m in args.modalities.split(",") if m.strip()] if args.modalities else None
    report = run_retarget(
        session,
        args.embodiment,
        args.out,
        modalities=modalities,
        frames=parse_frames(args.frames),
        options=parse_option_pairs(args.option),
        age_months=args.age_months,
        cleaning=CleaningOptions(cutoff_hz=args.cutoff_hz),
        progress=progress_printer(sys.stderr.isatty() and not args.json),
        import_seconds=import_seconds,
        coding=_read_coding(args.coding, args.coding_fps, session.timestamps) if args.coding else None,
        exports=exports,
        allow_partial=args.allow_partial,
        image_format=args.image_format,
    )
    if not args.json:  # after the work: a failure stays one line on stderr
        print_notes(session)
        for line in report["warnings"]:
            print(f"egosim: warning: {line}", file=sys.stderr)
    print_json(top_level(report))
    return 0


def _read_coding(paths: Sequence[str] | None, fps: float | None, timestamps=None):
    """An expert coding from files (egosim.coding), checked against the length of the session with these
    `timestamps` when given; None without files."""
    if not paths:
        return None
    from egosim.coding import check_duration, read_coding

    coding = read_coding(paths, fps=fps)
    if timestamps is not None:
        from egosim.annotation.events import recording_seconds

        check_duration(coding, recording_seconds(timestamps))
    return coding


def cmd_annotate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from egosim.annotation.offline import annotate_result, summary_line

    if args.min_duration_ms < 0:
        raise InputError(f"--min-duration-ms {args.min_duration_ms:g} must be ≥ 0 (280 is the seed paper's rule)")
    result_dir = Path(args.result_dir)
    coding = _read_coding(args.coding, args.fps)  # annotate_result checks it against the job's length
    result = annotate_result(result_dir, coding, Path(args.out), min_duration_s=args.min_duration_ms / 1000.0)
    print_json(summary_line(result))
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    from egosim.calibration import calibrate
    from egosim.cleaning import clean

    session = _read(args)
    cleaned, _ = clean(session)
    print_json(calibrate(cleaned, args.age_months).to_dict())
    return 0


def cmd_plugins(args: argparse.Namespace) -> int:
    import warnings

    from egosim import registry

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # broken plugins are shown in the table, not as warnings
        plugins = registry.discover()
    if args.options:  # one plugin's options: what `--option` takes
        manifest = registry.get(args.options).manifest
        assert manifest is not None
        if args.json:
            print_json(manifest.options_schema())
            return 0
        for o in manifest.options:
            also = f" (formerly {', '.join(o.aliases)})" if o.aliases else ""
            print(f"{o.name}{also} = {json.dumps(o.default)}: {o.accepts()}")
            if o.description:
                print(f"    {o.description}")
        return 0
    rows = [p.to_dict() for p in plugins]
    if args.json:
        print_json(rows)
        return 0
    print(f"{'name':<12} {'version':<10} {'status':<9} {'modalities':<42} error")
    for r in rows:
        print(f"{r['name']:<12} {r['version']:<10} {r['status']:<9} {','.join(r['modalities']):<42} {r.get('error', '')}")
    return 0


def cmd_coding_import(args: argparse.Namespace) -> int:
    from egosim.coding import import_files

    print_json(import_files(args.files, output=args.output, fps=args.fps, format=args.format, template=args.template,
                             convention=args.convention, min_duration_ms=args.min_duration_ms, source=args.source))  # fmt: skip
    return 0


def _add_input_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("input", help="keypoint file or folder (format auto-detected)")
    p.add_argument("--format", help="force the input format (see docs/formats.md)")
    p.add_argument("--fps", type=float, help="frame rate when the file has none")
    p.add_argument("--age-months", type=float, dest="age_months", help="infant age in months (0-24)")
    p.add_argument("--skeleton", help="2D/3D layout of array inputs, e.g. coco17, halpe26, mediapipe33")
    p.add_argument("--marker-map", dest="marker_map", help="JSON file mapping marker names to BODY_25 names")
    p.add_argument("--up-axis", dest="up_axis", choices=["x", "y", "z", "-x", "-y", "-z"], help="vertical axis of the input")
    p.add_argument("--units", choices=["mm", "cm", "m", "in"], help="length unit when the file does not say")
    p.add_argument(
        "--person",
        help="which person to track when several are seen: a rank among person tracks (0 = most seen), "
        "'largest' or 'smallest' (default: per format, see docs/formats.md)",
    )
    p.add_argument("--video", type=int, help="which video of a multi-video file (VASC arrays) to read")


def build_parser() -> argparse.ArgumentParser:
    from egosim import __version__

    parser = _Parser(prog="egosim", description="Infant keypoints → humanoid embodiments → first-person streams.")
    parser.add_argument("--version", action="version", version=f"egosim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("import", help="read any supported input, write the canonical session (or .trc)")
    _add_input_arguments(p)
    p.add_argument("-o", "--output", required=True, help="output file: .trc writes TRC, else the canonical .npz")
    p.set_defaults(func=cmd_import)

    p = sub.add_parser("triangulate", help="2D keypoints per camera + calibration → 3D session")
    p.add_argument("--calibration", required=True, help="Pose2Sim/Anipose TOML or egosim JSON calibration")
    p.add_argument("views", nargs="+", help="one 2D keypoint input per camera (e.g. OpenPose JSON folders), one folder of per-camera folders, or one video per camera")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--fps", type=float)
    p.add_argument("--min-confidence", type=float, default=0.3, dest="min_confidence")
    p.add_argument("--max-reprojection-px", type=float, default=None, dest="max_reprojection_px",
                   help="switch off a camera for a keypoint above this error (default 15; 20 for videos)")
    p.add_argument("--up-axis", dest="up_axis", choices=["x", "y", "z", "-x", "-y", "-z"])
    p.add_argument("--report", help="also write per-keypoint and per-frame reprojection errors (JSON)")
    p.add_argument("--person", default="auto", help="who to triangulate when several people are in view: auto (the "
                   "infant if one body is clearly the smallest, else the person seen by most cameras), infant, all "
                   "(-o x.npz writes x_p0.npz, x_p1.npz, …) or a person number N (0 = seen by most cameras)")  # fmt: skip
    p.add_argument("--association-px", type=float, default=20.0, dest="association_px",
                   help="median reprojection error (px) under which a view belongs to a person (default 20; "
                   "5%% of the person's size in the image when larger)")  # fmt: skip
    from egosim.video.cli import add_pose_command, add_video_arguments  # CONTRACT §11

    add_video_arguments(p)
    p.set_defaults(func=cmd_triangulate)
    add_pose_command(sub)

    from egosim.lifting.cli import add_lift_command  # CONTRACT §11

    add_lift_command(sub)

    p = sub.add_parser("retarget", help="calibrate, retarget, replay; write report.json and streams.mcap")
    _add_input_arguments(p)
    p.add_argument("--embodiment", required=True, help="plugin name (see `egosim plugins`)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--modalities", help="comma list of proprioception,touch,vision,vestibular")
    p.add_argument("--frames", help="frame range A:B, Python slice style (0:300, 100:, :50)")
    p.add_argument("--option", action="append", metavar="KEY=VALUE", help="embodiment option (repeatable)")
    p.add_argument("--cutoff-hz", type=float, dest="cutoff_hz", help="zero-phase low-pass cut-off before retargeting")
    p.add_argument("--json", action="store_true", help="no progress bar")
    p.add_argument("--coding", nargs="+", metavar="FILE", help="an expert's coding of this session (TinyTouch, "
                   "Datavyu or plain CSV): the report's annotations then compare with it")  # fmt: skip
    p.add_argument("--coding-fps", type=float, dest="coding_fps", help="frame rate of a coding that does not say")
    p.add_argument("--allow-partial", action="store_true", dest="allow_partial",
                   help="run an input the metrics cannot cover (no MidHip, fewer than 3 end effectors, < 8 keypoints)")
    p.add_argument("--export", help="comma list of mot,csv,trc,npz written beside the report (default: all; none "
                                    "for none): joint angles for OpenSim and spreadsheets, retargeted keypoints, "
                                    "proprioception arrays (docs/formats.md)")
    p.add_argument("--image-format", dest="image_format", choices=("png", "jpeg", "raw"), default="png",
                   help="the eyes in streams.mcap: png (lossless CompressedImage, default), jpeg (smallest, "
                        "fastest) or raw (RawImage rgb8)")  # fmt: skip
    p.set_defaults(func=cmd_retarget)

    p = sub.add_parser("annotate", help="self-touch and hand regard of a retarget output, compared with codings")
    p.add_argument("result_dir", help="the --out folder of `egosim retarget` (streams.mcap + report.json)")
    p.add_argument("--coding", nargs="+", metavar="FILE", help="expert coding file(s) to compare with")
    p.add_argument("--fps", type=float, help="frame rate of a coding that does not say")
    p.add_argument("--min-duration-ms", type=float, default=280.0, dest="min_duration_ms",
                   help="shortest touch counted, ms (default 280, the seed paper's rule)")  # fmt: skip
    p.add_argument("--out", required=True, help="output folder: annotations.json and the figures")
    p.set_defaults(func=cmd_annotate)

    from egosim.analysis.cli import add_compare_command  # CONTRACT §9

    add_compare_command(sub)

    p = sub.add_parser("calibrate", help="print the body calibration estimated from a session")
    _add_input_arguments(p)
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("plugins", help="list embodiment plugins and their status")
    p.add_argument("--json", action="store_true")
    p.add_argument("--options", metavar="NAME", help="list the options of embodiment NAME (what `retarget --option` "
                   "takes: type, default, range or choices, unit); with --json their JSON Schema")  # fmt: skip
    p.set_defaults(func=cmd_plugins)

    p = sub.add_parser("coding", help="expert self-touch codings (TinyTouch, Datavyu, plain CSV); see docs/codings.md")
    coding = p.add_subparsers(dest="coding_command", required=True, parser_class=_Parser)
    p = coding.add_parser("import", help="read coding files of one recording, write egosim's coding JSON")
    p.add_argument("files", nargs="+", metavar="FILE", help="coding files (several per-limb files merge)")
    p.add_argument("--fps", type=float, help="frame rate when the files state none")
    p.add_argument("--format", help="force the format: tinytouch-export, tinytouch-per-limb, tinytouch-unified, "
                   "tinytouch-sorted, datavyu, plain-csv")  # fmt: skip
    p.add_argument("--template", choices=["default", "new-template"], help="TinyTouch template when the zone names fit both")
    p.add_argument("--convention", choices=["anatomical", "mirrored"], help="left/right reading of numbered zones when no program version says")
    p.add_argument("--min-duration-ms", type=float, default=0.0, dest="min_duration_ms", help="drop shorter touches (default 0: as coded)")
    p.add_argument("--source", choices=["manual", "reviewed"], default="manual", help="reviewed: an expert's corrections of detections")
    p.add_argument("-o", "--output", required=True, help="output JSON (the coding and its summary)")
    p.set_defaults(func=cmd_coding_import)

    try:  # CONTRACT §10: `egosim robot play` (the icub plugin's robot backends)
        from egosim_icub.cli import add_robot_command
    except ImportError:
        pass
    else:
        add_robot_command(sub)

    from egosim.batch import add_parser as add_batch_parser  # CONTRACT §9

    add_batch_parser(sub)

    try:
        from egosim.server_cli import add_commands
    except ImportError:  # the service is optional for the offline commands
        pass
    else:
        add_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    choose_mujoco_gl()  # MuJoCo picks its OpenGL backend at first import (egosim.rendering)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"egosim: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("egosim: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # internal error: one line unless debugging
        if os.environ.get("EGOSIM_DEBUG"):
            traceback.print_exc()
        print(f"egosim: internal error: {type(exc).__name__}: {exc} (set EGOSIM_DEBUG=1 for a traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
