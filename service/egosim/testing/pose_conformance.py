"""The pose-estimator conformance suite (`egosim.video.estimator`, entry-point group ``egosim.pose_estimators``).

Every pose estimator, built-in or third-party, runs it with one import::

    from egosim.testing.pose_conformance import PoseEstimatorConformance

    class TestMyEstimator(PoseEstimatorConformance):
        estimator_name = "mine"

        @pytest.fixture(scope="class")
        @classmethod
        def person_frames(cls):  # a few consecutive (H, W, 3) uint8 RGB frames that show one person
            return [...]

It checks the contract: a light manifest (listing imports no model, video library or numpy), discovery with
status ok, a lazily imported runtime that subclasses `PoseEstimator`, option checking, BODY_25 shapes and pixel
coordinates inside the picture, None (or nothing confident) on a frame without a person, determinism across two
instances, an idempotent `close`, and that all of it works with sockets blocked (no model download).
"""

from __future__ import annotations

import socket
import subprocess
import sys
from typing import Any, ClassVar

import numpy as np
import pytest

#: Modules a manifest must not import: estimators are listed without loading models or video libraries.
HEAVY_MODULES = ("numpy", "mediapipe", "cv2", "av", "torch", "tensorflow", "onnxruntime", "mujoco", "fastapi")


class NetworkBlocked(RuntimeError):
    """Raised by a blocked socket: a model or file was about to be fetched at run time."""


@pytest.fixture
def no_network(monkeypatch):
    """Sockets refuse to connect or resolve for the test (a stray download fails loudly)."""

    def refuse(*args, **kwargs):
        raise NetworkBlocked(f"network access during a test: {args[:2]!r}")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket.socket, "connect_ex", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)
    monkeypatch.setattr(socket, "getaddrinfo", refuse)
    yield


class PoseEstimatorConformance:
    """Subclass with `estimator_name` and a `person_frames` fixture; override `options`, `min_keypoints`."""

    estimator_name: ClassVar[str] = ""
    options: ClassVar[dict[str, Any]] = {}
    #: keypoints with confidence ≥ 0.5 expected on a frame that shows a whole person
    min_keypoints: ClassVar[int] = 8

    @pytest.fixture(scope="class")
    @classmethod
    def info(cls):
        from egosim.video import registry

        if not cls.estimator_name:
            pytest.fail("set estimator_name on your PoseEstimatorConformance subclass")
        registry.refresh()
        return registry.get(cls.estimator_name)

    @pytest.fixture(scope="class")
    @classmethod
    def person_frames(cls):
        pytest.fail("define a person_frames fixture: a few RGB frames (H, W, 3) uint8 showing one person")

    def _run(self, frames, options=None):
        from egosim.video import registry

        model = registry.load(self.estimator_name)(dict(self.options) if options is None else options)
        try:
            return [model.process(f, i / 30.0) for i, f in enumerate(frames)]
        finally:
            model.close()

    def test_manifest_is_light(self, info):
        module = info.manifest.__class__.__module__
        ep_module = next(ep.value.partition(":")[0] for ep in __import__("importlib.metadata").metadata.entry_points(
            group="egosim.pose_estimators") if ep.name == self.estimator_name)  # fmt: skip
        code = (f"import sys, {ep_module}\n"
                f"heavy = [m for m in {HEAVY_MODULES!r} if m in sys.modules]\n"
                f"runtime = {info.manifest.runtime.partition(':')[0]!r} in sys.modules\n"
                "print(heavy, runtime)")  # fmt: skip
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        assert out.stdout.strip() == "[] False", f"{ep_module} (manifest {module}) imported: {out.stdout.strip()}"

    def test_discovered_ok(self, info):
        from egosim.video.estimator import EstimatorManifest

        assert info.status == "ok", info.error
        assert isinstance(info.manifest, EstimatorManifest)
        assert info.manifest.name == self.estimator_name
        assert set(info.manifest.keypoints) <= set(__import__("egosim.keypoints").keypoints.BODY_25)

    def test_runtime_class(self, info):
        from egosim.video.estimator import PoseEstimator

        cls = info.manifest.load()
        assert issubclass(cls, PoseEstimator) and cls.manifest is info.manifest

    def test_unknown_option_refused(self, info):
        from egosim.errors import InputError

        with pytest.raises(InputError, match="unknown option"):
            info.manifest.load()({"no_such_option_xyz": 1})

    def test_person_frames(self, info, person_frames, no_network):
        from egosim.keypoints import BODY_25

        results = self._run(person_frames)
        assert results and all(r is not None for r in results), "no person found on the person frames"
        allowed = set(info.manifest.keypoints) or set(BODY_25)
        for frame, r in zip(person_frames, results):
            px, cf = np.asarray(r.pixels, dtype=float), np.asarray(r.confidence, dtype=float)
            assert px.shape == (len(BODY_25), 2) and cf.shape == (len(BODY_25),)
            assert np.all((cf >= 0) & (cf <= 1)), "confidence outside [0, 1]"
            sure = (cf >= 0.5) & np.isfinite(px).all(axis=1)
            assert sure.sum() >= self.min_keypoints, f"only {int(sure.sum())} confident keypoints"
            h, w = frame.shape[:2]
            margin = 0.05 * max(h, w)
            assert np.all((px[sure] >= -margin) & (px[sure] <= np.array([w, h]) + margin)), "keypoints off the picture"
            assert {BODY_25[k] for k in np.flatnonzero(sure)} <= allowed, "keypoints the manifest does not list"

    def test_no_person(self, no_network):
        blank = [np.full((240, 320, 3), 127, dtype=np.uint8) for _ in range(3)]
        for r in self._run(blank):
            assert r is None or float(np.nanmax(np.asarray(r.confidence, dtype=float), initial=0.0)) < 0.5

    def test_deterministic(self, person_frames, no_network):
        first = self._run(person_frames)
        second = self._run(person_frames)
        for a, b in zip(first, second):
            np.testing.assert_allclose(np.asarray(a.pixels, float), np.asarray(b.pixels, float), atol=1e-3)

    def test_close_twice(self, info, no_network):
        model = info.manifest.load()(dict(self.options))
        model.close()
        model.close()
