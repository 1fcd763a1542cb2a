"""Batches of sessions × embodiments (CONTRACT §9): `egosim batch INPUT_DIR --embodiments A,B --out DIR`, and the
summary table the CLI (`DIR/summary.csv`) and the API (`GET /api/v1/batches/{id}/summary`) share.

Each session is one entry of INPUT_DIR (a file, or a folder for folder formats such as OpenPose JSON), read with
`egosim.io.read_input` (any importable format; mixed formats are fine). Each job writes
`DIR/<session>/<embodiment>/` exactly as `egosim retarget --out` does. A file that cannot be read, or a job that
fails, is one failed row with its one-line reason; the others go on. Re-running the same command resumes: a
result folder that already holds a finished `report.json` (written last, atomically, by the pipeline) is not run
again.

This module imports nothing heavy at import time: the API uses the summary helpers.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from egosim.errors import EgosimError, InputError

#: the report's top-level numbers (egosim.pipeline.top_level without "embodiment"; "timings" as its total)
REPORT_COLUMNS = ("frames", "mae_position_mm", "mae_orientation_deg", "mae_velocity_deg_per_step", "position_scale",
                  "retarget_seconds", "frames_per_second", "total_seconds")
#: one row per job
SUMMARY_COLUMNS = ("session", "embodiment", "status", "error", *REPORT_COLUMNS)
REPORT = "report.json"
SUMMARY = "summary.csv"
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


def report_numbers(report: Mapping[str, Any] | None) -> dict[str, Any]:
    """The summary's number columns of one job's report (None where the report has no such number)."""
    report = report if isinstance(report, Mapping) else {}
    row: dict[str, Any] = {c: report.get(c) for c in REPORT_COLUMNS[:-1]}
    timings = report.get("timings")
    row["total_seconds"] = timings.get("total") if isinstance(timings, Mapping) else None
    for key, value in row.items():
        if not isinstance(value, int | float) or isinstance(value, bool):
            row[key] = None
    return row


def one_line(message: object, limit: int = 500) -> str:
    return " ".join(str(message).split())[:limit]


def summary_csv(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] = SUMMARY_COLUMNS) -> str:
    """The rows as CSV text (a header, then one line per row; missing numbers empty)."""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({c: "" if row.get(c) is None else row.get(c) for c in columns})
    return out.getvalue()


# -- the CLI batch ----------------------------------------------------------------------------------------
@dataclass
class BatchJobResult:
    session: str
    embodiment: str
    status: str  # succeeded | failed
    error: str = ""
    report: dict[str, Any] = field(default_factory=dict)
    skipped: bool = False  # resumed: the folder already held a finished report

    def row(self) -> dict[str, Any]:
        return {"session": self.session, "embodiment": self.embodiment, "status": self.status, "error": self.error,
                **report_numbers(self.report)}


def session_inputs(input_dir: Path, exclude: Path | None = None) -> list[tuple[str, Path]]:
    """(session name, path) for every entry of `input_dir`, sorted; names are file names without their extension
    made safe for a folder name (the full name when two entries share a stem)."""
    if not input_dir.is_dir():
        raise InputError(f"{input_dir}: not a folder; egosim batch takes a folder of session files")
    skip = exclude.resolve() if exclude is not None else None
    entries = [p for p in sorted(input_dir.iterdir()) if not p.name.startswith(".") and p.resolve() != skip]
    entries = [p for p in entries if p.is_file() or p.is_dir()]
    stems = [p.name.split(".")[0] if p.is_file() else p.name for p in entries]
    names: list[tuple[str, Path]] = []
    seen: set[str] = set()
    for stem, path in zip(stems, entries, strict=True):
        name = _UNSAFE.sub("_", stem if stems.count(stem) == 1 else path.name).strip("._") or "session"
        while name in seen:
            name += "_"
        seen.add(name)
        names.append((name, path))
    if not names:
        raise InputError(f"{input_dir}: no session files in it")
    return names


def finished_report(folder: Path) -> dict[str, Any] | None:
    """The report of a finished job folder, or None (no report, or one that cannot be read)."""
    try:
        report = json.loads((folder / REPORT).read_text())
    except (OSError, ValueError):
        return None
    return report if isinstance(report, dict) else None


def check_embodiments(embodiments: Sequence[str], modalities: Sequence[str] | None, options: Mapping[str, Any]) -> None:
    """Every embodiment exists, offers the modalities and knows the options (InputError naming the problem)."""
    from egosim import registry
    from egosim.options import check_options

    for name in embodiments:
        info = registry.get(name)
        assert info.manifest is not None
        missing = sorted(set(modalities or ()) - set(info.manifest.modalities))
        if missing:
            raise InputError(f"embodiment {name!r} has no {', '.join(missing)}; it offers {sorted(info.manifest.modalities)}")
        check_options(options, info.manifest)


ProgressFn = Callable[[float, str], None]


def run_batch(
    input_dir: str | os.PathLike[str],
    embodiments: Sequence[str],
    out_dir: str | os.PathLike[str],
    *,
    modalities: Sequence[str] | None = None,
    options: Mapping[str, Any] | None = None,
    fps: float | None = None,
    age_months: float | None = None,
    progress: ProgressFn | None = None,
    on_job: Callable[[int, int, BatchJobResult], None] | None = None,
) -> dict[str, Any]:
    """Every session of `input_dir` on every embodiment; writes `out_dir/<session>/<embodiment>/` and
    `out_dir/summary.csv`. Returns the CLI's last line: {"jobs", "succeeded", "failed", "summary"}."""
    from egosim.io import read_input
    from egosim.pipeline import run_retarget

    embodiments = list(dict.fromkeys(e.strip() for e in embodiments if e.strip()))
    if not embodiments:
        raise InputError("--embodiments names no embodiment; e.g. --embodiments mimo,emfant,pycub")
    options = dict(options or {})
    check_embodiments(embodiments, modalities, options)
    out = Path(out_dir)
    sessions = session_inputs(Path(input_dir), exclude=out)
    out.mkdir(parents=True, exist_ok=True)
    total = len(sessions) * len(embodiments)
    results: list[BatchJobResult] = []
    show = progress or (lambda fraction, message="": None)

    def done(result: BatchJobResult) -> None:
        results.append(result)
        if on_job is not None:
            on_job(len(results), total, result)

    for name, path in sessions:
        folders = {e: out / name / e for e in embodiments}
        reports = {e: finished_report(f) for e, f in folders.items()}
        todo = [e for e in embodiments if reports[e] is None]
        for e in embodiments:
            if reports[e] is not None:
                done(BatchJobResult(name, e, "succeeded", report=reports[e], skipped=True))
        if not todo:
            continue
        show(len(results) / total, f"{name}: reading")
        started = time.perf_counter()
        try:
            session = read_input(path, fps=fps, age_months=age_months)
        except Exception as exc:  # an unreadable file is a failed row, never the end of the batch
            reason = one_line(exc if isinstance(exc, EgosimError) else f"internal error: {type(exc).__name__}: {exc}")
            for e in todo:
                done(BatchJobResult(name, e, "failed", error=reason))
            continue
        import_seconds = time.perf_counter() - started
        for e in todo:
            base = len(results)

            def step(fraction: float, message: str = "", base: int = base, e: str = e, name: str = name) -> None:
                show((base + max(0.0, min(1.0, fraction))) / total, f"{name}/{e}: {message}")

            try:
                report = run_retarget(session, e, folders[e], modalities=modalities, options=options,
                                      age_months=age_months, progress=step, import_seconds=import_seconds)
            except Exception as exc:  # one failed job does not stop the others
                reason = exc if isinstance(exc, EgosimError) else f"internal error: {type(exc).__name__}: {exc}"
                done(BatchJobResult(name, e, "failed", error=one_line(reason)))
            else:
                done(BatchJobResult(name, e, "succeeded", report=report))
    show(1.0, "done")
    summary = out / SUMMARY
    tmp = out / f".{SUMMARY}.tmp"
    tmp.write_text(summary_csv([r.row() for r in results]))
    os.replace(tmp, summary)
    succeeded = sum(r.status == "succeeded" for r in results)
    return {"jobs": len(results), "succeeded": succeeded, "failed": len(results) - succeeded, "summary": str(summary)}


