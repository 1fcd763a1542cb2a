"""The shipped Foxglove layout: in sync with its builder, and every topic and plotted field it names exists."""

import json
import re

from egosim import foxglove_layout as fl
from egosim.stream_schemas import SCHEMAS
from egosim.streams import BODY_SCENE_TOPIC, TOPIC_SCHEMAS
from egosim.touch_streams import REGIONS_TOPIC, SCENE_TOPIC

#: the JSON topics the layout plots and their schemas (the pipeline and plugins write them by these names)
PLOTTED = {**TOPIC_SCHEMAS, REGIONS_TOPIC: "egosim.TouchRegions", "/keypoints/error": "egosim.KeypointError"}


def _panels(tree):
    if isinstance(tree, str):
        return [tree]
    return _panels(tree["first"]) + _panels(tree["second"])


def test_shipped_file_is_the_builders_output():
    assert fl.LAYOUT_PATH.read_text() == fl.layout_text(), "rerun `python -m egosim.foxglove_layout`"


def test_layout_tree_uses_every_panel_once():
    layout = json.loads(fl.LAYOUT_PATH.read_text())
    panels = _panels(layout["layout"])
    assert sorted(panels) == sorted(layout["configById"]) and len(set(panels)) == 6
    assert {p.split("!")[0] for p in panels} == {"3D", "Image", "Plot"}


def test_plotted_paths_name_fields_of_their_schemas():
    layout = json.loads(fl.LAYOUT_PATH.read_text())
    paths = [s["value"] for p, c in layout["configById"].items() if p.startswith("Plot!") for s in c["paths"]]
    assert len(paths) == 6 + 6 + 1
    for path in paths:
        topic, field = re.fullmatch(r"(/[a-z_/]+)\.([a-z_]+)(?:\[\d\])?", path).groups()
        assert field in SCHEMAS[PLOTTED[topic]]["properties"], path


def test_scene_and_image_topics_are_the_streams_ones():
    layout = json.loads(fl.LAYOUT_PATH.read_text())
    three_d = layout["configById"][fl.THREE_D]
    assert set(three_d["topics"]) == {BODY_SCENE_TOPIC, SCENE_TOPIC, "/keypoints/input/skeleton",
                                      "/keypoints/retargeted/skeleton"}
    assert three_d["fixedFrame"] == "world"
    eyes = {layout["configById"][p]["imageMode"]["imageTopic"] for p in (fl.LEFT_EYE, fl.RIGHT_EYE)}
    assert eyes == {"/vision/left", "/vision/right"}
