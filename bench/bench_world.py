"""What the eyes see (#15 item 2): the fraction of eye images with structure, and the CPU time per image, per
embodiment and world, on the bundled supine sample.

"Has structure" is `egosim.world.image_structure`: at least 1 % of the image's pixels on an edge (the grey level
changes by more than 8 of 255 to the right or lower neighbour). Every image of /vision/left and /vision/right
counts. CPU time per image is `time.process_time` (all threads, so llvmpipe's too) summed over MuJoCo's
`Renderer.update_scene` + `Renderer.render` calls, divided by the images rendered.

    .venv/bin/python bench/bench_world.py --frames 0:300 --embodiments mimo,emfant,pycub --worlds none,nursery \
        --png /tmp/world_png --out docs/benchmarks/world.md
"""

from __future__ import annotations

import argparse
import io
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
from egosim.world import edge_fraction, image_structure

RENDER_CPU = {"s": 0.0, "n": 0}


def _instrument() -> None:
    import mujoco

    cls = mujoco.Renderer
    for name in ("update_scene", "render"):
        original = getattr(cls, name)

        def timed(self, *a, _original=original, _name=name, **k):
            t = time.process_time()
            try:
                return _original(self, *a, **k)
            finally:
                RENDER_CPU["s"] += time.process_time() - t
                RENDER_CPU["n"] += _name == "render"

        setattr(cls, name, timed)


def _images(mcap: Path):
    from egosim.streams import iter_messages
    from PIL import Image

    for topic, t, message in iter_messages(mcap, ["/vision/left", "/vision/right"]):
        yield topic, t, np.asarray(Image.open(io.BytesIO(message["data"])).convert("RGB"))


def run(embodiment: str, world: str, frames: tuple[int, int], png: Path | None) -> dict:
    import egosim

    RENDER_CPU.update(s=0.0, n=0)
    wall = time.perf_counter()
    result = egosim.retarget(egosim.sample_path(), embodiment, frames=frames, modalities=["vision"],
                             options={"world": world})  # fmt: skip
    wall = time.perf_counter() - wall
    flags, fractions = [], []
    for i, (topic, _t, img) in enumerate(_images(result.mcap_path)):
        flags.append(image_structure(img))
        fractions.append(edge_fraction(img))
        frame = i // 2
        if png is not None and frame % 100 == 0:
            from PIL import Image

            png.mkdir(parents=True, exist_ok=True)
            scale = max(1, 256 // img.shape[1])
            Image.fromarray(img).resize((img.shape[1] * scale, img.shape[0] * scale), Image.NEAREST).save(
                png / f"{embodiment}-{world}-{topic.rsplit('/', 1)[1]}-{frames[0] + frame:04d}.png")
    n = len(flags)
    return {"embodiment": embodiment, "world": world, "images": n,
            "structured": float(np.mean(flags)) if n else float("nan"),
            "median_edge_fraction": float(np.median(fractions)) if n else float("nan"),
            "cpu_ms_per_image": 1000 * RENDER_CPU["s"] / max(RENDER_CPU["n"], 1), "wall_s": wall}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", default="0:300", help="START:STOP of the bundled sample (default 0:300)")
    p.add_argument("--embodiments", default="mimo,emfant,pycub")
    p.add_argument("--worlds", default="none,nursery")
    p.add_argument("--png", type=Path, default=None, help="save every 100th frame's eye images here")
    p.add_argument("--out", type=Path, default=None, help="append a Markdown table to this file")
    a = p.parse_args(argv)
    start, stop = (int(v) for v in a.frames.split(":"))
    _instrument()
    rows = []
    for emb in a.embodiments.split(","):
        for world in a.worlds.split(","):
            row = run(emb, world, (start, stop), a.png)
            rows.append(row)
            print(row, flush=True)
    lines = [f"frames {start}:{stop} of synthetic_infant.npz, {time.strftime('%Y-%m-%d')}, load "
             f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores", "",
             "| embodiment | world | images | with structure | median edge fraction | CPU ms / image |",
             "|---|---|---:|---:|---:|---:|"]  # fmt: skip
    for r in rows:
        lines.append(f"| {r['embodiment']} | {r['world']} | {r['images']} | {100 * r['structured']:.1f} % | "
                     f"{r['median_edge_fraction']:.3f} | {r['cpu_ms_per_image']:.2f} |")  # fmt: skip
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out is not None:
        with open(a.out, "a") as fh:
            fh.write("\n" + text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
