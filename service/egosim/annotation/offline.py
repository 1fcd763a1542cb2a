"""`egosim annotate RESULT_DIR`: re-derive a finished job's annotation from its streams with other settings, and
compare it with expert codings. Reads the per-frame ``/annotations/contact_state`` and ``…/regard_state`` the
job wrote (already labelled through the embodiment's body map, so no simulator is needed)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from egosim.annotation.compare import compare
from egosim.annotation.contacts import state_from_message
from egosim.annotation.detect import (
    CONTACT_STATE_TOPIC,
    REGARD_STATE_TOPIC,
    AnnotationOptions,
    Annotations,
    from_states,
)
from egosim.annotation.episodes import Coding
from egosim.annotation.events import recording_seconds
from egosim.annotation.figures import distribution_figure
from egosim.bodymap import HANDS
from egosim.errors import InputError


def read_states(result_dir: Path) -> tuple[np.ndarray, list | None, dict[str, np.ndarray] | None, dict[str, Any]]:
    """(frame times, per-frame contact states or None, per-hand regard flags or None, report) of a job folder."""
    from egosim.streams import iter_messages

    mcap_path, report_path = result_dir / "streams.mcap", result_dir / "report.json"
    if not mcap_path.is_file() or not report_path.is_file():
        raise InputError(f"{result_dir} is not a retarget output folder (it needs streams.mcap and report.json); "
                         "pass the --out folder of `egosim retarget`")  # fmt: skip
    report = json.loads(report_path.read_text())
    contacts: dict[int, Any] = {}
    regard: dict[int, Any] = {}
    for topic, t_ns, message in iter_messages(mcap_path, [CONTACT_STATE_TOPIC, REGARD_STATE_TOPIC]):
        target = contacts if topic == CONTACT_STATE_TOPIC else regard
        target[t_ns] = message
    if not contacts and not regard:
        raise InputError(f"{mcap_path} has no /annotations/ state: the job's embodiment labels no body map or the "
                         "job ran without touch and vision; rerun with --modalities including touch")  # fmt: skip
    times_ns = sorted(set(contacts) | set(regard))
    times = np.array(times_ns, dtype=float) / 1e9
    states = [state_from_message(contacts.get(t, {})) for t in times_ns] if contacts else None
    regarded = {h: np.array([bool(regard.get(t, {}).get(h)) for t in times_ns]) for h in HANDS} if regard else None
    return times, states, regarded, report


def annotate_result(
    result_dir: Path,
    coding: Coding | None,
    out_dir: Path,
    *,
    min_duration_s: float = 0.28,
) -> dict[str, Any]:
    """Write ``out_dir/annotations.json`` (+ figures) and return it. A `coding` that runs past the job's
    recording is refused (`egosim.coding.check_duration`)."""
    times, states, regarded, report = read_states(result_dir)
    if coding is not None:
        from egosim.coding import check_duration

        check_duration(coding, recording_seconds(times))
    previous = report.get("annotations") or {}
    annotated: Annotations = from_states(
        times, states, regarded, AnnotationOptions.with_min_duration(min_duration_s),
        regard_score=(previous.get("babybench") or {}).get("hand_regard"),
    )  # fmt: skip
    result = annotated.report()
    result["embodiment"] = report.get("embodiment")
    out_dir.mkdir(parents=True, exist_ok=True)
    series = {f"simulated ({report.get('embodiment', '?')})": result["self_touch"]["distribution"]} if result["self_touch"] else {}
    if coding is not None:
        result["comparison"] = compare(annotated.coding, coding, min_duration_s=min_duration_s)
        result["coding"] = {"source": coding.source, "format": coding.format, "files": list(coding.files), "fps": coding.fps}
        series[coding.source] = result["comparison"]["distribution"]["coded"]
    if series:
        figures = distribution_figure(series, out_dir / "self_touch_regions")
        result["figures"] = [p.name for p in figures]
    if states is not None:  # the detections in the experts' own tools, to validate rather than code anew
        from egosim.coding import write_datavyu, write_tinytouch

        fps = annotated.coding.fps or 25.0
        write_tinytouch(annotated.coding, out_dir / "self_touch_export.csv", fps=fps, n_frames=len(times))
        result["exports"] = ["self_touch_export.csv", "self_touch_metadata.json",
                             *(p.name for p in write_datavyu(annotated.coding, out_dir, "self_touch"))]  # fmt: skip
    (out_dir / "annotations.json").write_text(json.dumps(result, indent=2, allow_nan=False))
    return result


def summary_line(result: dict[str, Any]) -> dict[str, Any]:
    """The CLI's last stdout line (CONTRACT §8)."""
    touch = result.get("self_touch") or {}
    regard = result.get("hand_regard") or {}
    line: dict[str, Any] = {
        "self_touch": {"episodes": touch.get("episodes"), "distribution": touch.get("distribution")},
        "hand_regard": {"episodes": regard.get("episodes", 0), "seconds": regard.get("seconds", 0.0)},
    }
    if "comparison" in result:
        c = result["comparison"]
        line["comparison"] = {
            "total_variation": c["total_variation"],
            "event_f1": c["event_f1"],
            "hand_regard_f1": (c["hand_regard"]["event_f1"] or {}).get("all"),
            "kappa": c["kappa"]["all"],
            "offset_s": c["offset"]["best_s"],
        }
    return line
