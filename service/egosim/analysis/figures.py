"""The invariance analysis's figures, as a reader of the seed paper would recognise them: the similarity triangle
(embodiments as vertices, each edge its Spearman ρ with the shuffled baseline and p-value) and the invariance
index against the latent dimension K with the chance level. PNG for reading, SVG for papers; matplotlib Agg."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out_stem: Path) -> list[Path]:
    out_stem.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for suffix in (".png", ".svg"):
        path = out_stem.with_suffix(suffix)
        fig.savefig(path, dpi=120, metadata={"Date": None} if suffix == ".svg" else None)
        written.append(path)
    return written


def _p_text(p: float, permutations: int) -> str:
    floor = 1.0 / (permutations + 1)
    return f"p = {p:.2g} (smallest)" if p <= floor + 1e-12 else f"p = {p:.2g}"


def triangle_figure(result: dict[str, Any], out_stem: Path) -> list[Path]:
    plt = _pyplot()
    names = result["embodiments"]
    m = len(names)
    if m == 2:
        xy = [(-1.0, 0.0), (1.0, 0.0)]
    else:
        xy = [(math.cos(math.pi / 2 + 2 * math.pi * i / m), math.sin(math.pi / 2 + 2 * math.pi * i / m)) for i in range(m)]
    fig, ax = plt.subplots(figsize=(6.4, 5.6), constrained_layout=True)
    cmap = plt.get_cmap("viridis")
    for i in range(m):
        for j in range(i + 1, m):
            key = f"{names[i]}|{names[j]}"
            rho = result["spearman"][key]
            (x0, y0), (x1, y1) = xy[i], xy[j]
            ax.plot([x0, x1], [y0, y1], color=cmap(max(0.0, min(1.0, rho))), lw=2 + 8 * max(rho, 0.0),
                    solid_capstyle="round", zorder=1)  # fmt: skip
            text = (f"ρ = {rho:.2f}\nshuffled {result['spearman_shuffled'][key]:.2f}\n"
                    f"{_p_text(result['p_values'][key], result['permutations'])}")  # fmt: skip
            ax.text((x0 + x1) / 2, (y0 + y1) / 2, text, ha="center", va="center", fontsize=9,
                    bbox={"boxstyle": "round", "fc": "white", "ec": "0.7"}, zorder=3)  # fmt: skip
    for (x, y), name in zip(xy, names, strict=True):
        ax.scatter([x], [y], s=400, color="0.15", zorder=2)
        below = y < 0 or m == 2
        ax.text(x, y + (-0.17 if below else 0.17), name, ha="center", va="top" if below else "bottom", fontsize=11,
                fontweight="bold", zorder=4)  # fmt: skip
    ax.set_xlim(-1.5, 1.5)
    ax.set_ylim(-1.0 if m > 2 else -0.6, 1.4 if m > 2 else 0.6)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(f"Cross-embodiment similarity (K = {result['K']}, {result['windows']} windows, "
                 f"{result['permutations']} shuffles)", fontsize=10)  # fmt: skip
    written = _save(fig, out_stem)
    plt.close(fig)
    return written


def index_figure(result: dict[str, Any], out_stem: Path) -> list[Path]:
    plt = _pyplot()
    curve = result["invariance_index"]
    ks, index, chance = curve["K"], curve["index"], curve["chance"]
    fig, ax = plt.subplots(figsize=(6.4, 4.0), constrained_layout=True)
    for key, values in curve["by_pair"].items():
        ax.plot(ks, [100 * v for v in values], lw=1, alpha=0.6, label=key.replace("|", " ↔ "))
    ax.plot(ks, [100 * v for v in index], color="black", lw=2.2, label="invariance index (min over pairs)")
    if curve.get("shuffled"):
        ax.plot(ks, [100 * v for v in curve["shuffled"]], color="0.4", ls=":", lw=1.4,
                label=f"shuffled windows, GPA refitted ({curve['shuffled_count']} shuffles)")  # fmt: skip
    ax.axhline(100 * chance, color="0.4", ls="--", lw=1.2, label=f"chance ({100 * chance:.1f} %)")
    at = curve["at"]
    ax.scatter([at["K"]], [100 * at["index"]], color="black", zorder=3)
    ax.annotate(f"{100 * at['index']:.1f} % at K = {at['K']}", (at["K"], 100 * at["index"]), textcoords="offset points",
                xytext=(10, -16), fontsize=9, bbox={"boxstyle": "round", "fc": "white", "ec": "0.8"})  # fmt: skip
    ax.set_xlabel("latent dimensions K")
    ax.set_ylabel(f"kNN transfer accuracy (%), k = {result['knn']['k']}")
    ax.set_xlim(0.5, max(ks) + 0.5)
    ax.set_ylim(0, max(5.0, min(100.0, 1.15 * 100 * max(max(index), max(max(v) for v in curve["by_pair"].values()), chance))))
    ax.grid(alpha=0.3)
    ax.legend(frameon=False, fontsize=8, loc="best")
    ax.set_title("Invariance index against latent dimension", fontsize=10)
    written = _save(fig, out_stem)
    plt.close(fig)
    return written
