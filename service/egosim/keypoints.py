"""Canonical keypoints (CONTRACT §2): OpenPose BODY_25 names and order, bones and end effectors."""

from __future__ import annotations

BODY_25: tuple[str, ...] = (
    "Nose", "Neck", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist", "MidHip",
    "RHip", "RKnee", "RAnkle", "LHip", "LKnee", "LAnkle", "REye", "LEye", "REar", "LEar",
    "LBigToe", "LSmallToe", "LHeel", "RBigToe", "RSmallToe", "RHeel",
)  # fmt: skip
INDEX: dict[str, int] = {name: i for i, name in enumerate(BODY_25)}
N_KEYPOINTS = len(BODY_25)

#: End effectors for the relative orientation / velocity metrics (CONTRACT §4).
EFFECTORS: tuple[str, ...] = ("LWrist", "RWrist", "LAnkle", "RAnkle", "Nose")
ROOT = "MidHip"

#: Bones of the canonical skeleton (parent, child); used for calibration and drawing.
BONES: tuple[tuple[str, str], ...] = (
    ("MidHip", "Neck"), ("Neck", "Nose"), ("Nose", "REye"), ("Nose", "LEye"), ("REye", "REar"), ("LEye", "LEar"),
    ("Neck", "RShoulder"), ("RShoulder", "RElbow"), ("RElbow", "RWrist"),
    ("Neck", "LShoulder"), ("LShoulder", "LElbow"), ("LElbow", "LWrist"),
    ("MidHip", "RHip"), ("RHip", "RKnee"), ("RKnee", "RAnkle"),
    ("MidHip", "LHip"), ("LHip", "LKnee"), ("LKnee", "LAnkle"),
    ("RAnkle", "RHeel"), ("RAnkle", "RBigToe"), ("RBigToe", "RSmallToe"),
    ("LAnkle", "LHeel"), ("LAnkle", "LBigToe"), ("LBigToe", "LSmallToe"),
)  # fmt: skip


def mirror(name: str) -> str:
    """The same keypoint on the other side (`RWrist` -> `LWrist`); midline names map to themselves."""
    if name[:1] == "R" and name[1:2].isupper():
        return "L" + name[1:]
    if name[:1] == "L" and name[1:2].isupper():
        return "R" + name[1:]
    return name
