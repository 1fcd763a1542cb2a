"""egosim.streams: the decoding reader (JSON and protobuf channels → plain data) and the MCAP sink."""

import foxglove
import numpy as np
import pytest
from egosim.streams import McapSink, iter_messages, read_json_messages, read_messages
from foxglove.channels import CompressedImageChannel, FrameTransformsChannel, JointStatesChannel
from foxglove.messages import (
    CompressedImage,
    FrameTransform,
    FrameTransforms,
    JointState,
    JointStates,
    Quaternion,
    Timestamp,
    Vector3,
)


def _protobuf_file(path):
    """A file written by the SDK directly (not through McapSink): what a third-party tool might hand us."""
    ctx = foxglove.Context()
    with foxglove.open_mcap(path, context=ctx):
        tf = FrameTransformsChannel("/tf", context=ctx)
        image = CompressedImageChannel("/vision/left", context=ctx)
        joints = JointStatesChannel("/proprioception/joints", context=ctx)
        for k in range(3):
            tf.log(FrameTransforms(transforms=[FrameTransform(
                timestamp=Timestamp(sec=k, nsec=7), parent_frame_id="world", child_frame_id="head",
                translation=Vector3(x=k, y=2.0, z=3.0), rotation=Quaternion(x=0, y=0, z=0, w=1))]), log_time=k * 10)
            image.log(CompressedImage(frame_id="eye_left", data=bytes([k, 255, 0]), format="png"), log_time=k * 10 + 1)
            joints.log(JointStates(joints=[JointState(name="elbow", position=0.5 * k)]), log_time=k * 10 + 2)