def cmd_batch(args) -> int:  # an argparse.Namespace
    """`egosim batch`: the JSON line last on stdout; exit 0 when the batch ran (failed jobs are rows of the
    summary, with their reason), 2 when it could not start (no such folder, unknown embodiment or option)."""
    from egosim.cli import parse_option_pairs, print_json, progress_printer

    bar = progress_printer(sys.stderr.isatty() and not args.json)
    quiet_lines = sys.stderr.isatty() and not args.json  # the bar shows progress; else one line per job

    def on_job(i: int, n: int, result: BatchJobResult) -> None:
        if not quiet_lines:
            note = " (done before)" if result.skipped else (f": {result.error}" if result.error else "")
            print(f"[{i}/{n}] {result.session}/{result.embodiment} {result.status}{note}", file=sys.stderr, flush=True)

    modalities = [m.strip() for m in args.modalities.split(",") if m.strip()] if args.modalities else None
    result = run_batch(
        args.input_dir, args.embodiments.split(","), args.out, modalities=modalities, options=parse_option_pairs(args.option),
        fps=args.fps, age_months=args.age_months, progress=bar, on_job=on_job,
    )
    print_json(result)
    return 0


def add_parser(sub) -> None:  # argparse's subparsers action
    p = sub.add_parser("batch", help="a folder of sessions on several embodiments; DIR/<session>/<embodiment>/ + summary.csv")
    p.add_argument("input_dir", help="folder of session files (any importable format, mixed)")
    p.add_argument("--embodiments", required=True, help="comma list of plugin names, e.g. mimo,emfant,pycub")
    p.add_argument("--out", required=True, help="output folder (a re-run skips jobs whose folder holds a finished report)")
    p.add_argument("--modalities", help="comma list of proprioception,touch,vision,vestibular (every embodiment must offer them)")
    p.add_argument("--option", action="append", metavar="KEY=VALUE", help="embodiment option for every job (repeatable)")
    p.add_argument("--fps", type=float, help="frame rate of files that state none")
    p.add_argument("--age-months", type=float, dest="age_months", help="infant age in months (0-24), for every session")
    p.add_argument("--json", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_batch)
