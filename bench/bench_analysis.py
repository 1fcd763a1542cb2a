"""Benchmark: the cross-embodiment invariance analysis (#13) on the bundled sample, beside the seed paper's §4.

Run: .venv/bin/python bench/bench_analysis.py [--embodiments mimo,emfant,pycub] [--results DIR] [--no-variants]
Each embodiment retargets the bundled SYNTHETIC session (`synthetic_infant.npz`, 2,900 frames at 30 fps) with its
default options and `--modalities proprioception,touch,vision` in a fresh `egosim retarget` process (pyCub takes
minutes; folders already in --results are reused, so run it once). Then `egosim compare` runs on the folders with
the defaults (1,000 shuffles, K = 1…50) and is timed as a whole process; variants (one modality at a time,
circular shuffles) follow unless --no-variants. Writes docs/benchmarks/analysis.md.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SESSION = ROOT / "service" / "egosim" / "samples" / "synthetic_infant.npz"
RESULTS = ROOT / "docs" / "benchmarks" / "analysis.md"
MODALITIES = "proprioception,touch,vision"
PAPER = {"spearman": "≈ 0.4 every pair", "shuffled": "< 0.2", "p": "0.001 (1,000 shuffles)", "index": "≈ 19 % plateau at K = 20"}


def retarget(embodiment: str, folder: Path) -> float | None:
    """Retarget into `folder` unless it already holds a result; the wall time, or None when reused."""
    if (folder / "report.json").is_file() and (folder / "streams.mcap").is_file():
        return None
    cmd = [sys.executable, "-m", "egosim.cli", "retarget", str(SESSION), "--embodiment", embodiment, "--out", str(folder),
           "--modalities", MODALITIES, "--json"]  # fmt: skip
    started = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"{embodiment}: exit {done.returncode}: {done.stderr.strip()[-800:]}")
    return round(time.perf_counter() - started, 1)


def compare(folders: list[Path], out: Path, *extra: str) -> tuple[dict, float]:
    cmd = [sys.executable, "-m", "egosim.cli", "compare", *map(str, folders), "--out", str(out), "--json", *extra]
    started = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"compare {' '.join(extra)}: exit {done.returncode}: {done.stderr.strip()[-800:]}")
    return json.loads((out / "analysis.json").read_text()), round(wall, 1)


def _pct(x: float) -> str:
    return f"{100 * x:.1f} %"


def write(walls: dict, analysis: dict, wall: float, variants: list[tuple[str, dict, float]], root: Path) -> None:
    names = analysis["embodiments"]
    idx = analysis["invariance_index"]
    at = idx["at"]
    lines = [
        "# Benchmark: cross-embodiment invariance analysis",
        "",
        f"`bench/bench_analysis.py`, {dt.date.today().isoformat()}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPU cores shared with other work. Method and options: [docs/analysis.md](../analysis.md).",
        "",
        "**The session is synthetic.** The bundled `synthetic_infant.npz` (2,900 frames, 30 fps, 96.7 s) is a MIMo-like "
        "model driven through plausible infant movement with tracker-like noise (service/egosim/samples/README.md). "
        "The seed paper analysed real infant videos; the comparison below checks that the analysis behaves like "
        "the paper's, not that egosim reproduces its data.",
        "",
        f"Each embodiment retargeted the session with its defaults and `--modalities {MODALITIES}` "
        f"(retarget wall: {', '.join(f'{n} {walls[n]} s' if walls.get(n) else f'{n} not timed' for n in names)}); "
        f"`egosim compare {' '.join(names)}` with the defaults: {analysis['windows']} windows of "
        f"{analysis['windowing']['length_s']:g} s every {analysis['windowing']['hop_s']:g} s, modalities "
        f"{', '.join(analysis['modalities'])}, K = {analysis['K']} for the triangle, {analysis['permutations']} "
        f"shuffles, kNN k = {analysis['knn']['k']}, seed {analysis['seed']}.",
        "",
        "## Similarity triangle (Spearman ρ of window distance structures, K = 20)",
        "",
        "| pair | ρ | shuffled ρ (mean, 95th pct) | p (one-sided) | ρ per aligned coordinate (alternative) | paper |",
        "|---|---|---|---|---|---|",
    ]
    for pair, rho in analysis["spearman"].items():
        null = analysis["spearman_null"][pair]
        lines.append(f"| {pair.replace('|', ' – ')} | {rho:.3f} | {null['mean']:.3f}, {null['q95']:.3f} | "
                     f"{analysis['p_values'][pair]:.4f} | {analysis['spearman_coordinates'][pair]:.3f} | "
                     f"ρ {PAPER['spearman']}, shuffled {PAPER['shuffled']}, p {PAPER['p']} |")  # fmt: skip
    lines += [
        "",
        f"p = {1 / (analysis['permutations'] + 1):.4f} is the smallest a {analysis['permutations']}-shuffle test can "
        "give ((b + 1)/(n + 1) with b = 0): no shuffle reached the observed ρ.",
        "",
        "## Invariance index (kNN transfer, min over pairs of the bidirectional mean)",
        "",
        "| K | index | per pair (bidirectional mean) | shuffled windows, GPA refitted | chance |",
        "|---|---|---|---|---|",
    ]
    for k in (1, 2, 5, 10, 15, 20, 25, 30, 40, 50):
        if k > len(idx["index"]):
            continue
        pairs = ", ".join(f"{p.replace('|', '–')} {_pct(v[k - 1])}" for p, v in idx["by_pair"].items())
        shuffled = _pct(idx["shuffled"][k - 1]) if idx.get("shuffled") else "–"
        lines.append(f"| {k} | **{_pct(idx['index'][k - 1])}** | {pairs} | {shuffled} | {_pct(idx['chance'])} |")
    lines += [
        "",
        f"At K = {at['K']}: index {_pct(at['index'])} (weakest pair {at['pair'].replace('|', ' – ')}); with "
        f"{at.get('permutations', 0)} shuffles of the windows (GPA refitted each time) the index is {_pct(at.get('shuffled', 0))} "
        f"on average, p = {at.get('p_value', float('nan')):.4f}. Paper: {PAPER['index']}. Directed accuracies at K = "
        f"{analysis['knn']['K']}: " + ", ".join(f"{d} {_pct(v)}" for d, v in analysis["knn"]["accuracy"].items()) + ".",
        "",
        "The curve does not plateau here: it keeps rising to "
        f"{_pct(idx['index'][-1])} at K = {idx['K'][-1]}, and so does the shuffled baseline "
        f"({_pct(idx['shuffled'][-1]) if idx.get('shuffled') else '–'}): with {analysis['windows']} windows, a "
        "K-dimensional orthogonal fit has K(K−1)/2 free parameters and matches more windows the larger K is, whether "
        "they correspond or not. Read the index against its shuffled curve, not against chance alone (docs/analysis.md §6).",
        "",
        "## Time",
        "",
        f"`egosim compare` on the three folders, one process, defaults ({analysis['permutations']} shuffles for ρ, "
        f"{analysis['options']['index_permutations']} for the index at K = 20, {analysis['options']['curve_shuffles']} per K "
        f"for the shuffled curve, K = 1…{idx['K'][-1]}): **{wall} s** wall (target ≤ 60 s). Steps (s): "
        + ", ".join(f"{k} {v:.2f}" for k, v in analysis["seconds"].items()) + ".",
        "",
    ]
    if variants:
        lines += ["## Variants", "", "| variant | windows | ρ per pair | p per pair | index at K = 20 | shuffled index | wall s |",
                  "|---|---|---|---|---|---|---|"]  # fmt: skip
        for label, v, w in variants:
            a = v["invariance_index"]["at"]
            lines.append(f"| {label} | {v['windows']} | " + ", ".join(f"{x:.3f}" for x in v["spearman"].values()) + " | "
                         + ", ".join(f"{x:.4f}" for x in v["p_values"].values())
                         + f" | {_pct(a['index'])} | {_pct(a.get('shuffled', 0))} | {w} |")  # fmt: skip
        lines += ["", "Pairs in the order " + ", ".join(p.replace("|", "–") for p in analysis["spearman"]) + ".", ""]
    lines += ["Figures: `similarity_triangle.png` and `invariance_index.png` (and .svg) in `<--results>/analysis/`; "
              "`egosim compare` writes them beside every analysis.json.", ""]  # fmt: skip
    RESULTS.write_text("\n".join(lines))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--embodiments", default="mimo,emfant,pycub")
    parser.add_argument("--results", default="/tmp/egosim-bench-analysis", help="folder for the retarget outputs (reused)")
    parser.add_argument("--no-variants", action="store_true")
    args = parser.parse_args()
    root = Path(args.results)
    names = args.embodiments.split(",")
    folders = [root / n for n in names]
    root.mkdir(parents=True, exist_ok=True)
    timed = root / "retarget_wall_s.json"  # wall times of earlier runs whose folders are reused
    walls = json.loads(timed.read_text()) if timed.is_file() else {}
    for n, f in zip(names, folders, strict=True):
        print(f"retarget {n} …", file=sys.stderr)
        wall = retarget(n, f)
        if wall is not None:
            walls[n] = wall
    timed.write_text(json.dumps(walls))
    analysis, wall = compare(folders, root / "analysis")
    print(json.dumps({"spearman": analysis["spearman"], "p_values": analysis["p_values"],
                      "index_at_20": analysis["invariance_index"]["at"], "wall_s": wall}), file=sys.stderr)  # fmt: skip
    variants = []
    if not args.no_variants:
        for label, extra in (("touch only", ["--modalities", "touch"]), ("proprioception only", ["--modalities", "proprioception"]),
                             ("vision only", ["--modalities", "vision"]), ("circular shuffles", ["--option", "shuffle=circular"]),
                             ("2 s windows", ["--window-s", "2", "--k-max", "40"])):  # fmt: skip
            v, w = compare(folders, root / ("variant-" + label.replace(" ", "-")), *extra)
            variants.append((label, v, w))
            print(label, json.dumps(v["spearman"]), file=sys.stderr)
    write(walls, analysis, wall, variants, root)
    print(RESULTS)


if __name__ == "__main__":
    main()
