"""The synthetic infant session: reproducible, realistic noise, bundled files as documented."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import egosim
import numpy as np
import pytest
from egosim.session import load_session
from egosim.testing.services import unavailable
from egosim_mimo.synthetic import REPRODUCIBLE_M, raw_motion, repaired_motion, synthetic_sessions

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
        unavailable("bundled samples not generated yet (python -m egosim_mimo.synthetic service/egosim/samples)")
    noisy, clean = load_session(noisy_path), load_session(clean_path)
    assert noisy.n_frames == clean.n_frames == 2900 and noisy.fps == 30.0
    assert noisy.source_format == "synthetic" and noisy.subject.age_months == 4.0
    assert "SYNTHETIC" in noisy.notes[0]
    err = np.linalg.norm(noisy.positions - clean.positions, axis=-1) * 1000
    assert 3.0 < np.nanmean(err) < 5.0
    assert 0.01 < np.isnan(err).mean() < 0.1


@pytest.mark.slow
def test_bundled_sample_is_reproducible_from_its_seed():
    """The seed fixes the noise and the dropout exactly, and the motion within REPRODUCIBLE_M on every keypoint of
    every frame, on any CPU (the generator is continuous in its floating-point inputs: see the next tests)."""
    noisy_path, clean_path = SAMPLES / "synthetic_infant.npz", SAMPLES / "synthetic_infant_clean.npz"
    if not noisy_path.exists():
        unavailable("bundled samples not generated yet (python -m egosim_mimo.synthetic service/egosim/samples)")
    noisy, clean = load_session(noisy_path), load_session(clean_path)
    regenerated, regenerated_clean = synthetic_sessions(seed=noisy.provenance["seed"], n_frames=noisy.n_frames)
    np.testing.assert_array_equal(regenerated.confidence, noisy.confidence)
    np.testing.assert_array_equal(np.isnan(regenerated.positions), np.isnan(noisy.positions))
    np.testing.assert_allclose(
        regenerated.positions - regenerated_clean.positions, noisy.positions - clean.positions, atol=1e-12
    )
    worst = np.linalg.norm(regenerated_clean.positions - clean.positions, axis=-1).max(axis=1)
    assert (worst < REPRODUCIBLE_M).all(), (
        f"{(worst >= REPRODUCIBLE_M).sum()} frames differ by more than {REPRODUCIBLE_M * 1e6:.0f} µm "
        f"(worst {worst.max() * 1e6:.3f} µm at frame {worst.argmax()})"
    )


#: Long enough for the self-contact repair to matter: hands on thighs, arms against the head, wedged limbs.
PATH_FRAMES = 600


def _repaired(perturbation: float = 0.0) -> np.ndarray:
    ik, q, roots, _ = raw_motion(0, PATH_FRAMES, 30.0, 4.0)
    q = q + perturbation * np.random.default_rng(7).standard_normal(q.shape)
    return repaired_motion(ik, q, roots, 30.0)[0]


@pytest.mark.slow
def test_motion_is_continuous_in_its_input():
    """Noise 10⁶ times larger than a last-bit difference in every raw joint angle moves no keypoint by more than
    REPRODUCIBLE_M: the floor and self-contact repairs have no branch that a tie in the last bit decides (the
    earlier resolver moved limbs by up to 0.6 rad under 1e-13 rad)."""
    worst = np.linalg.norm(_repaired(1e-10) - _repaired(), axis=-1).max()
    assert worst < REPRODUCIBLE_M, f"{worst * 1e6:.3f} µm"


@pytest.mark.slow
@pytest.mark.parametrize(
    "cpu_path",
    [{"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4"}, {"OPENBLAS_CORETYPE": "Prescott"}],
    ids=["numpy-without-avx2", "openblas-sse3-kernels"],
)
def test_motion_does_not_depend_on_the_floating_point_path(tmp_path, cpu_path):
    """Another CPU in miniature: numpy's SIMD kernels (its AVX2/AVX-512 transcendentals round differently) and
    OpenBLAS's kernels (solves sum in another order) switched to older ones in a fresh interpreter."""
    out = tmp_path / "keypoints.npy"
    script = (
        "import sys, numpy as np\n"
        "from egosim_mimo.synthetic import raw_motion, repaired_motion\n"
        f"ik, q, roots, _ = raw_motion(0, {PATH_FRAMES}, 30.0, 4.0)\n"
        "np.save(sys.argv[1], repaired_motion(ik, q, roots, 30.0)[0])\n"
    )
    subprocess.run([sys.executable, "-c", script, str(out)], env={**os.environ, **cpu_path}, check=True)
    worst = np.linalg.norm(np.load(out) - _repaired(), axis=-1).max()
    assert worst < REPRODUCIBLE_M, f"{worst * 1e6:.3f} µm"
