"""The cross-embodiment invariance analysis (seed paper §4; issue #13; CONTRACT §9): one session replayed on
several embodiments → window-wise features → PCA to K → GPA → the similarity triangle (Spearman ρ of distance
structures, shuffled baseline, permutation test) and the kNN transfer invariance index over K.
Every choice is explained in docs/analysis.md. Seeded: the same folders and options give the same numbers."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from itertools import combinations
from itertools import permutations as ordered_pairs
from pathlib import Path
from typing import Any

import numpy as np

from egosim.analysis import methods
from egosim.analysis.features import embodiment_blocks, normalise, valid_windows, window_grid
from egosim.analysis.options import MODALITIES, PAPER_MODALITIES, InvarianceOptions
from egosim.analysis.reader import ResultStreams, read_result
from egosim.errors import InputError

ProgressFn = Callable[..., None]

#: The seed paper's §4 numbers (López et al., ICDL 2026), written beside ours.
PAPER = {"source": "López et al., ICDL 2026, §4 (MIMo, EMFANT, iCub)", "spearman": 0.4, "spearman_shuffled_below": 0.2,
         "p_value": 0.001, "permutations": 1000, "index_plateau": 0.19, "K": 20}  # fmt: skip


def _quiet(fraction: float, message: str = "") -> None:
    return None


def pair_key(a: str, b: str) -> str:
    return f"{a}|{b}"


def directed_key(a: str, b: str) -> str:
    return f"{a}->{b}"


def embodiment_names(streams: Sequence[ResultStreams]) -> list[str]:
    """Plugin names; the same embodiment twice is told apart by its folder name (then by its position)."""
    names = [s.embodiment for s in streams]
    out = []
    for s, name in zip(streams, names, strict=True):
        out.append(f"{name}@{s.path.name}" if names.count(name) > 1 else name)
    return [f"{n}#{i + 1}" if out.count(n) > 1 else n for i, n in enumerate(out)]


def choose_modalities(streams: Sequence[ResultStreams], names: Sequence[str], opts: InvarianceOptions) -> list[str]:
    have = {name: set(s.modalities) for name, s in zip(names, streams, strict=True)}
    listing = "; ".join(f"{n}: {', '.join(sorted(m)) or 'none'}" for n, m in have.items())
    if opts.modalities is not None:
        missing = {n: [m for m in opts.modalities if m not in h] for n, h in have.items()}
        missing = {n: m for n, m in missing.items() if m}
        if missing:
            what = "; ".join(f"{n} lacks {', '.join(m)}" for n, m in missing.items())
            raise InputError(f"modalities {','.join(opts.modalities)} requested but {what} (found — {listing}); "
                             "pass modalities every folder has, or rerun `egosim retarget --modalities …`")  # fmt: skip
        return list(opts.modalities)
    common = [m for m in PAPER_MODALITIES if all(m in h for h in have.values())]
    if not common:
        raise InputError(f"the result folders share none of {', '.join(PAPER_MODALITIES)} (found — {listing}); "
                         "rerun `egosim retarget` with a common --modalities (e.g. proprioception), or pass "
                         f"modalities from {', '.join(MODALITIES)} that all have")  # fmt: skip
    return common


def run_invariance(
    result_dirs: Sequence[str | Path],
    out_dir: str | Path,
    *,
    options: dict[str, Any] | InvarianceOptions | None = None,
    progress: ProgressFn | None = None,
) -> dict[str, Any]:
    """Compare the result folders of one session on several embodiments; write ``out_dir/analysis.json`` and the
    figures (``similarity_triangle``, ``invariance_index`` as PNG + SVG) and return the analysis. Bad input
    raises `egosim.errors.InputError` naming the problem and the fix. `progress(fraction, message)`."""
    opts = InvarianceOptions.from_dict(options)  # type: ignore[arg-type]
    report = progress or _quiet
    clock = {"start": time.perf_counter()}
    seconds: dict[str, float] = {}

    def lap(step: str) -> None:
        now = time.perf_counter()
        seconds[step] = round(now - clock.setdefault("last", clock["start"]), 4)
        clock["last"] = now

    dirs = [Path(d) for d in result_dirs]
    if len(dirs) < 2:
        raise InputError(f"the invariance analysis compares 2 or more result folders (the same session on several "
                         f"embodiments), got {len(dirs)}: pass the --out folders of several `egosim retarget` runs")  # fmt: skip
    resolved = [d.resolve() for d in dirs]
    twice = sorted({str(d) for d in dirs if resolved.count(d.resolve()) > 1})
    if twice:
        raise InputError(f"result folder(s) {', '.join(twice)} given more than once: pass each embodiment's folder once")
    decode = opts.modalities if opts.modalities is not None else PAPER_MODALITIES
    streams = []
    for i, d in enumerate(dirs):
        report(0.3 * i / len(dirs), f"reading {d.name}")
        streams.append(read_result(d, modalities=decode, touch_locations=opts.touch_locations,
                                   touch_distance_m=opts.touch_distance_m, vision_grid=opts.vision_grid))  # fmt: skip
    lap("read")
    names = embodiment_names(streams)
    used = choose_modalities(streams, names, opts)
    warnings = _session_warnings(streams, names)

    # -- window features ----------------------------------------------------------------------------------
    report(0.3, "window features")
    grid = window_grid(streams, opts.window_s, opts.hop_s)
    features = [embodiment_blocks(s, grid, used) for s in streams]
    for name, f in zip(names, features, strict=True):
        lost = [m for m in used if not any(b.modality == m for b in f.blocks)]
        if lost:
            raise InputError(f"{name}'s {', '.join(lost)} streams cover too few of the {len(grid.starts_ns)} windows "
                             "(frames in under half of them); pass modalities without them or longer windows")  # fmt: skip
    ok = valid_windows(features, len(grid.starts_ns))
    n = int(ok.sum())
    if n <= opts.k_max or n < 4:
        most = max(n - 1, 1)
        raise InputError(f"only {n} windows of {opts.window_s:g} s (overlap {opts.overlap:g}) are common to every "
                         f"embodiment, too few for latent dimensions K up to {opts.k_max}: pass --k-max {most} or less, "
                         "a shorter window_s, or a longer session (at least k_max + 1 and 4 windows)")  # fmt: skip
    matrices, blocks_info = [], {}
    for name, f in zip(names, features, strict=True):
        matrix, info = normalise(f.blocks, ok)
        if matrix.shape[1] == 0:
            raise InputError(f"{name}'s {', '.join(used)} features do not vary over the windows (a still body, "
                             "no touch, a constant view): nothing to compare; use a session with movement")  # fmt: skip
        matrices.append(matrix)
        blocks_info[name] = info
    lap("features")

    # -- PCA, GPA, curve over K ---------------------------------------------------------------------------
    report(0.4, "PCA and GPA over K")
    pcas = [methods.pca(x, opts.k_max) for x in matrices]
    pairs = list(combinations(range(len(names)), 2))
    directed = list(ordered_pairs(range(len(names)), 2))
    chance = methods.knn_chance(n, opts.neighbours, opts.tolerance_windows)
    ks = list(range(1, opts.k_max + 1))
    curve: list[float] = []
    by_pair: dict[str, list[float]] = {pair_key(names[a], names[b]): [] for a, b in pairs}
    by_directed: dict[str, list[float]] = {directed_key(names[a], names[b]): [] for a, b in directed}
    rho_by_k: dict[str, list[float]] = {pair_key(names[a], names[b]): [] for a, b in pairs}
    k_head = min(opts.k_headline, opts.k_max)
    head_gpa = None
    # independent streams per test: one test's draws do not depend on another's number of shuffles
    rng_mantel, rng_index, rng_curve = (np.random.default_rng(s) for s in np.random.SeedSequence(opts.seed).spawn(3))
    curve_orders = [[methods.permutations(n, 1, rng_curve, opts.shuffle)[0] for _ in pcas[1:]]
                    for _ in range(opts.curve_shuffles)]  # fmt: skip
    curve_null: list[float] = []
    for k in ks:
        fit = methods.gpa([p.scores[:, :k] for p in pcas], reflection=opts.reflection,
                          max_iter=opts.gpa_iterations, tol=opts.gpa_tolerance)  # fmt: skip
        index, pair_means, accuracies = _index(fit.aligned, pairs, opts)
        curve.append(index)
        for (a, b), value in zip(pairs, pair_means, strict=True):
            by_pair[pair_key(names[a], names[b])].append(value)
        for (a, b), value in accuracies.items():
            by_directed[directed_key(names[a], names[b])].append(value)
        ranks = [methods.distance_ranks(z) for z in fit.aligned]
        for a, b in pairs:
            rho_by_k[pair_key(names[a], names[b])].append(methods.spearman(ranks[a], ranks[b]))
        if curve_orders:
            curve_null.append(float(np.mean([_shuffled_index(pcas, k, orders, pairs, opts) for orders in curve_orders])))
        if k == k_head:
            head_gpa = fit
        report(0.4 + 0.3 * k / len(ks), f"K = {k}")
    lap("curve")
    assert head_gpa is not None

    # -- the triangle at the headline K: ρ, shuffled baseline, permutation test -----------------------------
    report(0.7, "permutation tests")
    spearman, shuffled, p_values, null_info, coordinates = {}, {}, {}, {}, {}
    for a, b in pairs:
        key = pair_key(names[a], names[b])
        orders = methods.permutations(n, opts.permutations, rng_mantel, opts.shuffle)
        test = methods.mantel(head_gpa.aligned[a], head_gpa.aligned[b], orders)
        spearman[key] = test.observed
        shuffled[key] = test.null_mean
        p_values[key] = test.p_value
        null_info[key] = {"mean": test.null_mean, "sd": float(test.null.std()),
                          "q95": float(np.quantile(test.null, 0.95)), "max": float(test.null.max())}  # fmt: skip
        coordinates[key] = methods.spearman_coordinates(head_gpa.aligned[a], head_gpa.aligned[b])
    lap("permutations")
    report(0.8, "index permutation test")
    head_index = curve[k_head - 1]
    index_null = _index_null(pcas, k_head, pairs, n, opts, rng_index)
    lap("index_permutations")

    # -- output -------------------------------------------------------------------------------------------
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    worst = min(by_pair, key=lambda p: by_pair[p][k_head - 1])
    result: dict[str, Any] = {
        "kind": "invariance",
        "embodiments": names,
        "result_dirs": [str(d) for d in dirs],
        "modalities": used,
        "windows": n,
        "windowing": {**grid.to_dict(), "count": n, "overlap": opts.overlap,
                      "dropped": int(len(grid.starts_ns) - n), "starts_s": _round(grid.starts_ns[ok] / 1e9, 6)},  # fmt: skip
        "features": {name: {"dimensions": int(x.shape[1]), "blocks": blocks_info[name], "pca_rank": p.rank,
                            "explained_variance": _round(p.explained[: min(opts.k_max, 10)], 6)}
                     for name, x, p in zip(names, matrices, pcas, strict=True)},  # fmt: skip
        "K": k_head,
        "spearman": _round_map(spearman),
        "spearman_shuffled": _round_map(shuffled),
        "p_values": _round_map(p_values, 8),
        "spearman_null": {k: _round_map(v) for k, v in null_info.items()},
        "spearman_definition": "Spearman rho between the upper triangles of the windows' Euclidean distance "
                               "matrices in the two GPA-aligned K-dimensional latent spaces",
        "spearman_coordinates": _round_map(coordinates),
        "spearman_by_K": {k: _round(v) for k, v in rho_by_k.items()},
        "permutations": opts.permutations,
        "shuffle": opts.shuffle,
        "gpa": {"K": k_head, "scales": dict(zip(names, _round(head_gpa.scales, 8), strict=True)),
                "residual": round(head_gpa.residual, 8), "iterations": head_gpa.iterations,
                "reflection": opts.reflection},  # fmt: skip
        "knn": {"k": opts.neighbours, "tolerance_windows": opts.tolerance_windows, "K": k_head, "chance": round(chance, 8),
                "accuracy": {d: round(v[k_head - 1], 6) for d, v in by_directed.items()},
                "bidirectional": {p: round(v[k_head - 1], 6) for p, v in by_pair.items()}},  # fmt: skip
        "invariance_index": {
            "K": ks, "index": _round(curve), "chance": round(chance, 8), "unit": "fraction of windows",
            "at": {"K": k_head, "index": round(head_index, 6), "pair": worst,
                   **({"shuffled": round(float(index_null.mean()), 6),
                       "p_value": round(methods.p_value(head_index, index_null), 8),
                       "permutations": int(len(index_null))} if len(index_null) else {})},
            "shuffled": _round(curve_null), "shuffled_count": opts.curve_shuffles,
            "by_pair": {p: _round(v) for p, v in by_pair.items()},
            "by_directed_pair": {d: _round(v) for d, v in by_directed.items()},
        },  # fmt: skip
        "reference": PAPER,
        "options": opts.to_dict(),
        "seed": opts.seed,
        "warnings": warnings,
        "notes": {name: f.notes for name, f in zip(names, features, strict=True) if f.notes},
    }
    from egosim import __version__

    result["egosim_version"] = __version__
    report(0.9, "figures")
    from egosim.analysis.figures import index_figure, triangle_figure

    figures = triangle_figure(result, out / "similarity_triangle") + index_figure(result, out / "invariance_index")
    result["figures"] = [p.name for p in figures]
    lap("figures")
    seconds["total"] = round(time.perf_counter() - clock["start"], 4)
    result["seconds"] = seconds
    tmp = out / "analysis.json.tmp"
    tmp.write_text(json.dumps(result, indent=2, allow_nan=False))
    tmp.replace(out / "analysis.json")
    report(1.0, "done")
    return result


def headline(result: dict[str, Any]) -> dict[str, Any]:
    """The CLI's last stdout line (CONTRACT §9): ρ per pair, p-values, the index at the headline K."""
    at = result["invariance_index"]["at"]
    return {
        "embodiments": result["embodiments"],
        "windows": result["windows"],
        "spearman": result["spearman"],
        "spearman_shuffled": result["spearman_shuffled"],
        "p_values": result["p_values"],
        "invariance_index": {"K": at["K"], "index": at["index"], "chance": result["invariance_index"]["chance"]},
    }


