"""MediaPipe Pose as an egosim pose estimator (imports MediaPipe; loaded only through the manifest).

Only `model_complexity=1` is used: its model (pose_landmark_full.tflite) and the detector ship inside the
mediapipe 0.10.14 wheel; complexity 0 and 2 download their model at first use, which egosim never does.
Landmarks come normalised to the image; x·W and y·H are taken as pixels (a half-pixel convention, which
MediaPipe does not document, would move points by 0.5 px, far below its error). Confidence is the landmark's
visibility.
"""

from __future__ import annotations

import warnings

import numpy as np
from egosim.errors import InputError
from egosim.io.skeletons import MEDIAPIPE_33, map_to_body25
from egosim.video.estimator import PoseEstimator, PoseFrame

from egosim_mediapipe.manifest import MANIFEST


class MediaPipePose(PoseEstimator):
    manifest = MANIFEST

    def __init__(self, options=None) -> None:
        super().__init__(options)
        from egosim.registry import native_stderr_captured

        for key in ("min_detection_confidence", "min_tracking_confidence"):
            value = self.options[key]
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not 0.0 <= value <= 1.0:
                raise InputError(f"pose estimator mediapipe: option {key} must be a number in [0, 1], got {value!r}")
        for key in ("static_image_mode", "smooth_landmarks"):
            if not isinstance(self.options[key], bool):
                raise InputError(f"pose estimator mediapipe: option {key} must be true or false")
        with native_stderr_captured():  # TensorFlow Lite's and glog's start-up lines
            from mediapipe.python.solutions import pose as mp_pose

            self._pose = mp_pose.Pose(
                static_image_mode=self.options["static_image_mode"],
                model_complexity=1,
                smooth_landmarks=self.options["smooth_landmarks"],
                enable_segmentation=False,
                min_detection_confidence=float(self.options["min_detection_confidence"]),
                min_tracking_confidence=float(self.options["min_tracking_confidence"]),
            )

    def process(self, rgb: np.ndarray, timestamp_s: float) -> PoseFrame | None:
        rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise InputError(f"pose estimator mediapipe: expected an (H, W, 3) RGB frame, got shape {rgb.shape}")
        with warnings.catch_warnings():  # protobuf's GetPrototype deprecation, raised inside MediaPipe 0.10.14
            warnings.filterwarnings("ignore", message=r"SymbolDatabase\.GetPrototype", category=UserWarning)
            result = self._pose.process(rgb)
        if result.pose_landmarks is None:
            return None
        h, w = rgb.shape[:2]
        lm = result.pose_landmarks.landmark
        xy = np.array([[p.x * w, p.y * h] for p in lm], dtype=np.float64)
        vis = np.clip(np.array([p.visibility for p in lm], dtype=np.float64), 0.0, 1.0)
        pixels, conf = map_to_body25(xy[None], vis[None], MEDIAPIPE_33.names, MEDIAPIPE_33.to_body25)
        return PoseFrame(pixels[0], conf[0])

    def close(self) -> None:
        pose = getattr(self, "_pose", None)
        if pose is not None:
            pose.close()
            self._pose = None
