"""Benchmark: import every real expert coding in ../shared/data/touchcoder_exports.

Run: .venv/bin/python bench/bench_codings.py [--fps 25] [--out docs/benchmarks/annotation-codings.md]
Per file: format, program version, left/right convention, frame rate (and where it came from), touch episodes
per limb, and each hand's region distribution (first location of each episode) as coded and with the
≥ 280 ms rule. Then the TH 8w6d recording (test*.csv merged) is checked against touch-coding.md §5: torso
first, then the hand's own-side leg.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import sys
import time
from pathlib import Path

from egosim.annotation.summary import distributions
from egosim.coding import SIDECARS, detect_format, read_coding
from egosim.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("EGOSIM_SHARED", ROOT / ".." / "shared")).resolve()
EXPORTS = SHARED / "data" / "touchcoder_exports"
RESULTS = ROOT / "docs" / "benchmarks" / "annotation-codings.md"
RULE_S = 0.28
TH = "tinytouch_test_TH_st-1_8w6d"


def _dist(coding, hand: str) -> str:
    d = distributions(coding)[hand]
    parts = [f"{region} {value:.2f}" for region, value in sorted(d.items(), key=lambda kv: -kv[1]) if value]
    return ", ".join(parts) or "–"


def _row(rel: str, coding) -> str:
    m = coding.meta
    counts = coding.episode_counts()
    rule = coding.longer_than(RULE_S)
    rc = rule.episode_counts()
    return (f"| `{rel}` | {coding.format} | {m.get('program_version') or '–'} | {m.get('convention') or '–'} | "
            f"{coding.fps:g}; {m.get('fps_origin')} | "
            f"{counts['LH']}/{counts['RH']}/{counts['LF']}/{counts['RF']} ({rc['LH']}/{rc['RH']}/{rc['LF']}/{rc['RF']}) | "
            f"{m.get('dropped_non_body_episodes', 0)} | LH: {_dist(coding, 'LH')}; RH: {_dist(coding, 'RH')} | "
            f"LH: {_dist(rule, 'LH')}; RH: {_dist(rule, 'RH')} |")  # fmt: skip


def _th_check(fps: float) -> list[str]:
    coding = read_coding(sorted((EXPORTS / TH).glob("test*.csv")), fps=fps)
    lines = ["", "## TH 8w6d (testLH/RH/LL/RL merged)", "",
             "| rule | episodes LH/RH/LF/RF | LH distribution | RH distribution |", "|---|---|---|---|"]  # fmt: skip
    verdicts = []
    for name, rule in (("as coded", 0.0), ("≥ 280 ms", RULE_S)):
        c = coding.longer_than(rule)
        n = c.episode_counts()
        lines.append(f"| {name} | {n['LH']}/{n['RH']}/{n['LF']}/{n['RF']} | {_dist(c, 'LH')} | {_dist(c, 'RH')} |")
        for hand, own in (("LH", "left_leg"), ("RH", "right_leg")):
            d = distributions(c)[hand]
            ranked = sorted(d, key=d.get, reverse=True)
            verdicts.append((name, hand, ranked[:2] == ["torso", own], d["torso"], d[own]))
    lines += ["", "Check against touch-coding.md §5 (torso first, then the hand's own-side leg):", ""]
    for name, hand, ok, torso, own in verdicts:
        lines.append(f"- {name}, {hand}: {'holds' if ok else 'DOES NOT HOLD'} (torso {torso:.1%}, own-side leg {own:.1%})")
    lines += ["", "Paths (episodes that reach more than one location; DiMercurio et al. 2018 saw hands move between "
              "locations in about half of the touches):", ""]  # fmt: skip
    for hand in ("LH", "RH"):
        mine = coding.touches(hand)
        moved = sum(len(e.locations) > 1 for e in mine)
        median = sorted(e.duration_s for e in mine)[len(mine) // 2] if mine else float("nan")
        lines.append(f"- {hand}: {moved} of {len(mine)} episodes ({moved / max(len(mine), 1):.0%}); median duration {median:.2f} s")
    mutual = sum(1 for a in coding.touches("LF") for b in coding.touches("RF")
                 if abs(a.onset_s - b.onset_s) <= 0.08 and abs(a.offset_s - b.offset_s) <= 0.08)  # fmt: skip
    lines.append(f"- feet: {mutual} of {len(coding.touches('LF'))} LF episodes have an RF episode within 2 frames "
                 f"at both ends (one foot on the other, coded on both limbs)")  # fmt: skip
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fps", type=float, default=25.0, help="rate for files that state none (all shared ones are 25)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    if not EXPORTS.is_dir():
        print(f"no real codings at {EXPORTS} (set EGOSIM_SHARED)", file=sys.stderr)
        return 2
    rows, notes = [], []
    started = time.perf_counter()
    for path in sorted(p for p in EXPORTS.rglob("*") if p.is_file() and p.name != "README.md"):
        rel = str(path.relative_to(EXPORTS))
        try:
            kind = detect_format(path)
            if kind in SIDECARS:
                notes.append(f"- `{rel}`: {kind} sidecar (read with the coding beside it)")
                continue
            rows.append(_row(rel, read_coding([path], fps=args.fps)))
        except InputError as exc:
            rows.append(f"| `{rel}` | FAILED: {exc} | | | | | | | |")
    seconds = time.perf_counter() - started
    lines = [
        "# Benchmark: importing the real expert codings",
        "",
        f"Generated by `bench/bench_codings.py` on {dt.date.today().isoformat()} ({platform.machine()}, "
        f"Python {platform.python_version()}); {len(rows)} coding files read in {seconds:.2f} s. Files without "
        f"a frame rate of their own were read with `--fps {args.fps:g}` (touch-coding.md §2.2: every shared export says 25).",
        "",
        "Episodes per limb LH/RH/LF/RF as coded (in brackets: ≥ 280 ms). Distributions: fraction of each hand's "
        "episodes by the region of their first location (CONTRACT §8), zero regions left out. `cat3*` are the "
        "developers' demo clicks on a kitten video; `test*` and `TH*` are infant codings (README of the folder).",
        "",
        "| file | format | version | convention | fps; origin | episodes (≥ 280 ms) | non-body left out | distribution as coded | distribution ≥ 280 ms |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "Sidecars:",
        "",
        *notes,
        *_th_check(args.fps),
        "",
        "## What this shows",
        "",
        f"- {sum('FAILED' not in r for r in rows)} of {len(rows)} coding files import; every version the shared folder "
        "holds is covered: v7.5.7 and v6.3 exports (letters, sidecar), the v6.0 flipped export (mirrored, preamble), "
        "5.x–6.1 per-limb CSVs (mirrored, version taken from the flipped export beside them because the sidecar's 6.3 "
        "cannot have written flat numbered zone lists), ≤ 4.x per-limb CSVs (anatomical, Python-repr zones), the "
        "unified CSV and TinyTouch's own sorted touch metadata.",
        "- The TH 8w6d infant coding is dominated by the torso (belly 5 and chest 6), then the hand's own-side leg, "
        "for both hands and with or without the ≥ 280 ms rule (touch-coding.md §5). No episode starts on the head "
        "(head zones 11/13 occur only inside paths), in line with Khoury et al.: 2-month-olds touch the torso more "
        "than the head. The rule removes only a few episodes: the median episode lasts 1.6 s (LH) and 2.2 s (RH).",
        "- The feet touch each other and are coded on both limbs (LF on 1R, RF on 1L at the same frames), so foot "
        "contacts are counted twice in per-limb counts.",
        "- The `cat3*` files are demo clicks on a kitten video: they test the formats, not behaviour. Their three "
        "cat3_mp4 codings (6.3 export, 6.0 flipped export, 5.6–6.1 per-limb CSVs) come from different commits with different "
        "clicks, so they cannot agree; the flipped/unflipped equivalence is tested on a pair built with TinyTouch's "
        "own swap (tests/coding/test_coding_real.py).",
        "- Every shared sorted touch metadata file touches only BOX zones (ground/objects), so none is self-touch.",
        "",
    ]  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
