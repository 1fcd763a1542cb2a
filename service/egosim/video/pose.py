"""A video -> a 2D session (one camera): decode (`egosim.video.decode`), run a pose-estimator plugin on every
frame, keep the container's presentation times.

`estimate_video(path, estimator="mediapipe")` returns a `Session2D` with one camera (named after the file),
BODY_25 pixels (NaN where not seen), confidence, and `timestamps` (1, T): each frame's presentation time in
seconds as the container gives it (not i / fps). `fps` is the stream's nominal rate (or, without one, the median
frame interval). A video in which nobody is detected is refused (InputError, exit 2).
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from egosim.errors import InputError, PluginError
from egosim.keypoints import BODY_25
from egosim.session import Session2D, file_sha256
from egosim.video import registry
from egosim.video.decode import VideoReader

log = logging.getLogger("egosim.video")


def estimate_video(
    path: str | os.PathLike[str],
    estimator: str = registry.DEFAULT_ESTIMATOR,
    options: Mapping[str, Any] | None = None,
    *,
    camera_name: str | None = None,
    max_frames: int | None = None,
    progress: Callable[[float, str], None] | None = None,
) -> Session2D:
    """Pose estimation on every frame of one video -> a one-camera Session2D (see the module docstring)."""
    p = Path(path)
    cls = registry.load(estimator)
    name = camera_name or p.stem
    pixels, conf, times = [], [], []
    timings = {"decode_s": 0.0, "estimate_s": 0.0, "decode_cpu_s": 0.0, "estimate_cpu_s": 0.0}
    with VideoReader(p) as video:
        info = video.info
        expected = info.frames or (round(info.duration_s * info.fps) if info.duration_s and info.fps else None)
        quiet = native_output_captured()
        quiet.__enter__()  # what model libraries print (TensorFlow Lite, glog) stays out of stderr; Python's doesn't
        try:
            model = cls(options)
        except BaseException:
            quiet.__exit__(None, None, None)
            raise
        try:
            frames = video.frames(max_frames)
            while True:
                w0, c0 = time.perf_counter(), time.process_time()
                item = next(frames, None)
                w1, c1 = time.perf_counter(), time.process_time()
                timings["decode_s"] += w1 - w0
                timings["decode_cpu_s"] += c1 - c0
                if item is None:
                    break
                rgb, t = item
                found = model.process(rgb, t)
                timings["estimate_s"] += time.perf_counter() - w1
                timings["estimate_cpu_s"] += time.process_time() - c1
                if found is None:
                    pixels.append(np.full((len(BODY_25), 2), np.nan))
                    conf.append(np.zeros(len(BODY_25)))
                else:
                    px = np.asarray(found.pixels, dtype=np.float64)
                    cf = np.asarray(found.confidence, dtype=np.float64)
                    if px.shape != (len(BODY_25), 2) or cf.shape != (len(BODY_25),):
                        raise PluginError(f"pose estimator {estimator!r} returned shapes {px.shape}, {cf.shape}; "
                                         f"expected ({len(BODY_25)}, 2) and ({len(BODY_25)},)")  # fmt: skip
                    pixels.append(px)
                    conf.append(np.clip(np.nan_to_num(cf), 0.0, 1.0))
                times.append(t)
                if progress is not None and expected:
                    progress(min(1.0, len(times) / expected), f"{name}: frame {len(times)}")
        finally:
            try:
                model.close()
            finally:
                quiet.__exit__(None, None, None)
    n = len(times)
    if n == 0:
        raise InputError(f"{p.name}: no frame could be decoded from its video stream; check that the file plays "
                         "(e.g. ffprobe), or re-encode it (H.264 in MP4)")  # fmt: skip
    px = np.stack(pixels)[None]
    cf = np.stack(conf)[None].astype(np.float32)
    seen = np.isfinite(px).all(axis=-1) & (cf > 0)
    detected = int(seen.any(axis=-1).sum())
    if detected == 0:
        raise InputError(f"{p.name}: no person detected in any of its {n} frames by pose estimator {estimator!r}; "
                         "check that the video shows a person (whole body, not too small)")  # fmt: skip
    ts = np.asarray(times, dtype=np.float64)
    fps = info.fps
    notes = []
    if n > 1:
        steps = np.diff(ts)
        median_step = float(np.median(steps))
        if not fps or fps <= 0:
            fps = 1.0 / median_step
            notes.append(f"{p.name}: no nominal frame rate; {fps:.3f} fps from the median frame interval")
        if np.any(np.abs(steps - median_step) > 0.25 * median_step):
            notes.append(f"{p.name}: variable frame intervals ({steps.min() * 1000:.1f}-{steps.max() * 1000:.1f} ms); "
                         "the presentation times are kept")  # fmt: skip
    elif not fps or fps <= 0:
        fps = 30.0
        notes.append(f"{p.name}: one frame and no nominal frame rate; 30 fps assumed")
    if info.rotation:
        notes.append(f"{p.name}: rotation metadata {info.rotation}° applied (frames turned upright)")
    notes.append(f"{p.name}: person detected in {detected} of {n} frames ({estimator})")
    manifest = registry.get(estimator).manifest
    provenance = {
        "video": str(p),
        "video_sha256": file_sha256(p),
        "video_info": info.to_dict(),
        "estimator": {"name": estimator, "version": manifest.version if manifest else "?",
                      "options": dict(model.options)},  # fmt: skip
        "detected_frames": detected,
        "timings": {k: round(v, 4) for k, v in timings.items()},
    }
    return Session2D(pixels=px, confidence=cf, fps=float(fps), camera_names=(name,), names=BODY_25,
                     source_format=f"video:{estimator}", provenance=provenance, notes=notes,
                     timestamps=ts[None])  # fmt: skip


@contextlib.contextmanager
def native_output_captured():
    """File descriptor 2 into a temporary file (native libraries write there, past Python), while Python's own
    `sys.stderr` (progress bars, warnings) keeps writing to the real stderr. What was captured goes to the debug log."""
    try:
        saved = os.dup(2)
    except OSError:
        yield
        return
    python_stderr = sys.stderr
    with tempfile.TemporaryFile() as sink:
        python_stderr.flush()
        real = open(saved, "w", closefd=False, buffering=1, encoding="utf-8", errors="replace")
        sys.stderr = real
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            real.flush()
            sys.stderr = python_stderr
            real.close()
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode("utf-8", "replace").strip()
            if text:
                log.debug("pose estimator printed: %s", text[:2000])


def summary(session: Session2D) -> dict[str, Any]:
    """The one-line JSON of `egosim pose`."""
    prov = session.provenance
    timings = prov.get("timings", {})
    n = session.n_frames
    info = prov.get("video_info", {})
    return session.summary() | {
        "detected_frames": prov.get("detected_frames"),
        "estimator": prov.get("estimator", {}).get("name"),
        "codec": info.get("codec"),
        "width": info.get("width"),
        "height": info.get("height"),
        "rotation": info.get("rotation"),
        "first_time_s": round(float(session.timestamps[0, 0]), 6) if session.timestamps is not None else None,
        "ms_per_frame": round(1000 * (timings.get("decode_s", 0) + timings.get("estimate_s", 0)) / max(n, 1), 2),
        "cpu_ms_per_frame": round(1000 * (timings.get("decode_cpu_s", 0) + timings.get("estimate_cpu_s", 0))
                                  / max(n, 1), 2),  # fmt: skip
    }
