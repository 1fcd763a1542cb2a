"""The Foxglove layout shipped with egosim (`LAYOUT_PATH`, docs/formats.md "Viewing in Foxglove").

Import it in Foxglove (or Lichtblick) with *Layouts → Import from file*, then open a job's ``streams.mcap``:

- left, a 3D panel in the ``world`` frame: the body's geometry (``/scene/body``) moving with ``/tf``, the input
  (orange) and retargeted (blue) skeletons, the touch markers (``/touch/scene``) and a floor grid;
- right, top: both eyes (``/vision/left``, ``/vision/right``);
- right, below: plots of the vestibular signal, the canonical touch per region and the per-frame keypoint error.

The panel configurations are built with the SDK's own layout types (`foxglove.layouts`), so their keys are the
app's; the file is the app's import format (``configById`` + a ``layout`` split tree). `build_layout` makes it
and a test keeps the shipped file equal to it (`python -m egosim.foxglove_layout` rewrites it).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

LAYOUT_PATH = Path(__file__).with_name("layouts") / "egosim.foxglove-layout.json"

THREE_D, LEFT_EYE, RIGHT_EYE = "3D!egosim", "Image!left_eye", "Image!right_eye"
VESTIBULAR, TOUCH, ERROR = "Plot!vestibular", "Plot!touch", "Plot!error"

#: (panel id, title, [(message path, label)]) of the three plots.
PLOTS: tuple[tuple[str, str, tuple[tuple[str, str], ...]], ...] = (
    (VESTIBULAR, "Vestibular (head IMU)", (
        ("/vestibular/imu.linear_acceleration[0]", "acc x (m/s²)"),
        ("/vestibular/imu.linear_acceleration[1]", "acc y (m/s²)"),
        ("/vestibular/imu.linear_acceleration[2]", "acc z (m/s²)"),
        ("/vestibular/imu.angular_velocity[0]", "gyro x (rad/s)"),
        ("/vestibular/imu.angular_velocity[1]", "gyro y (rad/s)"),
        ("/vestibular/imu.angular_velocity[2]", "gyro z (rad/s)"),
    )),
    (TOUCH, "Touch per region (N)", tuple(
        (f"/touch/regions.{region}", region)
        for region in ("head", "torso", "left_arm", "right_arm", "left_leg", "right_leg"))),
    (ERROR, "Keypoint error (mm)", (("/keypoints/error.mean_mm", "mean input ↔ embodiment"),)),
)  # fmt: skip
SCENE_TOPICS = ("/scene/body", "/keypoints/input/skeleton", "/keypoints/retargeted/skeleton", "/touch/scene")


def _config(model: Any) -> dict[str, Any]:
    return json.loads(model.to_json())


def build_layout() -> dict[str, Any]:
    """The layout as the app imports it."""
    import foxglove.layouts as fl

    three_d = fl.ThreeDeeConfig(
        fixed_frame="world",
        follow_tf="world",
        camera_state=fl.ThreeDeeCameraState(distance=1.6, perspective=True, phi=55.0, theta_offset=45.0,
                                            target=(0.0, 0.0, 0.1), fovy=45.0, near=0.01, far=100.0),
        layers={"grid": fl.BaseRendererGridLayerSettings(visible=True, frame_id="world", size=4.0, divisions=40,
                                                          line_width=1.0, color="#7f7f7f80")},
        topics={topic: fl.BaseRendererSceneUpdateTopicSettings(visible=True) for topic in SCENE_TOPICS},
    )  # fmt: skip
    config_by_id: dict[str, Any] = {THREE_D: _config(three_d) | {"title": "Body, skeletons and touch"}}
    for panel, topic, title in ((LEFT_EYE, "/vision/left", "Left eye"), (RIGHT_EYE, "/vision/right", "Right eye")):
        config_by_id[panel] = _config(fl.ImageConfig(image_mode=fl.ImageModeConfig(image_topic=topic))) | {"title": title}
    for panel, title, paths in PLOTS:
        series = [fl.PlotSeries(value=path, label=label, enabled=True, timestamp_method="receiveTime")
                  for path, label in paths]  # fmt: skip
        config_by_id[panel] = _config(fl.PlotConfig(paths=series, show_legend=True)) | {"title": title}
    return {
        "configById": config_by_id,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {
            "direction": "row",
            "first": THREE_D,
            "second": {
                "direction": "column",
                "first": {"direction": "row", "first": LEFT_EYE, "second": RIGHT_EYE, "splitPercentage": 50},
                "second": {
                    "direction": "column",
                    "first": VESTIBULAR,
                    "second": {"direction": "column", "first": TOUCH, "second": ERROR, "splitPercentage": 55},
                    "splitPercentage": 38,
                },
                "splitPercentage": 34,
            },
            "splitPercentage": 55,
        },
    }


def layout_text() -> str:
    return json.dumps(build_layout(), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":  # rewrite the shipped file
    LAYOUT_PATH.parent.mkdir(exist_ok=True)
    LAYOUT_PATH.write_text(layout_text())
    print(LAYOUT_PATH)
