"""Benchmark: behaviour annotation against known answers, per embodiment (#12).

Run: .venv/bin/python bench/bench_annotation.py [--embodiments mimo,emfant,pycub] [--frames A:B]
Each embodiment retargets the bundled SYNTHETIC scripted self-touch session (`scripted_touch.npz`, noisy keypoints
as a tracker would give them) with its default options, in a fresh `egosim retarget … --coding truth.csv`
process; the report's comparison with the scripted ground truth is tabulated. Writes the "Scripted session"
part of docs/benchmarks/annotation.md (the real codings' part is written by bench/bench_codings.py).
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "service" / "egosim" / "samples"
SESSION = SAMPLES / "scripted_touch.npz"
TRUTH = SAMPLES / "scripted_touch_truth.csv"
RESULTS = ROOT / "docs" / "benchmarks" / "annotation.md"
BEGIN, END = "<!-- scripted:begin -->", "<!-- scripted:end -->"


def run(embodiment: str, frames: str | None) -> dict:
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "egosim.cli", "retarget", str(SESSION), "--embodiment", embodiment,
               "--out", out, "--json", "--coding", str(TRUTH)]  # fmt: skip
        if frames:
            cmd += ["--frames", frames]
        started = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - started
        if done.returncode != 0:
            raise SystemExit(f"{embodiment}: exit {done.returncode}: {done.stderr.strip()[-800:]}")
        report = json.loads((Path(out) / "report.json").read_text())
    return {"wall_s": round(wall, 1), "report": report}


def _f(value, digits=2) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def section(results: dict[str, dict]) -> list[str]:
    lines = [
        BEGIN,
        "## Scripted session (synthetic, known answers)",
        "",
        f"`bench/bench_annotation.py`, {dt.date.today().isoformat()}, {platform.processor() or platform.machine()}; "
        "`scripted_touch.npz` (noisy keypoints) retargeted with each embodiment's defaults and compared with "
        "`scripted_touch_truth.csv` (≥ 280 ms on both sides, onset tolerance 0.5 s). Targets (#12): MIMo event "
        "F1 ≥ 0.9, region TV ≤ 0.10 per hand, hand-regard F1 ≥ 0.9; EMFANT and pyCub aim ≥ 0.8.",
        "",
        "| embodiment | position MAE mm | touch F1 (all) | LH F1 | RH F1 | located F1 | TV LH | TV RH | κ | hand-regard F1 | "
        "episodes detected / truth | wall s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        report = r["report"]
        c = report["annotations"]["comparison"]
        ev = c["events"]
        regard = (c["hand_regard"]["event_f1"] or {}).get("all")
        det, cod = c["episodes"]["detected"], c["episodes"]["coded"]
        lines.append(
            f"| {name} | {_f(report['mae_position_mm'])} | {_f(ev['all']['f1'])} | {_f(ev['LH']['f1'])} | "
            f"{_f(ev['RH']['f1'])} | {_f(ev['all']['located_f1'])} | {_f(c['total_variation']['LH'], 3)} | "
            f"{_f(c['total_variation']['RH'], 3)} | {_f(c['kappa']['all'])} | {_f(regard)} | "
            f"{sum(det.values())} / {sum(cod.values())} | {r['wall_s']} |"
        )
    lines += ["", "Per-hand region distributions (detected vs truth, %):", ""]
    for name, r in results.items():
        dist = r["report"]["annotations"]["comparison"]["distribution"]
        for hand in ("LH", "RH"):
            cells = ", ".join(
                f"{region} {100 * dist['detected'][hand][region]:.0f}/{100 * dist['coded'][hand][region]:.0f}"
                for region in dist["coded"][hand]
            )
            lines.append(f"- {name} {hand}: {cells}")
    lines += ["", END]
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--embodiments", default="mimo,emfant,pycub")
    parser.add_argument("--frames")
    args = parser.parse_args(argv)
    results = {}
    for name in args.embodiments.split(","):
        print(f"{name} ...", file=sys.stderr)
        results[name] = run(name, args.frames)
    text = RESULTS.read_text() if RESULTS.exists() else "# Behaviour annotation benchmarks\n\n"
    new = "\n".join(section(results))
    if BEGIN in text and END in text:
        text = text[: text.index(BEGIN)] + new + text[text.index(END) + len(END):]
    else:
        text = text.rstrip("\n") + "\n\n" + new + "\n"
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(text)
    print(RESULTS)
    return 0


if __name__ == "__main__":
    sys.exit(main())
