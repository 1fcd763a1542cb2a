"""Multi-view triangulation: calibrated cameras + per-camera 2D keypoints -> a 3D session (metres, z up).

Public API:
- `triangulate_views(calibration_path, view_paths, fps=None, min_confidence=0.3, max_reprojection_px=15.0,
  up_axis=None) -> (Session, TriangulationReport)` — what `egosim triangulate` runs.
- `triangulate(points2d (C,T,K,2), confidence (C,T,K), cameras) -> (points3d (T,K,3), errors (T,K) px)`.
- `load_calibration(path) -> CameraSet`, `Camera` (projection, distortion, undistortion).
See docs/triangulation.md.
"""

from egosim.triangulation.camera_files import CameraSet, load_calibration, save_calibration
from egosim.triangulation.cameras import Camera, rodrigues
from egosim.triangulation.dlt import Triangulation, triangulate, triangulate_detailed
from egosim.triangulation.report import TriangulationReport
from egosim.triangulation.views import match_cameras, triangulate_views

__all__ = [
    "Camera",
    "CameraSet",
    "Triangulation",
    "TriangulationReport",
    "load_calibration",
    "match_cameras",
    "rodrigues",
    "save_calibration",
    "triangulate",
    "triangulate_detailed",
    "triangulate_views",
]
