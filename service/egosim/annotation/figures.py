"""Figures like the seed paper's: per hand, the share of touches in each region, simulated next to manual
(PNG for reading, SVG for papers). matplotlib with the Agg backend: no display needed."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from egosim.bodymap import HANDS, REGIONS

HAND_TITLES = {"LH": "left hand", "RH": "right hand"}


def distribution_figure(
    series: Mapping[str, Mapping[str, Mapping[str, float]]], out_stem: Path, title: str = "Self-touch by region"
) -> list[Path]:
    """`series`: label (e.g. "simulated (mimo)", "manual") → hand → region → fraction. Writes stem.png/.svg."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    labels = list(series)
    width = 0.8 / max(1, len(labels))
    fig, axes = plt.subplots(1, len(HANDS), figsize=(10, 3.6), sharey=True, constrained_layout=True)
    for ax, hand in zip(axes, HANDS, strict=True):
        for k, label in enumerate(labels):
            values = [100.0 * series[label].get(hand, {}).get(r, 0.0) for r in REGIONS]
            xs = [i + (k - (len(labels) - 1) / 2) * width for i in range(len(REGIONS))]
            ax.bar(xs, values, width=width, label=label)
        ax.set_xticks(range(len(REGIONS)), [r.replace("_", " ") for r in REGIONS], rotation=30, ha="right")
        ax.set_title(HAND_TITLES[hand])
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("touches (%)")
    axes[-1].legend(frameon=False)
    fig.suptitle(title)
    out_stem.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for suffix in (".png", ".svg"):
        path = out_stem.with_suffix(suffix)
        fig.savefig(path, dpi=120)
        written.append(path)
    plt.close(fig)
    return written