def _index(aligned: Sequence[np.ndarray], pairs, opts: InvarianceOptions):
    accuracies = {}
    means = []
    for a, b in pairs:
        ab, ba = methods.knn_both(aligned[a], aligned[b], opts.neighbours, opts.tolerance_windows)
        accuracies[(a, b)], accuracies[(b, a)] = ab, ba
        means.append(0.5 * (ab + ba))
    return float(min(means)), means, accuracies


def _shuffled_index(pcas, k: int, orders, pairs, opts: InvarianceOptions) -> float:
    """The index at K with every embodiment's windows but the first put in another order, GPA refitted."""
    base = [pcas[0].scores[:, :k]] + [p.scores[order, :k] for p, order in zip(pcas[1:], orders, strict=True)]
    fit = methods.gpa(base, reflection=opts.reflection, max_iter=opts.gpa_iterations, tol=opts.gpa_tolerance)
    return _index(fit.aligned, pairs, opts)[0]


def _index_null(pcas, k: int, pairs, n: int, opts: InvarianceOptions, rng: np.random.Generator) -> np.ndarray:
    """The index at K after shuffling every embodiment's windows but the first (independently), GPA refitted:
    what the index is when the windows do not correspond (GPA's own fit in K dimensions included)."""
    return np.array([_shuffled_index(pcas, k, [methods.permutations(n, 1, rng, opts.shuffle)[0] for _ in pcas[1:]],
                                     pairs, opts) for _ in range(opts.index_permutations)])  # fmt: skip


