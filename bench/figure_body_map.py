"""Draw MIMo's body map (docs/figures/mimo-body-map.png): every touch sensor of the rest-pose model, coloured by
the canonical location its body map gives it, front and back views. Run: python bench/figure_body_map.py"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import mujoco
import numpy as np
from egosim.bodymap import region_of, split_location
from egosim.calibration import BodyCalibration
from egosim_mimo.bodymap import mimo_body_map
from egosim_mimo.model import build_model
from egosim_mimo.touch import TouchSensors

OUT = Path(__file__).resolve().parents[1] / "docs" / "figures" / "mimo-body-map.png"


def main() -> None:
    body = build_model(BodyCalibration.for_age(6))
    m = body.compile()
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    body_map = mimo_body_map(m)
    sensors = TouchSensors(m, body.touch_spacing, 1.0)
    world, labels = [], []
    for b, bs in sensors.bodies.items():
        rot = d.xmat[b].reshape(3, 3)
        for p in bs.points:
            world.append(d.xpos[b] + rot @ p)
            labels.append(body_map.locate(bs.name, p))
    world = np.array(world)
    numbers = sorted({split_location(x)[0] for x in labels if x}, key=lambda n: (len(n), n))
    colours = {n: plt.cm.tab20(i % 20) for i, n in enumerate(numbers)}
    fig, axes = plt.subplots(1, 2, figsize=(9, 7), constrained_layout=True)
    for ax, (title, facing) in zip(axes, (("front", 1.0), ("back", -1.0)), strict=True):
        keep = np.array([(p[0] * facing) > -0.004 for p in world])
        order = np.argsort(world[keep, 0] * facing)
        pts = world[keep][order]
        labs = [labels[i] for i in np.flatnonzero(keep)[order]]
        ax.scatter(pts[:, 1] * facing, pts[:, 2], s=4,
                   c=[colours[split_location(x)[0]] if x else (0.8, 0.8, 0.8, 1) for x in labs])  # fmt: skip
        for loc in sorted({x for x in labs if x}):
            where = pts[[x == loc for x in labs]]
            ax.text(where[:, 1].mean() * facing, where[:, 2].mean(), loc, fontsize=7, ha="center", va="center",
                    bbox={"boxstyle": "round,pad=0.1", "fc": "white", "alpha": 0.7, "lw": 0})  # fmt: skip
        ax.set_title(f"{title} (infant's left on the {'right' if facing > 0 else 'left'})")
        ax.set_aspect("equal")
        ax.axis("off")
    fig.suptitle("MIMo body map: touch sensors by TinyTouch location (regions: "
                 + ", ".join(sorted({region_of(x) for x in labels if x})) + ")", fontsize=9)  # fmt: skip
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=110)
    print(OUT)


if __name__ == "__main__":
    main()