def test_protobuf_channels_decode_to_plain_data(tmp_path):
    path = tmp_path / "p.mcap"
    _protobuf_file(path)
    tf = read_messages(path, "/tf")
    assert [t for t, _ in tf] == [0, 10, 20]
    first = tf[1][1]["transforms"][0]
    assert first == {"timestamp": {"sec": 1, "nsec": 7}, "parent_frame_id": "world", "child_frame_id": "head",
                     "translation": {"x": 1.0, "y": 2.0, "z": 3.0}, "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
    images = read_messages(path, "/vision/left")
    assert images[2][1]["data"] == bytes([2, 255, 0]) and images[2][1]["format"] == "png"
    joint = read_messages(path, "/proprioception/joints")[2][1]["joints"][0]
    assert joint["name"] == "elbow" and joint["position"] == 1.0
    assert joint["effort"] is None  # an unset optional field is None, not 0.0
    topics = [topic for topic, _t, _m in iter_messages(path)]
    assert topics == ["/tf", "/vision/left", "/proprioception/joints"] * 3  # log-time order across topics


def test_json_channels_read_the_same_way_and_the_old_name_stays(tmp_path):
    path = tmp_path / "j.mcap"
    with McapSink(path) as sink:
        for t in range(4):
            sink.write_json("/annotations/marker", t * 5, {"label": "x", "k": t})
        sink.write_joint_states("/proprioception/joints", 3, ["a", "b"], np.array([0.25, np.nan]))
    assert read_json_messages is read_messages
    assert [m["k"] for _, m in read_messages(path, "/annotations/marker")] == [0, 1, 2, 3]
    [(t, joints)] = read_messages(path, "/proprioception/joints")
    assert t == 3 and joints["name"] == ["a", "b"] and joints["position"] == [0.25, None]
    assert read_messages(path, "/nothing/here") == []


def test_a_channel_in_another_encoding_is_named(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "cbor.mcap"
    with open(path, "wb") as fh:
        writer = Writer(fh)
        writer.start()
        schema = writer.register_schema("x", "jsonschema", b"{}")
        channel = writer.register_channel("/touch/raw", "cbor", schema)
        writer.add_message(channel, log_time=0, data=b"\xa0", publish_time=0)
        writer.finish()
    with pytest.raises(ValueError, match="/touch/raw.*cbor"):
        read_messages(path, "/touch/raw")


def _summary(path):
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    return {c.topic: (c.message_encoding, summary.schemas[c.schema_id]) for c in summary.channels.values()}


def test_sink_writes_foxglove_typed_channels_and_real_json_schemas(tmp_path):
    import io
    import json

    from PIL import Image

    path = tmp_path / "s.mcap"
    rgb = np.random.default_rng(0).integers(0, 255, (6, 8, 3), dtype=np.uint8)
    with McapSink(path, {"plugin": "x"}) as sink:
        sink.write_transforms(5, ["world"], ["head"], np.array([[0.1, 0.2, 0.3]]), np.array([[1.0, 0, 0, 0]]))
        sink.write_image("/vision/left", 5, rgb, "eye_left")
        sink.write_json("/vestibular/imu", 5, {"frame_id": "head", "linear_acceleration": [0, 0, 9.8],
                                              "angular_velocity": [0, 0, 0]})
        sink.write_json("/touch/custom", 5, {"anything": 1, "nested": {"list": [1.5, None]}})
    channels = _summary(path)
    assert {t: (e, s.name, s.encoding) for t, (e, s) in channels.items()} == {
        "/tf": ("protobuf", "foxglove.FrameTransforms", "protobuf"),
        "/vision/left": ("protobuf", "foxglove.CompressedImage", "protobuf"),
        "/vestibular/imu": ("json", "egosim.Imu", "jsonschema"),
        "/touch/custom": ("json", "egosim.touch.custom", "jsonschema"),
    }
    imu = json.loads(channels["/vestibular/imu"][1].data)
    assert {"linear_acceleration", "angular_velocity"} <= set(imu["properties"]) and imu["description"]
    inferred = json.loads(channels["/touch/custom"][1].data)
    assert inferred["properties"]["nested"]["properties"]["list"]["type"] == "array"
    [(_, image)] = read_messages(path, "/vision/left")
    assert image["format"] == "png" and image["frame_id"] == "eye_left" and image["timestamp"] == {"sec": 0, "nsec": 5}
    np.testing.assert_array_equal(np.asarray(Image.open(io.BytesIO(image["data"]))), rgb)  # lossless
    [(_, tf)] = read_messages(path, "/tf")
    moved = tf["transforms"][0]["translation"]
    assert [moved[k] for k in "xyz"] == pytest.approx([0.1, 0.2, 0.3], abs=2.0**-21)  # quantised to 2^-20 m
    assert moved["x"] != 0.1 and (moved["x"] * 2**20).is_integer()


def test_jpeg_option_and_refusals(tmp_path):
    with McapSink(tmp_path / "j.mcap", image_format="jpeg", jpeg_quality=80) as sink:
        sink.write_image("/vision/right", 0, np.full((16, 16, 3), 128, np.uint8), "eye_right")
        with pytest.raises(ValueError, match="carries foxglove.CompressedImage"):
            sink.write_json("/vision/right", 1, {"a": 1})
        with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
            sink.write_image("/vision/right", 2, np.zeros((4, 4)), "eye_right")
    [(_, image)] = read_messages(tmp_path / "j.mcap", "/vision/right")
    assert image["format"] == "jpeg" and image["data"][:2] == b"\xff\xd8"
    with pytest.raises(ValueError, match="image_format"):
        McapSink(tmp_path / "x.mcap", image_format="bmp")


def test_two_jobs_at_once_keep_their_own_channels(tmp_path):
    """One foxglove.Context per sink: two open at the same time (two jobs in one worker) never mix."""
    a, b = McapSink(tmp_path / "a.mcap"), McapSink(tmp_path / "b.mcap")
    with a, b:
        for t in range(3):
            a.write_json("/touch/a", t, {"k": t})
            b.write_json("/touch/b", t, {"k": t})
            a.write_transforms(t, ["world"], ["a"], np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]))
            b.write_transforms(t, ["world"], ["b"], np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]))
    assert set(_summary(tmp_path / "a.mcap")) == {"/touch/a", "/tf"}
    assert set(_summary(tmp_path / "b.mcap")) == {"/touch/b", "/tf"}
    assert {t["child_frame_id"] for _, m in read_messages(tmp_path / "b.mcap", "/tf") for t in m["transforms"]} == {"b"}


