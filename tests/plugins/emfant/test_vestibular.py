"""The vestibular stream (#22): keypoint noise must not read as head acceleration, real acceleration must.

The filter sits where the noise enters, in the IK reference (`smoothing_hz: "auto"`, the session's
noise cutoff from `egosim.spectrum`): the tracked body never makes the jitter, so every stream (vestibular,
proprioception, touch forces) is rid of it at once and nothing downstream needs its own smoother.
"""

from __future__ import annotations

import numpy as np
from egosim.calibration import BodyCalibration
from egosim.plausibility import GRAVITY
from egosim.plugin import Motion
from egosim.spectrum import noise_cutoff_hz
from egosim_emfant.demo_motion import posed_session
from egosim_emfant.embodiment import EmfantEmbodiment

#: The bundled sample's frames the `bundled_sample_report` fixture (conftest.py) runs.
SAMPLE_FRAMES = (0, 150)
#: A carer bouncing the infant: 2 cm up and down at 1.5 Hz, a peak acceleration of 1.78 m/s².
BOUNCE_M, BOUNCE_HZ = 0.02, 1.5
POSE = {"r_shoulder_abduction": 60, "r_elbow_flexion": 40, "l_shoulder_abduction": 45, "l_elbow_flexion": 20}


class ImuSink:
    def __init__(self) -> None:
        self.acc: list[list[float]] = []

    def write_transforms(self, *args): ...
    def write_image(self, *args): ...
    def write_joint_states(self, *args, **kwargs): ...

    def write_json(self, topic, log_time_ns, message, schema_name=None):
        if topic == "/vestibular/imu":
            self.acc.append(message["linear_acceleration"])


def test_at_rest_the_noisy_sample_reads_gravity(bundled_sample_report):
    """CONTRACT §13: median | |a| − g | over the still frames of the bundled noisy sample within 1 m/s²."""
    assert bundled_sample_report["frames"] == SAMPLE_FRAMES[1] - SAMPLE_FRAMES[0]
    assert bundled_sample_report["plausibility"]["rest_acceleration_error_ms2"] <= 1.0


def test_without_the_reference_lowpass_the_noise_reaches_the_vestibular_stream(tmp_path):
    from importlib import resources

    from egosim.pipeline import run_retarget
    from egosim.session import load_session

    session = load_session(resources.files("egosim.samples") / "synthetic_infant.npz")
    report = run_retarget(session, "emfant", tmp_path, modalities=["vestibular"], frames=SAMPLE_FRAMES,
                          options={"smoothing_hz": 0, "skin_sensors": 0, "muscles": False,
                                   "root_assist": "contact"})  # as the bundled_sample_report fixture  # fmt: skip
    assert report["plausibility"]["rest_acceleration_error_ms2"] > 1.0  # what the filter is for


def test_a_real_head_acceleration_passes_the_filter():
    """Noisy keypoints of a body bounced vertically: the noise cutoff lies above the bounce, so the accelerometer
    reads |a| = g + the bounce's acceleration, −A ω² sin(ω t), at its full amplitude."""
    fps, n = 30.0, 90
    session = posed_session(BodyCalibration.for_age(6.0), POSE, POSE, n_frames=n)
    t = np.arange(n) / fps
    omega = 2 * np.pi * BOUNCE_HZ
    rng = np.random.default_rng(0)
    session.positions[..., 2] += BOUNCE_M * np.sin(omega * t)[:, None]
    session.positions += rng.normal(0.0, 0.0022, session.positions.shape)  # the sample's jitter
    cutoff = noise_cutoff_hz(session.positions, session.confidence > 0, fps).cutoff_hz
    assert cutoff is not None and cutoff > BOUNCE_HZ  # the motion stands out of the noise up to there
    # held by the carer: the helper is the hand that bounces it; no floor within reach
    body = EmfantEmbodiment(BodyCalibration.for_age(6.0), {"root_assist": "residual", "floor_height_m": -1.0,
                                                           "skin_sensors": 0, "muscles": False})  # fmt: skip
    r = body.retarget(Motion(session.positions, session.confidence, session.timestamps, fps, session.names))
    sink = ImuSink()
    body.replay(r, ["vestibular"], sink)
    times = r.state["recording"].out_times
    excess = np.linalg.norm(np.array(sink.acc), axis=1) - GRAVITY
    window = (times > 0.5) & (times < times[-1] - 0.5)  # away from the spline's and the filter's ends
    basis = np.column_stack([np.sin(omega * times), np.cos(omega * times), np.ones_like(times)])[window]
    (sin_c, cos_c, _), *_ = np.linalg.lstsq(basis, excess[window], rcond=None)
    expected = BOUNCE_M * omega**2
    assert 0.75 * expected <= np.hypot(sin_c, cos_c) <= 1.25 * expected
    assert sin_c < -0.7 * expected  # in phase with −A ω² sin(ω t): up at the bottom of the bounce


def test_the_stream_reads_the_mean_acceleration_of_each_interval():
    """Contact ringing at the stream's Nyquist (15 Hz at 30 Hz) is the mean of nothing; a 1 Hz motion passes.
    The instantaneous sensor sampled every 33 ms would alias the ringing into jolts of its full amplitude."""
    from egosim_emfant.model import build_model
    from egosim_emfant.streams import interval_specific_force
    from egosim_emfant.tracking import Recording

    m = build_model(BodyCalibration.for_age(6.0), muscles=False).model
    fps = 30.0
    t = np.arange(60) / fps
    # 1 mm of ringing at 15 Hz is 8.9 m/s² of instantaneous acceleration; the interval mean's gain is
    # sin(ωΔ)/(ωΔ) for samples Δ apart: 0 at 15 Hz, 0.998 at 1 Hz
    for hz, amplitude in ((15.0, 0.001), (1.0, 0.02)):
        gain = np.sinc(2 * hz / fps)
        omega = 2 * np.pi * hz
        rec = Recording.allocate(len(t), t, m.nq, m.nv, m.ntendon, 0)
        rec.qpos[:] = m.qpos0
        rec.qpos[:, 2] = amplitude * np.sin(omega * t)  # the whole body moves up and down, upright
        rec.qvel[:, 2] = amplitude * omega * np.cos(omega * t)
        reading = interval_specific_force(m, rec)
        assert np.allclose(reading[:, :2], 0.0, atol=1e-9)  # upright: the site's frame is the world's
        inner = slice(1, -1)  # centred differences (the ends are one-sided)
        expected = GRAVITY - gain * amplitude * omega**2 * np.sin(omega * t[inner])
        np.testing.assert_allclose(reading[inner, 2], expected, atol=1e-6)
