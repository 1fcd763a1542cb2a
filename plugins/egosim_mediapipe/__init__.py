"""egosim's built-in pose estimator: Google's MediaPipe Pose 0.10.14 (BlazePose full, the model inside the wheel).

Light: importing this package imports nothing; `egosim_mediapipe.manifest` is what discovery loads, and
`egosim_mediapipe.estimator` (MediaPipe itself) is imported only when a video is processed.
"""
