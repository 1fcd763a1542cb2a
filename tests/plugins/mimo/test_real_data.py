"""MIMo on real captures from ../shared (bench/bench_real_data.py's inputs, docs/benchmarks/real-data.md): the
fits that the benchmark measured stay that good. The bounds are the measured values of 2026-12-17 (after the
noise-cutoff smoothing, the measured feet and the extended joint set) plus a quarter or more; they guard against regressions on data that
no one here generated; the issue's targets (≤ 3 mm on rigid captures) are met by the first four."""

from __future__ import annotations

import pytest
from egosim.testing.real_data import CAPTURES, assert_fits_as_measured
from egosim.testing.services import unavailable

#: capture -> (position MAE bound mm, orientation MAE bound °, bound on the mean residual above the fit floor
#: mm); measured 2.4/0.70/2.4, 0.5/0.06/0.3, 1.9/0.11/1.5, 2.7/0.39/1.5, 18.7/1.33/5.5 (first 300 frames,
#: defaults)
BOUNDS = {
    "bvh-mocapbank": (3.0, 0.9, 3.0),
    "bvh-meredith-walk": (1.0, 0.15, 0.8),
    "bvh-freebvh": (2.8, 0.25, 2.3),
    "c3d-qualisys": (3.4, 0.5, 2.0),
    "pose2sim-trc": (23.5, 1.7, 7.0),
}
BY_NAME = {c.name: c for c in CAPTURES}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(BOUNDS))
def test_mimo_fits_real_captures_as_measured(name, tmp_path):
    assert_fits_as_measured(name, "mimo", BOUNDS[name], tmp_path)


#: capture -> worst single-frame MAE bound (mm); measured over these 12 frames: worst 4.6 and 2.9 mm (medians
#: 1.7 and 2.3). Calibrating a single frame from the age tables gave 184–280 mm, pulling its bones towards
#: typical proportions 15.9–31.5 mm, leaving the Neck offset unmeasured in one frame 6.6 / 7.7 mm medians.
SINGLE_FRAME_BOUNDS = {"bvh-mocapbank": 5.8, "c3d-qualisys": 3.7}


#: The 13 keypoints of a COCO-style pose without eyes and ears (no MidHip, Neck or feet), as single-frame infant
#: pose datasets give them; on c3d-qualisys' 12 frames measured worst 2.9 mm, median 2.2 (14.9 mm median before the
#: calibration measured the trunk between the hip and shoulder midpoints).
THIRTEEN = ("Nose", "RShoulder", "LShoulder", "RElbow", "LElbow", "RWrist", "LWrist", "RHip", "LHip", "RKnee", "LKnee",
            "RAnkle", "LAnkle")  # fmt: skip
SINGLE_FRAME_BOUNDS_13 = {"c3d-qualisys": 3.7}


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "keep"),
    [(n, None) for n in SINGLE_FRAME_BOUNDS] + [(n, THIRTEEN) for n in SINGLE_FRAME_BOUNDS_13],
    ids=[*SINGLE_FRAME_BOUNDS, *(f"{n}-13-keypoints" for n in SINGLE_FRAME_BOUNDS_13)],
)
def test_mimo_fits_single_real_frames_calibrated_from_themselves(name, keep):
    """A one-frame session (a photo, one 3D pose) is calibrated from that frame and fitted from a cold start."""
    import numpy as np
    from egosim.calibration import calibrate
    from egosim.plugin import Motion
    from egosim_mimo.runtime import MimoEmbodiment

    capture = BY_NAME[name]
    if not capture.available():
        unavailable(f"{capture.path} not found under ../shared/data (set EGOSIM_SHARED)")
    session = capture.load()
    errors = []
    for t in np.linspace(0, min(session.n_frames, 300) - 1, 12).astype(int):
        frame = session.slice(int(t), int(t) + 1)
        if keep is not None:  # the other keypoints were never detected
            frame.positions, frame.confidence = frame.positions.copy(), frame.confidence.copy()
            gone = [i for i, n in enumerate(frame.names) if n not in keep]
            frame.positions[:, gone], frame.confidence[:, gone] = np.nan, 0.0
        motion = Motion(frame.positions, frame.confidence, frame.timestamps, frame.fps, tuple(frame.names))
        fitted = MimoEmbodiment(calibrate(frame, 24.0), {}).retarget(motion).keypoints[0]
        ok = frame.valid()[0]
        errors.append(np.linalg.norm(fitted[ok] - frame.positions[0, ok], axis=-1).mean() * 1000)
    bound = SINGLE_FRAME_BOUNDS[name] if keep is None else SINGLE_FRAME_BOUNDS_13[name]
    assert max(errors) < bound, np.round(errors, 1)
