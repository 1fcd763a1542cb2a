"""EMFANT on real captures from ../shared (bench/bench_real_data.py's inputs, docs/benchmarks/real-data.md): the fits
the benchmark measured stay that good. Measured 2026-12-18 (first 300 frames, defaults, age 24 months) after the
Neck and shoulder registration, the keypoint-aware body-part separation and the tibial rotation (#11); the bounds
are those values plus about a quarter, and never above #11's 5 mm target on a rigid capture. Before that work:
6.2 / 3.9 / 9.0 / 4.3 mm on the four rigid captures, 19.8 mm on the Pose2Sim TRC."""

from __future__ import annotations

import pytest
from egosim.pipeline import run_retarget
from egosim.testing.real_data import CAPTURES
from egosim.testing.services import unavailable

#: capture -> (position MAE bound mm, orientation MAE bound °, bound on the mean residual above the fit floor mm);
#: measured 4.03/0.63/3.99, 1.52/0.18/1.31, 3.00/0.24/2.45, 3.35/0.42/2.15, 18.4/1.39/5.1
BOUNDS = {
    "bvh-mocapbank": (5.0, 0.8, 5.0),
    "bvh-meredith-walk": (2.0, 0.25, 1.7),
    "bvh-freebvh": (3.8, 0.35, 3.1),
    "c3d-qualisys": (4.2, 0.55, 2.7),
    "pose2sim-trc": (23.0, 1.75, 6.5),
}
BY_NAME = {c.name: c for c in CAPTURES}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(BOUNDS))
def test_emfant_fits_real_captures_as_measured(name, tmp_path):
    capture = BY_NAME[name]
    if not capture.available():
        unavailable(f"{capture.path} not found under ../shared/data (set EGOSIM_SHARED)")
    session = capture.load().slice(0, 300)
    report = run_retarget(session, "emfant", tmp_path, modalities=["proprioception"], age_months=24.0)
    position, orientation, above_floor = BOUNDS[name]
    assert report["mae_position_mm"] < position, report["per_keypoint_mae_mm"]
    assert report["mae_orientation_deg"] < orientation
    assert report["fit_floor"]["above_floor_mm"] < above_floor
