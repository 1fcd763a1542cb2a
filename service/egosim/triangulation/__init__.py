"""Multi-view triangulation: calibrated cameras + per-camera 2D keypoints -> a 3D session (metres, z up).

Public API:
- `triangulate_views(calibration_path, view_paths, fps=None, min_confidence=0.3, max_reprojection_px=15.0,
  up_axis=None) -> (Session, TriangulationReport)` — what `egosim triangulate` runs.
- `triangulate(points2d (C,T,K,2), confidence (C,T,K), cameras) -> (points3d (T,K,3), errors (T,K) px)`.
- `triangulate_people(calibration_path, view_paths, ...) -> People` — several people in view: every person
  associated across cameras and frames and triangulated from their own views; `People.choose("auto"|"infant"|
  "all"|N)` picks who is retargeted (`triangulate_views(..., person=...)` returns that one).
- `associate(pixels (C,T,P,K,2), confidence (C,T,P,K), cameras, fps) -> Association` — who is who.
- `load_calibration(path) -> CameraSet`, `Camera` (projection, distortion, undistortion).
See docs/triangulation.md.
"""

from egosim.triangulation.association import Association, associate
from egosim.triangulation.camera_files import CameraSet, load_calibration, save_calibration
from egosim.triangulation.cameras import Camera, rodrigues
from egosim.triangulation.dlt import Triangulation, triangulate, triangulate_detailed
from egosim.triangulation.people import People, Person
from egosim.triangulation.report import TriangulationReport
from egosim.triangulation.views import match_cameras, triangulate_people, triangulate_views

__all__ = [
    "Association",
    "Camera",
    "CameraSet",
    "Triangulation",
    "People",
    "Person",
    "TriangulationReport",
    "associate",
    "load_calibration",
    "match_cameras",
    "rodrigues",
    "save_calibration",
    "triangulate",
    "triangulate_detailed",
    "triangulate_people",
    "triangulate_views",
]