def _session_warnings(streams: Sequence[ResultStreams], names: Sequence[str]) -> list[str]:
    """The analysis needs one session replayed on each embodiment: their input keypoints must agree."""
    out = []
    first = next(((n, s.fingerprint) for n, s in zip(names, streams, strict=True) if s.fingerprint is not None), None)
    if first is None:
        return ["no /keypoints/input stream: could not check that the folders replay the same session"]
    for name, s in zip(names, streams, strict=True):
        fp = s.fingerprint
        if fp is None or fp.shape != first[1].shape:
            continue
        both = np.isfinite(fp).all(axis=1) & np.isfinite(first[1]).all(axis=1)
        if both.any() and float(np.abs(fp[both] - first[1][both]).max()) > 1e-4:
            out.append(f"{name}'s first input keypoints differ from {first[0]}'s: the folders may hold different "
                       "sessions or frame ranges, and windows are matched by time")  # fmt: skip
    frames = {n: s.report.get("frames") for n, s in zip(names, streams, strict=True)}
    if len({f for f in frames.values() if f is not None}) > 1:
        out.append(f"frame counts differ ({', '.join(f'{n} {f}' for n, f in frames.items())}): the analysis uses "
                   "the time span all of them cover")  # fmt: skip
    return out


def _round(values, digits: int = 6) -> list[float]:
    return [round(float(v), digits) for v in np.asarray(values, dtype=float).ravel()]


def _round_map(values: dict[str, float], digits: int = 6) -> dict[str, float]:
    return {k: round(float(v), digits) for k, v in values.items()}
