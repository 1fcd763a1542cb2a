"""Pose-estimator plugins: discovery (manifest first), the conformance suite on the built-in MediaPipe estimator,
and broken or missing estimators."""

from __future__ import annotations

import numpy as np
import pytest
from egosim.errors import InputError
from egosim.testing.pose_conformance import PoseEstimatorConformance
from egosim.video import registry
from egosim.video.estimator import EstimatorManifest, PoseEstimator


class TestMediaPipeConformance(PoseEstimatorConformance):
    estimator_name = "mediapipe"

    @pytest.fixture(scope="class")
    @classmethod
    def person_frames(cls, demo_videos, mediapipe_ready):
        from egosim.video.decode import VideoReader

        with VideoReader(demo_videos[1]) as video:  # cam02, VP9
            return [rgb for rgb, _ in video.frames(max_frames=3)]

    @pytest.fixture(scope="class")
    @classmethod
    def info(cls, mediapipe_ready):
        registry.refresh()
        return registry.get(cls.estimator_name)


def test_unknown_estimator_names_the_available():
    with pytest.raises(InputError, match="unknown pose estimator 'nope'; available"):
        registry.get("nope")


def test_broken_and_missing_requirements(monkeypatch):
    """A manifest that is not one, or whose modules are missing, is listed as an error, never a crash."""
    from importlib.metadata import EntryPoint

    good = EstimatorManifest(name="ghost", version="1", runtime="ghost_pkg.rt:Ghost", requires=("ghost_pkg_xyz",),
                             install_hint="pip install ghost")  # fmt: skip
    fake = [
        EntryPoint("ghost", "egosim_ghost_manifest:M", registry.ENTRY_POINT_GROUP),
        EntryPoint("broken", "no_such_module_abc:M", registry.ENTRY_POINT_GROUP),
    ]
    import sys
    import types

    module = types.ModuleType("egosim_ghost_manifest")
    module.M = good
    monkeypatch.setitem(sys.modules, "egosim_ghost_manifest", module)
    monkeypatch.setattr(registry, "entry_points", lambda group: fake if group == registry.ENTRY_POINT_GROUP else [])
    try:
        found = {i.name: i for i in registry.refresh()}
        assert found["ghost"].status == "error" and "ghost_pkg_xyz" in found["ghost"].error
        assert "pip install ghost" in found["ghost"].error
        assert found["broken"].status == "error" and "cannot load manifest" in found["broken"].error
        with pytest.raises(InputError, match="unavailable"):
            registry.get("ghost")
    finally:
        monkeypatch.undo()
        registry.refresh()


def test_manifest_checks():
    with pytest.raises(ValueError, match="runtime"):
        EstimatorManifest(name="x", version="1", runtime="no_colon")


def test_base_class_checks_options():
    class Fixed(PoseEstimator):
        manifest = EstimatorManifest(name="fixed", version="1", runtime="x:y", default_options={"a": 1})

        def process(self, rgb, timestamp_s):
            return None

    assert Fixed({"a": 2}).options == {"a": 2}
    with pytest.raises(InputError, match="unknown option"):
        Fixed({"b": 1})
    with Fixed() as f:
        assert f.process(np.zeros((2, 2, 3), np.uint8), 0.0) is None


def test_network_is_blocked_here():
    """The guard every video test runs under: a model download would fail, not pass unnoticed."""
    import socket
    import urllib.request

    from egosim.testing.pose_conformance import NetworkBlocked

    with pytest.raises(NetworkBlocked):
        socket.create_connection(("127.0.0.1", 9))
    with pytest.raises((NetworkBlocked, OSError)):
        urllib.request.urlopen("http://storage.invalid/model.tflite", timeout=1)