def test_skeleton_and_scene_entities(tmp_path):
    path = tmp_path / "scene.mcap"
    names = ["MidHip", "Neck", "Nose"]
    points = np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.3], [np.nan, np.nan, np.nan]])
    capsule = {"shape": "capsule", "position": [0.0, 0.0, 0.0], "quaternion_wxyz": [0.7071068, 0.7071068, 0.0, 0.0],
               "size": [0.04, 0.04, 0.1], "color": [1, 0, 0, 1]}  # its axis along -y of the body
    mesh = {"shape": "mesh", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 2]]}
    with McapSink(path) as sink:
        sink.write_skeleton("/keypoints/input/skeleton", 0, names, points, [("MidHip", "Neck"), ("Neck", "Nose")],
                            (1.0, 0.5, 0.0, 1.0), entity_id="input")
        sink.write_scene("/scene/body", 0, [{"id": "body:hip", "frame_id": "hip", "primitives": [capsule, mesh]}])
        with pytest.raises(ValueError, match="shape"):
            sink.write_scene("/scene/body", 1, [{"id": "x", "frame_id": "hip", "primitives": [{"shape": "torus"}]}])
    [(_, skeleton)] = read_messages(path, "/keypoints/input/skeleton")
    [entity] = skeleton["entities"]
    assert entity["id"] == "input" and entity["frame_id"] == "world" and len(entity["spheres"]) == 2  # Nose unseen
    [line] = entity["lines"]
    assert len(line["points"]) == 2 and line["type"] == 2  # LINE_LIST: only the bone with both ends seen
    [(_, scene)] = read_messages(path, "/scene/body")
    [body] = scene["entities"]
    assert body["frame_id"] == "hip" and body["frame_locked"] is True
    assert len(body["cylinders"]) == 1 and len(body["triangles"]) == 1
    caps = sorted(round(s["pose"]["position"]["y"], 6) for s in body["spheres"])
    assert caps == [-0.05, 0.05]  # the caps at ±length/2 along the rotated axis
    assert body["triangles"][0]["indices"] == [0, 1, 2]


def test_canonical_touch_from_contacts():
    from egosim.bodymap import BodyMap, Bound, SurfaceLabel
    from egosim.touch_streams import frame_touch

    body_map = BodyMap(labels=(SurfaceLabel("belly", "5L", (Bound((1.0, 0.0, 0.0), lower=0.0),)),
                               SurfaceLabel("belly", "5R"), SurfaceLabel("l_hand", "7L")),
                       limbs={"LH": ("l_hand",)})
    message = {"contacts": [
        {"bodies": ["l_hand", "belly"], "points": [[0, 0, 0], [0.02, 0, 0]], "force": 0.5, "distance": -0.001},
        {"bodies": ["belly", "floor"], "points": [[-0.02, 0, 0], [0, 0, 0]], "force": 2.0},
        {"bodies": ["l_hand", "belly"], "points": [[0, 0, 0], [0.02, 0, 0]], "force": None, "distance": 0.009},
    ]}  # the third is a near contact (9 mm apart): not a touch
    regions, locations, points = frame_touch(message, body_map)
    assert regions["torso"] == 2.5 and regions["left_arm"] == 0.5 and regions["total"] == 2.5
    assert regions["contacts"] == 2 and regions["self_contacts"] == 1
    force = dict(zip(locations["locations"], locations["force"], strict=True))
    assert force["5L"] == 0.5 and force["5R"] == 2.0 and force["7L"] == 0.5
    assert sum(locations["touched"]) == 3
    assert sorted(points) == ["belly", "l_hand"] and len(points["belly"]) == 2


def test_raw_option_writes_foxglove_raw_images(tmp_path):
    from egosim.analysis.reader import decode_image

    rgb = np.zeros((4, 6, 3), np.uint8)
    rgb[:, :, 1] = 255
    with McapSink(tmp_path / "r.mcap", image_format="raw") as sink:
        sink.write_image("/vision/left", 0, rgb, "eye_left")
    assert _summary(tmp_path / "r.mcap")["/vision/left"][1].name == "foxglove.RawImage"
    [(_, image)] = read_messages(tmp_path / "r.mcap", "/vision/left")
    assert (image["width"], image["height"], image["encoding"], image["step"]) == (6, 4, "rgb8", 18)
    assert image["data"] == rgb.tobytes()
    np.testing.assert_allclose(decode_image(image), 0.587)  # the analysis reader takes it as written


def test_closed_sinks_leave_no_channels_behind(tmp_path):
    import foxglove.channel

    before = len(foxglove.channel._channels_by_id)
    for k in range(5):  # five jobs in one worker process
        with McapSink(tmp_path / f"{k}.mcap") as sink:
            sink.write_json("/touch/a", 0, {"k": k})
            sink.write_joint_states("/proprioception/joints", 0, ["a"], np.zeros(1))
    assert len(foxglove.channel._channels_by_id) == before
