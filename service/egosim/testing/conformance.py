"""The embodiment-plugin conformance suite, shipped as a pytest plugin (entry point ``pytest11``).

Every embodiment, built-in or third-party, runs it with one import::

    from egosim.testing.conformance import EmbodimentConformance

    class TestMyRobot(EmbodimentConformance):
        plugin_name = "myrobot"

It checks the contract of CONTRACT §3, §6 and §7 through the real pipeline: a light manifest, lazy runtime
import, retargeting shapes and determinism, missing keypoints, option declarations (consistent, with a JSON
Schema) and validation (unknown, wrongly typed, outside a declared range or choice), a
real `streams.mcap` read back with the `mcap` library (contract topics, session-time log times, only the requested
modalities, the exact vision topics) and progress that stays in [0, 1] and reaches 1.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest

#: Modules a manifest must not import: the API lists plugins without loading simulators or services.
HEAVY_MODULES = ("mujoco", "pybullet", "pinocchio", "fastapi", "sqlalchemy", "celery", "torch")

REPORT_KEYS = (
    "embodiment", "plugin_version", "frames", "keypoints_used", "mae_position_mm", "mae_orientation_deg",
    "mae_velocity_deg_per_step", "per_keypoint_mae_mm", "position_scale", "retarget_seconds",
    "frames_per_second", "streams", "quality",
)  # fmt: skip
MODALITY_PREFIX = {
    "proprioception": "/proprioception/",
    "touch": "/touch/",
    "vision": "/vision/",
    "vestibular": "/vestibular/",
}


def conformance_session(n_frames: int = 24, age_months: float = 9.0):
    """The motion every plugin is checked on: a supine infant waving its limbs, with a few gaps."""
    from egosim.calibration import BodyCalibration
    from egosim.motions import supine_motion

    session = supine_motion(BodyCalibration.for_age(age_months), n_frames=n_frames, fps=30.0, seed=7)
    session.positions[3:5, 4] = np.nan  # RWrist dropped for two frames
    session.confidence[3:5, 4] = 0.0
    session.positions[:, 20] = np.nan  # LSmallToe never seen
    session.confidence[:, 20] = 0.0
    return session


class EmbodimentConformance:
    """Subclass with `plugin_name` set; override `frames`, `options`, `modalities`, `max_position_mae_mm`."""

    plugin_name: ClassVar[str] = ""
    frames: ClassVar[int] = 24
    options: ClassVar[dict[str, Any]] = {}
    modalities: ClassVar[list[str] | None] = None  # None: everything the plugin offers
    #: a plugin that follows the targets at all stays well inside this (scaled for non-resizable bodies)
    max_position_mae_mm: ClassVar[float] = 60.0

    # -- fixtures ---------------------------------------------------------------------------------------
    @pytest.fixture(scope="class")
    @classmethod
    def info(cls):
        from egosim import registry

        if not cls.plugin_name:
            pytest.fail("set plugin_name on your EmbodimentConformance subclass")
        registry.refresh()
        return registry.get(cls.plugin_name)

    @pytest.fixture(scope="class")
    @classmethod
    def session(cls):
        return conformance_session(cls.frames)

    @pytest.fixture(scope="class")
    @classmethod
    def job(cls, info, session, tmp_path_factory):
        from egosim.pipeline import run_retarget

        out = tmp_path_factory.mktemp(f"conformance-{cls.plugin_name}")
        steps: list[float] = []
        report = run_retarget(session, cls.plugin_name, out, modalities=cls.modalities, options=cls.options,
                              progress=lambda fraction, message="": steps.append(float(fraction)))
        cls.progress_seen = steps
        return report, out

    @pytest.fixture(scope="class")
    @classmethod
    def one_modality_job(cls, info, session, tmp_path_factory):
        """The job again with only the plugin's first modality (the cheapest check of "only what was asked")."""
        from egosim.pipeline import run_retarget

        offered = cls.modalities if cls.modalities is not None else list(info.manifest.modalities)
        if len(offered) < 2:
            pytest.skip("the plugin offers one modality: nothing to leave out")
        out = tmp_path_factory.mktemp(f"conformance-{cls.plugin_name}-one")
        return offered[0], run_retarget(session, cls.plugin_name, out, modalities=[offered[0]], options=cls.options)

    @pytest.fixture(scope="class")
    @classmethod
    def retargeted(cls, info, session):
        from egosim.calibration import calibrate
        from egosim.plugin import Motion

        def run():
            body = info.manifest.load()(calibrate(session), cls.options)
            try:
                motion = Motion(session.positions, session.confidence, session.timestamps, session.fps, session.names)
                return body.retarget(motion)
            finally:
                body.close()

        return run(), run()

    # -- manifest ---------------------------------------------------------------------------------------
    def test_manifest_fields(self, info):
        from egosim.plugin import MODALITIES

        m = info.manifest
        assert m.name == self.plugin_name
        assert isinstance(m.version, str) and m.version
        assert set(m.modalities) <= set(MODALITIES)
        json.dumps(m.to_dict())  # JSON-able, as the API lists it

    def test_manifest_import_is_light(self, info):
        from importlib.metadata import entry_points

        ep = next(e for e in entry_points(group="egosim.embodiments") if e.name == self.plugin_name)
        code = (
            f"import sys, importlib; importlib.import_module({ep.module!r}); "
            f"print(','.join(m for m in {HEAVY_MODULES!r} if m in sys.modules))"
        )
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        assert out.stdout.strip() == "", f"manifest module {ep.module} imports {out.stdout.strip()}"

    def test_runtime_is_an_embodiment(self, info):
        from egosim.plugin import Embodiment

        cls = info.manifest.load()
        assert issubclass(cls, Embodiment)
        assert cls.manifest.name == self.plugin_name

    def test_declared_options_are_consistent(self):
        """Every option's declaration holds together (its default within its own range and choices, a known
        type, no name twice) and makes a JSON Schema; read from the entry point itself, so that the problems are
        named here even though the registry lists such a plugin as "error"."""
        from importlib.metadata import entry_points

        from egosim.plugin import Manifest, Option

        ep = next((e for e in entry_points(group="egosim.embodiments") if e.name == self.plugin_name), None)
        assert ep is not None, f"no entry point {self.plugin_name!r} in the group egosim.embodiments"
        manifest = ep.load()
        assert isinstance(manifest, Manifest)
        problems = manifest.option_problems()
        assert not problems, "inconsistent option declarations:\n" + "\n".join(problems)
        assert all(isinstance(o, Option) for o in manifest.options)
        schema = json.loads(json.dumps(manifest.options_schema(), allow_nan=False))
        assert set(manifest.default_options) <= set(schema["properties"])

    def test_an_option_outside_its_range_is_an_input_error(self, info, session):
        """A declared range or choice is enforced before the body is built (the same validator as the CLI's and
        the API's)."""
        from egosim.calibration import calibrate
        from egosim.errors import InputError

        outside = None
        for o in info.manifest.options:
            if o.maximum is not None or o.exclusive_maximum is not None:
                outside = {o.name: (o.maximum if o.maximum is not None else o.exclusive_maximum) + 1}
            elif o.minimum is not None or o.exclusive_minimum is not None:
                outside = {o.name: (o.minimum if o.minimum is not None else o.exclusive_minimum) - 1}
            elif o.choices:
                outside = {o.name: "surely-not-a-choice"}
            if outside is not None:
                if "integer" in o.types and "number" not in o.types:
                    outside = {o.name: int(math.floor(next(iter(outside.values()))))}
                break
        if outside is None:
            pytest.skip("the plugin declares no range or choices")
        with pytest.raises(InputError, match=next(iter(outside))):
            info.manifest.load()(calibrate(session), {**self.options, **outside})

    def test_unknown_option_is_refused(self, info, session):
        from egosim.calibration import calibrate
        from egosim.errors import InputError

        with pytest.raises(InputError):
            info.manifest.load()(calibrate(session), {"surely_not_an_option": 1})

    def test_a_wrongly_typed_option_is_an_input_error(self, info, session, tmp_path):
        """A value of the wrong type (a word for a number, a number for a word) is the user's error, named as
        such by the job (never an internal error)."""
        from egosim.errors import InputError
        from egosim.pipeline import run_retarget

        options = info.manifest.options
        wrong = next(({o.name: "surely-not-a-number"} for o in options
                      if {"number", "integer"} & set(o.types) and "string" not in o.types),
                     next(({o.name: 12345} for o in options if o.types == ("string",)), None))
        if wrong is None:
            pytest.skip("the plugin has no numeric or string option")
        with pytest.raises(InputError, match=next(iter(wrong))):
            run_retarget(conformance_session(4), self.plugin_name, tmp_path, options={**self.options, **wrong})

    # -- retargeting ------------------------------------------------------------------------------------
    def test_retarget_shapes_and_values(self, retargeted, session):
        r, _ = retargeted
        T = session.n_frames
        assert r.keypoints.shape == (T, session.n_keypoints, 3)
        assert np.isfinite(r.keypoints[:, [0, 1, 2, 3, 4, 5, 6, 7, 8]]).all(), "core keypoints must be present"
        assert r.joint_positions.shape == (T, len(r.joint_names))
        assert np.isfinite(r.joint_positions).all()
        if r.root_poses is not None:
            assert r.root_poses.shape == (T, 7)
            np.testing.assert_allclose(np.linalg.norm(r.root_poses[:, 3:], axis=1), 1.0, atol=1e-6)
        if r.limit_hits is not None:
            assert np.asarray(r.limit_hits).shape == (T,)
        json.dumps(r.details)

    def test_retarget_is_deterministic(self, retargeted):
        a, b = retargeted
        np.testing.assert_allclose(a.joint_positions, b.joint_positions, atol=1e-9)
        np.testing.assert_allclose(a.keypoints, b.keypoints, atol=1e-9, equal_nan=True)

    # -- the whole job ----------------------------------------------------------------------------------
    def test_report_has_contract_keys(self, job, session):
        report, out = job
        missing = [k for k in REPORT_KEYS if k not in report]
        assert not missing, f"report.json lacks {missing}"
        assert report["embodiment"] == self.plugin_name
        assert report["frames"] == session.n_frames
        assert json.loads((out / "report.json").read_text()) == report
        assert "flagged_frames" in report["quality"]
        assert report["mae_position_mm"] < self.max_position_mae_mm, report["per_keypoint_mae_mm"]

    def test_mcap_reads_back_with_contract_topics(self, job, info):
        from mcap.reader import make_reader

        report, out = job
        counts: dict[str, int] = {}
        schemas: dict[str, str] = {}
        with open(out / "streams.mcap", "rb") as fh:
            reader = make_reader(fh)
            metadata = {m.name: m.metadata for m in reader.iter_metadata()}
            for schema, channel, message in reader.iter_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
                schemas[channel.topic] = schema.name if schema else ""
                assert message.log_time >= 0
        assert counts == report["streams"]
        assert metadata["egosim"]["plugin"] == self.plugin_name
        assert counts.get("/keypoints/input") == report["frames"]
        assert counts.get("/keypoints/retargeted") == report["frames"]
        assert any(s == "foxglove.FrameTransforms" for s in schemas.values()), "body poses must be /tf transforms"
        for modality in self.modalities if self.modalities is not None else info.manifest.modalities:
            prefix = MODALITY_PREFIX[modality]
            assert any(t.startswith(prefix) and n > 0 for t, n in counts.items()), f"no {prefix} stream"

    def test_topics_keep_session_time(self, job, session):
        """Log times are session time (CONTRACT §7): within the session, never decreasing on a topic, and every
        per-frame stream starts at the session's start."""
        from mcap.reader import make_reader

        report, out = job
        duration_ns = int(round((session.timestamps[-1] - session.timestamps[0]) * 1e9))
        times: dict[str, list[int]] = {}
        with open(out / "streams.mcap", "rb") as fh:
            for _, channel, message in make_reader(fh).iter_messages(log_time_order=False):
                times.setdefault(channel.topic, []).append(message.log_time)
        for topic, stamps in times.items():
            assert all(b >= a for a, b in zip(stamps, stamps[1:])), f"{topic}: log times go back"
            assert 0 <= stamps[0] and stamps[-1] <= duration_ns + 1_000_000, f"{topic}: outside the session"
            if len(stamps) >= session.n_frames:  # a stream of every frame (or more often)
                assert stamps[0] <= 1_000_000, f"{topic}: starts {stamps[0] / 1e9:.3f} s after the session"

    def test_streams_are_foxglove_native(self, job, info, body_map):
        """Every channel has a schema Foxglove uses: a typed Foxglove message (protobuf) or a JSON Schema with its
        properties (never a bare ``{"type": "object"}``); the summary's counts match report.json; every message
        decodes (`egosim.streams.iter_messages`); body poses, skeletons and eyes use Foxglove's messages; the
        body's geometry (when the plugin has a `scene`) and the touch markers sit in /tf frames; the canonical
        touch topics come with the contacts."""
        from collections import Counter

        from mcap.reader import make_reader

        from egosim.plugin import CONTACTS_TOPIC, Embodiment
        from egosim.streams import BODY_SCENE_TOPIC, iter_messages
        from egosim.touch_streams import LOCATIONS_TOPIC, REGIONS_TOPIC, SCENE_TOPIC

        report, out = job
        with open(out / "streams.mcap", "rb") as fh:
            summary = make_reader(fh).get_summary()
        assert summary is not None and summary.statistics is not None, "streams.mcap lacks its summary section"
        schemas: dict[str, str] = {}
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            assert schema is not None and schema.name, f"{channel.topic}: no schema"
            schemas[channel.topic] = schema.name
            if channel.message_encoding == "protobuf":
                assert schema.encoding == "protobuf" and schema.name.startswith("foxglove."), channel.topic
            else:
                assert (channel.message_encoding, schema.encoding) == ("json", "jsonschema"), channel.topic
                document = json.loads(schema.data)
                assert document.get("type") == "object" and "properties" in document, f"{channel.topic}: bare schema"
        by_topic = {c.topic: summary.statistics.channel_message_counts.get(i, 0) for i, c in summary.channels.items()}
        assert by_topic == report["streams"]
        messages: dict[str, list] = {}
        for topic, _t, message in iter_messages(out / "streams.mcap"):
            if topic in ("/tf", BODY_SCENE_TOPIC, SCENE_TOPIC):
                messages.setdefault(topic, []).append(message)
            else:
                messages.setdefault(topic, []).append(None)
        assert Counter({t: len(m) for t, m in messages.items()}) == Counter(report["streams"])
        assert schemas["/tf"] == "foxglove.FrameTransforms"
        for topic in ("/keypoints/input/skeleton", "/keypoints/retargeted/skeleton"):
            assert schemas.get(topic) == "foxglove.SceneUpdate", topic
        for topic in ("/vision/left", "/vision/right"):
            assert schemas.get(topic, "foxglove.CompressedImage") in ("foxglove.CompressedImage", "foxglove.RawImage"), topic
        frames = {t["child_frame_id"] for m in messages.get("/tf", ()) for t in m["transforms"]} | {"world"}
        if info.manifest.load().scene is not Embodiment.scene and "/tf" in schemas:  # the plugin draws its body
            [scene] = messages.get(BODY_SCENE_TOPIC, [None])
            assert scene is not None and scene["entities"], "the plugin's scene() gave no /scene/body entities"
            unknown = {e["frame_id"] for e in scene["entities"]} - frames
            assert not unknown, f"/scene/body entities in frames /tf does not write: {sorted(unknown)}"
        if CONTACTS_TOPIC in report["streams"] and body_map is not None:
            for topic in (REGIONS_TOPIC, LOCATIONS_TOPIC, SCENE_TOPIC):
                assert report["streams"].get(topic) == report["streams"][CONTACTS_TOPIC], topic
            unknown = {e["frame_id"] for m in messages[SCENE_TOPIC] for e in m["entities"]} - frames
            assert not unknown, f"/touch/scene markers in frames /tf does not write: {sorted(unknown)}"

    def test_vision_uses_the_contract_topics(self, job, info):
        report, _ = job
        offered = self.modalities if self.modalities is not None else info.manifest.modalities
        if "vision" not in offered:
            pytest.skip("no vision")
        from egosim.plugin import HAND_VIEW_TOPIC

        vision = {t for t in report["streams"] if t.startswith("/vision/")}
        assert {"/vision/left", "/vision/right"} <= vision, f"vision topics {sorted(vision)}"
        # an eye under another name (/vision/left_eye, /vision/cam_right) is not the contract's; derived views
        # (an anaglyph) and an eye's sub-topics (/vision/left/camera_info) are fine
        misnamed = {t for t in vision - {"/vision/left", "/vision/right", HAND_VIEW_TOPIC}
                    if ("left" in t or "right" in t) and not t.startswith(("/vision/left/", "/vision/right/"))}
        assert not misnamed, f"eye topics outside CONTRACT §7: {sorted(misnamed)}"

    def test_only_the_requested_modalities_are_written(self, one_modality_job):
        kept, report = one_modality_job
        others = [MODALITY_PREFIX[m] for m in MODALITY_PREFIX if m != kept]
        extra = sorted(t for t in report["streams"] if t.startswith(tuple(others)))
        assert not extra, f"asked for {kept} only, got {extra}"
        assert report["modalities"] == [kept]

    def test_progress_stays_in_range_and_ends_at_one(self, job):
        steps = type(self).progress_seen
        assert steps and all(0.0 <= f <= 1.0 for f in steps), steps
        assert steps[-1] == 1.0
        assert all(b >= a - 1e-9 for a, b in zip(steps, steps[1:])), "progress goes back"

    # -- behaviour annotation (API version 2) -----------------------------------------------------------
    @pytest.fixture(scope="class")
    @classmethod
    def body_map(cls, info, session):
        from egosim.calibration import calibrate

        body = info.manifest.load()(calibrate(session), cls.options)
        try:
            return body.body_map()
        finally:
            body.close()

    def test_body_map_labels_every_location(self, info, body_map):
        from egosim.bodymap import HANDS, BodyMap

        if body_map is None:
            if info.manifest.api_version >= 2 and "touch" in info.manifest.modalities:
                pytest.fail("an API version 2 embodiment with touch must return a BodyMap from body_map()")
            pytest.skip("no body map (API version 1 or no touch): this embodiment gets no annotation")
        assert isinstance(body_map, BodyMap)
        assert body_map.missing_locations() == [], "every one of the 28 front locations must be labelled"
        for hand in HANDS:
            assert body_map.limbs.get(hand), f"the body map names no bodies for the touching limb {hand}"
        assert BodyMap.from_dict(json.loads(json.dumps(body_map.to_dict()))) == body_map

    def test_contacts_name_labelled_bodies(self, job, body_map):
        """Every body that /touch/contacts names is labelled or part of a touching limb: the labelling covers
        the body, so no touch goes unannotated."""
        from egosim.plugin import CONTACTS_TOPIC, HAND_VIEW_TOPIC
        from egosim.streams import iter_messages

        report, out = job
        if body_map is None or CONTACTS_TOPIC not in report["streams"]:
            pytest.skip("no body map or no /touch/contacts stream")
        known = body_map.bodies() | {b for members in body_map.limbs.values() for b in members}
        named: set[str] = set()
        for topic, _t, data in iter_messages(out / "streams.mcap", [CONTACTS_TOPIC, HAND_VIEW_TOPIC]):
            if topic == HAND_VIEW_TOPIC:
                for eye in data["eyes"].values():
                    for view in eye.values():
                        assert {"in_view", "occluded", "distance_m", "area_px"} <= set(view)
                continue
            for contact in data["contacts"]:
                assert len(contact["bodies"]) == 2 and len(contact["points"]) == 2
                named |= set(contact["bodies"])
        unlabelled = sorted(named - known - {"floor", "world"})
        assert not unlabelled, f"/touch/contacts names bodies the body map does not label: {unlabelled}"
        assert "annotations" in report and report["annotations"]["self_touch"] is not None

    def test_unknown_embodiment_names_the_available_ones(self):
        from egosim.errors import InputError
        from egosim.pipeline import run_retarget

        with pytest.raises(InputError, match=self.plugin_name):
            run_retarget(conformance_session(4), "no-such-embodiment", Path("/nonexistent"))
