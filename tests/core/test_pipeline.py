"""The job pipeline with a tiny in-test embodiment (the conformance suite covers real plugins)."""

import json

import numpy as np
import pytest
from egosim import registry
from egosim.calibration import BodyCalibration
from egosim.errors import InputError
from egosim.pipeline import parse_frames, run_retarget
from egosim.plugin import Embodiment, Manifest, Retargeted
from egosim.session import Session2D
from egosim.streams import read_topics
from egosim.testing.motions import supine_motion


class Shrunk(Embodiment):
    """Follows the targets exactly but at half size about MidHip (like a robot that cannot be resized)."""

    manifest = Manifest(name="shrunk", version="1.0", runtime="egosim_test_shrunk:Shrunk", modalities=("proprioception",),
                        resizable=False, default_options={"gain": 1.0})

    def retarget(self, motion, progress=lambda f, m="": None):
        root = motion.positions[:, 8:9]
        kp = root + 0.5 * (motion.positions - root)
        kp = np.where(np.isfinite(kp), kp, root)  # a body always has all its points
        return Retargeted(keypoints=kp, joint_names=["j"], joint_positions=np.zeros((len(kp), 1)),
                          limit_hits=np.zeros(len(kp), int), details={"iterations": 1})

    def replay(self, retargeted, modalities, sink, progress=lambda f, m="": None):
        for t in range(len(retargeted.keypoints)):
            sink.write_joint_states("/proprioception/joints", t * 1000, ["j"], np.zeros(1))
            sink.write_transforms(t * 1000, ["world"], ["base"], retargeted.keypoints[t, 8:9], np.array([[1.0, 0, 0, 0]]))
        return {"replayed": True}


@pytest.fixture
def shrunk(monkeypatch):
    """`shrunk` as the only plugin the registry discovers; the registry's own `get` and `load` find it (its
    runtime module is this test's class, put where `import egosim_test_shrunk` finds it)."""
    import sys
    import types

    module = types.ModuleType("egosim_test_shrunk")
    module.Shrunk = Shrunk
    monkeypatch.setitem(sys.modules, "egosim_test_shrunk", module)
    monkeypatch.setattr(registry, "discover", lambda: (registry.PluginInfo("shrunk", "ok", Shrunk.manifest),))
    assert registry.load("shrunk") is Shrunk
    with pytest.raises(InputError, match="unknown embodiment 'nope'; available: shrunk"):
        registry.get("nope")


def test_report_and_streams(shrunk, tmp_path):
    session = supine_motion(BodyCalibration.for_age(6), n_frames=30)
    report = run_retarget(session, "shrunk", tmp_path)
    assert report["position_scale"] == pytest.approx(2.0)
    assert report["mae_position_mm"] == pytest.approx(0.0, abs=1e-6)
    assert set(report["fit_floor"]["per_keypoint"]) == set(report["per_keypoint_mae_mm"])
    assert report["fit_floor"]["model_limited"] == []  # a perfect fit is limited by nothing
    from egosim.plausibility import KEYS

    assert set(report["plausibility"]) == set(KEYS)
    assert report["plausibility"]["head_trunk_angle_error_deg"] == pytest.approx(0.0, abs=1e-6)  # a perfect fit
    timings = report["timings"]
    assert {"cleaning", "calibration", "model_build", "metrics", "write", "total"} <= set(timings)
    assert any(k.startswith("retarget") for k in timings) and any(k.startswith("replay") for k in timings)
    assert sum(v for k, v in timings.items() if k != "total") == pytest.approx(timings["total"], rel=0.05)
    assert report["streams"] == {"/keypoints/input": 30, "/keypoints/retargeted": 30, "/proprioception/joints": 30, "/tf": 30,
                                 "/keypoints/input/skeleton": 30, "/keypoints/retargeted/skeleton": 30, "/keypoints/error": 30}
    assert read_topics(tmp_path / "streams.mcap") == report["streams"]
    assert json.loads((tmp_path / "report.json").read_text())["embodiment_details"] == {"iterations": 1, "replayed": True}
    assert not list(tmp_path.glob(".*.tmp")), "temporary files must be renamed away"


def test_frames_and_modalities_are_validated(shrunk, tmp_path):
    session = supine_motion(BodyCalibration.for_age(6), n_frames=30)
    assert run_retarget(session, "shrunk", tmp_path, frames=parse_frames("10:20"))["frames"] == 10
    with pytest.raises(InputError, match="no 'vision' stream"):
        run_retarget(session, "shrunk", tmp_path, modalities=["vision"])
    with pytest.raises(InputError, match="unknown modality"):
        run_retarget(session, "shrunk", tmp_path, modalities=["smell"])
    with pytest.raises(InputError, match="selects no frames"):
        run_retarget(session, "shrunk", tmp_path, frames=(100, 200))
    with pytest.raises(InputError, match="unknown option"):
        run_retarget(session, "shrunk", tmp_path, options={"gian": 2})
    with pytest.raises(InputError):
        parse_frames("a:b")
    with pytest.raises(InputError, match="A:B"):
        parse_frames("60")
    assert parse_frames("100:") == (100, None) and parse_frames(":50") == (None, 50)


def test_two_d_sessions_say_what_is_missing(shrunk, tmp_path):
    # several cameras need triangulation; one camera is lifted first (tests/lifting), unless it shows no body
    s2d = Session2D(pixels=np.zeros((2, 3, 25, 2)), confidence=np.ones((2, 3, 25)), fps=30, camera_names=("a", "b"))
    with pytest.raises(InputError, match="≥ 2 cameras"):
        run_retarget(s2d, "shrunk", tmp_path)
    one = Session2D(pixels=np.zeros((1, 3, 25, 2)), confidence=np.ones((1, 3, 25)), fps=30, camera_names=("cam",))
    with pytest.raises(InputError, match="not a body in view"):
        run_retarget(one, "shrunk", tmp_path)
