"""From video: decoding (`egosim.video.decode`, PyAV), pose-estimator plugins (`egosim.video.estimator`, the
contract; `egosim.video.registry`, discovery through the entry-point group ``egosim.pose_estimators``), a video ->
a 2D session (`egosim.video.pose.estimate_video`), and several videos -> 3D (`egosim.video.multiview`: frame
synchronisation, left/right-swap repair, then the triangulation of `egosim.triangulation`). See docs/video.md.

This package's `__init__` imports nothing, so the contract module stays as light as `egosim.plugin`.
"""
