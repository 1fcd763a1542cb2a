"""The MediaPipe estimator's manifest (entry point ``egosim.pose_estimators: mediapipe``). Standard library only."""

from egosim.video.estimator import EstimatorManifest

MANIFEST = EstimatorManifest(
    name="mediapipe",
    version="0.10.14",
    runtime="egosim_mediapipe.estimator:MediaPipePose",
    display_name="MediaPipe Pose (BlazePose full)",
    description="Google MediaPipe 0.10.14 Pose, model_complexity=1 (pose_landmark_full.tflite, shipped in the "
    "wheel): one person, 33 landmarks mapped onto BODY_25 (Neck and MidHip as midpoints), tracking between frames",
    native_skeleton="mediapipe33",
    keypoints=("Nose", "Neck", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist", "MidHip", "RHip",
               "RKnee", "RAnkle", "LHip", "LKnee", "LAnkle", "REye", "LEye", "REar", "LEar", "LBigToe", "LHeel",
               "RBigToe", "RHeel"),  # fmt: skip
    requires=("mediapipe", "cv2"),
    default_options={
        "static_image_mode": False,  # False: detect once, then track the landmarks from frame to frame
        "smooth_landmarks": False,  # MediaPipe's landmark filter lags motion: 37.6 -> 35.6 mm on the Pose2Sim demo (docs/video.md)
        "min_detection_confidence": 0.5,
        "min_tracking_confidence": 0.5,
    },
    install_hint="run `scripts/dev setup` (it installs mediapipe==0.10.14 with --no-deps, see docs/video.md)",
)
