"""The synthetic infant session: reproducible, realistic noise, bundled files as documented."""

from __future__ import annotations

from pathlib import Path

import egosim
import numpy as np
import pytest
from egosim.session import load_session
from egosim_mimo.synthetic import synthetic_sessions

SAMPLES = Path(egosim.__file__).parent / "samples"


def test_same_seed_same_session_and_noise_as_documented():
    a_noisy, a_clean = synthetic_sessions(seed=3, n_frames=120)
    b_noisy, _ = synthetic_sessions(seed=3, n_frames=120)
    c_noisy, _ = synthetic_sessions(seed=4, n_frames=120)
    np.testing.assert_array_equal(a_noisy.positions, b_noisy.positions)
    assert not np.allclose(np.nan_to_num(a_noisy.positions), np.nan_to_num(c_noisy.positions))
    err = np.linalg.norm(a_noisy.positions - a_clean.positions, axis=-1) * 1000
    assert 3.0 < np.nanmean(err) < 5.0
    missing = np.isnan(err)
    assert missing.any() and (a_noisy.confidence[missing] == 0).all()
    assert a_noisy.subject.age_months == 4.0 and a_noisy.source_format == "synthetic"
    assert np.isfinite(a_clean.positions).all()
    # supine on the floor: the body lies low, nothing sinks far below z = 0
    assert a_clean.positions[..., 2].min() > -0.02
    assert np.median(a_clean.positions[:, 8, 2]) < 0.08  # MidHip


def test_bundled_sample_files():
    noisy_path, clean_path = SAMPLES / "synthetic_infant.npz", SAMPLES / "synthetic_infant_clean.npz"
    if not noisy_path.exists():
        pytest.skip("bundled samples not generated yet (python -m egosim_mimo.synthetic service/egosim/samples)")
    noisy, clean = load_session(noisy_path), load_session(clean_path)
    assert noisy.n_frames == clean.n_frames == 2900 and noisy.fps == 30.0
    assert noisy.source_format == "synthetic" and noisy.subject.age_months == 4.0
    assert "SYNTHETIC" in noisy.notes[0]
    err = np.linalg.norm(noisy.positions - clean.positions, axis=-1) * 1000
    assert 3.0 < np.nanmean(err) < 5.0
    assert 0.01 < np.isnan(err).mean() < 0.1


@pytest.mark.slow
def test_bundled_sample_is_reproducible_from_its_seed():
    """The seed fixes the noise and the dropout exactly, on any machine. The motion itself is reproduced exactly
    only on a CPU with the same floating-point path: the contact resolution branches on overlaps of a few µm,
    and a last-bit difference (seen: an AVX-512 machine regenerating a sample made elsewhere) sends some stretches
    of frames down another branch. So the poses are compared by how much of the session agrees."""
    noisy_path, clean_path = SAMPLES / "synthetic_infant.npz", SAMPLES / "synthetic_infant_clean.npz"
    if not noisy_path.exists():
        pytest.skip("bundled samples not generated yet (python -m egosim_mimo.synthetic service/egosim/samples)")
    noisy, clean = load_session(noisy_path), load_session(clean_path)
    regenerated, regenerated_clean = synthetic_sessions(seed=noisy.provenance["seed"], n_frames=noisy.n_frames)
    np.testing.assert_array_equal(regenerated.confidence, noisy.confidence)
    np.testing.assert_array_equal(np.isnan(regenerated.positions), np.isnan(noisy.positions))
    np.testing.assert_allclose(
        regenerated.positions - regenerated_clean.positions, noisy.positions - clean.positions, atol=1e-12
    )
    worst = np.nanmax(np.linalg.norm(regenerated_clean.positions - clean.positions, axis=-1), axis=1)
    assert np.mean(worst < 1e-3) > 0.5, f"only {np.mean(worst < 1e-3):.0%} of frames within 1 mm"
    assert np.mean(worst) < 0.01
