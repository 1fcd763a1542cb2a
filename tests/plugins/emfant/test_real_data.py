"""EMFANT on real captures from ../shared (bench/bench_real_data.py's inputs, docs/benchmarks/real-data.md): the fits
the benchmark measured stay that good. Measured 2026-12-18 (first 300 frames, defaults, age 24 months) after the
Neck and shoulder registration, the keypoint-aware body-part separation, the tibial rotation and the ankle
inversion (#11); the bounds
are those values plus about a quarter, and never above #11's 5 mm target on a rigid capture. Before that work:
6.2 / 3.9 / 9.0 / 4.3 mm on the four rigid captures, 19.8 mm on the Pose2Sim TRC."""

from __future__ import annotations

import pytest
from egosim.pipeline import run_retarget
from egosim.testing.real_data import CAPTURES, assert_fits_as_measured
from egosim.testing.services import unavailable

#: capture -> (position MAE bound mm, orientation MAE bound °, bound on the mean residual above the fit floor mm);
#: measured 4.03/0.63/3.99, 1.50/0.18/1.29, 2.77/0.23/2.22, 2.90/0.38/1.71, 18.3/1.39/5.0
BOUNDS = {
    "bvh-mocapbank": (5.0, 0.8, 5.0),
    "bvh-meredith-walk": (2.0, 0.25, 1.7),
    "bvh-freebvh": (3.5, 0.3, 2.8),
    "c3d-qualisys": (3.6, 0.5, 2.2),
    "pose2sim-trc": (23.0, 1.75, 6.5),
}
BY_NAME = {c.name: c for c in CAPTURES}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(BOUNDS))
def test_emfant_fits_real_captures_as_measured(name, tmp_path):
    assert_fits_as_measured(name, "emfant", BOUNDS[name], tmp_path)


@pytest.mark.slow
def test_jitter_added_to_a_real_capture_goes_to_the_fit_floor(tmp_path):
    """The fit floor tells the data's noise from the model's limits: white noise of 6 mm per coordinate on
    c3d-qualisys (mean 9.6 mm per keypoint) raised EMFANT's residual 3.4 -> 10.4 mm and its floor 1.2 -> 9.4 mm,
    and the residual above the floor did not grow (2.2 -> 0.9 mm; docs/benchmarks/real-data.md)."""
    import numpy as np

    capture = BY_NAME["c3d-qualisys"]
    if not capture.available():
        unavailable(f"{capture.path} not found under ../shared/data (set EGOSIM_SHARED)")
    clean = capture.load().slice(0, 300)
    noisy = clean.slice(0, clean.n_frames)
    noisy.positions = clean.positions + np.random.default_rng(0).normal(0.0, 0.006, clean.positions.shape)
    floors = {}
    for name, session in (("clean", clean), ("noisy", noisy)):
        report = run_retarget(session, "emfant", tmp_path / name, modalities=["proprioception"], age_months=24.0)
        floors[name] = report["fit_floor"]
    assert floors["noisy"]["floor_mm"] > floors["clean"]["floor_mm"] + 6.0
    assert floors["noisy"]["above_floor_mm"] < floors["clean"]["above_floor_mm"] + 0.5
