"""MIMo on real captures from ../shared (bench/bench_real_data.py's inputs, docs/benchmarks/real-data.md): the
fits that the benchmark measured stay that good. The bounds are the measured values of 2026-12-17 plus about a
quarter; they guard against regressions on data that no one here generated, and are deliberately not the
issue's targets (which these fits do not meet yet: rigid captures 4–10 mm against ≤ 3 mm, feet worst)."""

from __future__ import annotations

import pytest
from egosim.pipeline import run_retarget
from egosim.testing.real_data import CAPTURES

#: capture -> (position MAE bound mm, orientation MAE bound °), measured 4.2/0.91, 7.9/1.00, 10.4/0.66, 14.3/1.28,
#: 23.5/1.78 (first 300 frames, defaults)
BOUNDS = {
    "bvh-mocapbank": (5.5, 1.2),
    "bvh-meredith-walk": (10.0, 1.3),
    "bvh-freebvh": (13.0, 0.9),
    "c3d-qualisys": (18.0, 1.6),
    "pose2sim-trc": (29.0, 2.2),
}
BY_NAME = {c.name: c for c in CAPTURES}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(BOUNDS))
def test_mimo_fits_real_captures_as_measured(name, tmp_path):
    capture = BY_NAME[name]
    if not capture.available():
        pytest.skip(f"{capture.path} not found under ../shared/data (set EGOSIM_SHARED)")
    session = capture.load().slice(0, 300)
    report = run_retarget(session, "mimo", tmp_path, modalities=["proprioception"], age_months=24.0)
    position, orientation = BOUNDS[name]
    assert report["mae_position_mm"] < position, report["per_keypoint_mae_mm"]
    assert report["mae_orientation_deg"] < orientation
