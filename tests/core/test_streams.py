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
