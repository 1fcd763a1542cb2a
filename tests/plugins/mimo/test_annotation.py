"""MIMo annotates the scripted self-touch session end to end: `egosim retarget … --coding` and `egosim annotate`
on the noisy keypoints, scored against the scripted truth; the TinyTouch export re-imports to the same events.

#12's target F1 ≥ 0.9 is held with two false alarms to spare (0.94 measured); TV is measured 0.05 / 0.10 (the
target is ≤ 0.10: a left hand that slides 1–4 mm along its shin counts as touching it, where the truth keeps
3–5 mm), bounded here with the same spare (docs/benchmarks/annotation.md has the measured numbers)."""

from __future__ import annotations

import json
from pathlib import Path

import egosim
import pytest
from egosim.cli import main as egosim_main
from egosim.coding import read_coding

SAMPLES = Path(egosim.__file__).parent / "samples"
SESSION = SAMPLES / "scripted_touch.npz"
TRUTH = SAMPLES / "scripted_touch_truth.csv"
TRUTH_TINYTOUCH = SAMPLES / "scripted_touch_truth_tinytouch_export.csv"


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    out = tmp_path_factory.mktemp("scripted-mimo")
    code = egosim_main(["retarget", str(SESSION), "--embodiment", "mimo", "--out", str(out), "--json",
                        "--modalities", "touch", "--coding", str(TRUTH)])  # fmt: skip
    assert code == 0
    return out, json.loads((out / "report.json").read_text())


def test_report_has_annotations_scored_against_the_truth(job):
    _, report = job
    annotations = report["annotations"]
    assert set(annotations["self_touch"]["distribution"]) == {"LH", "RH"}
    for hand in ("LH", "RH"):
        assert sum(annotations["self_touch"]["distribution"][hand].values()) == pytest.approx(1.0)
    assert annotations["hand_regard"]["episodes"] >= 4
    c = annotations["comparison"]
    assert c["event_f1"]["all"] >= 0.9, c["events"]["all"]
    assert c["events"]["all"]["located_f1"] >= 0.9
    assert max(c["total_variation"].values()) <= 0.15, c["total_variation"]
    assert c["hand_regard"]["event_f1"]["all"] >= 0.9, c["hand_regard"]
    assert c["kappa"]["all"] >= 0.85
    assert abs(c["offset"]["best_s"]) <= 0.2  # the session clock is the truth's


def test_annotate_rescores_and_writes_figures_and_exports(job, tmp_path, capsys):
    out, report = job
    code = egosim_main(["annotate", str(out), "--coding", str(TRUTH_TINYTOUCH), "--out", str(tmp_path)])
    assert code == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(line) == {"self_touch", "hand_regard", "comparison"}
    # the TinyTouch export of the truth codes touch only: same touch scores as the CSV, no hand-regard score
    assert line["comparison"]["event_f1"] == report["annotations"]["comparison"]["event_f1"]
    assert line["comparison"]["hand_regard_f1"] is None
    for name in ("annotations.json", "self_touch_regions.png", "self_touch_regions.svg", "self_touch_export.csv",
                 "self_touch_LH.csv"):
        assert (tmp_path / name).stat().st_size > 0, name


def test_detected_touches_reimport_from_the_tinytouch_export(job):
    out, report = job
    detected = [e for e in report["annotations"]["episodes"] if e["kind"] == "self_touch"]
    back = read_coding([out / "self_touch_export.csv"], source="reviewed")
    assert back.source == "reviewed" and back.fps == pytest.approx(25.0)
    # TinyTouch ≥ 6.2 has no ear zone of its own: the ear (16) comes back as the face (13)
    def ear_as_face(path):
        return tuple(loc.replace("16", "13") if loc.startswith("16") else loc for loc in path)

    key = [(e["limb"], round(e["onset_s"] * 25), round(e["offset_s"] * 25), ear_as_face(e["locations"]))
           for e in detected]  # fmt: skip
    again = [(e.limb, round(e.onset_s * 25), round(e.offset_s * 25), e.locations) for e in back.touches()]
    assert sorted(again) == sorted(key)


def test_a_longer_minimum_duration_counts_fewer_touches(job, tmp_path, capsys):
    out, _ = job
    counts = []
    for ms in ("280", "1000"):
        assert egosim_main(["annotate", str(out), "--min-duration-ms", ms, "--out", str(tmp_path / ms)]) == 0
        counts.append(sum(json.loads(capsys.readouterr().out.strip().splitlines()[-1])["self_touch"]["episodes"].values()))
    assert counts[1] < counts[0]
    assert egosim_main(["annotate", str(out), "--min-duration-ms", "-5", "--out", str(tmp_path / "x")]) == 2
