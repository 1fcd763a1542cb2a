"""Body calibration: this infant's segment lengths from the data, age-typical sizes for the rest.

Every embodiment plugin receives a `BodyCalibration`. Lengths come from the median over frames of each bone
(robust to outliers and dropped keypoints); what keypoints cannot determine (limb radii, hand and foot
breadths, head size) comes from infant anthropometry at the given age (`egosim.anthropometry`), scaled by how
much this body's measured lengths differ from the age-typical ones, so adult-sized data gets adult-sized widths.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from egosim import anthropometry as anthro
from egosim.errors import InputError
from egosim.session import Session

#: Fewest frames in which both ends of a bone must be seen for its length to count as measured.
MIN_FRAMES_PER_BONE = 5

#: Calibration field -> the bones (both sides where paired) whose median length measures it.
MEASURED_BY: dict[str, tuple[tuple[str, str], ...]] = {
    "hip_width": (("RHip", "LHip"),),
    "shoulder_width": (("RShoulder", "LShoulder"),),
    "trunk_length": (("MidHip", "Neck"),),
    "neck_to_nose": (("Neck", "Nose"),),
    "upper_arm": (("RShoulder", "RElbow"), ("LShoulder", "LElbow")),
    "forearm": (("RElbow", "RWrist"), ("LElbow", "LWrist")),
    "thigh": (("RHip", "RKnee"), ("LHip", "LKnee")),
    "shank": (("RKnee", "RAnkle"), ("LKnee", "LAnkle")),
    "foot_length": (("RHeel", "RBigToe"), ("LHeel", "LBigToe")),
    "heel_height": (("RAnkle", "RHeel"), ("LAnkle", "LHeel")),
    "eye_distance": (("REye", "LEye"),),
    "ear_distance": (("REar", "LEar"),),
}


@dataclass
class BodyCalibration:
    """Body sizes in metres. `sources[field]` says where each came from: "data", "age" or "age-scaled"."""

    age_months: float
    hip_width: float
    shoulder_width: float
    trunk_length: float
    neck_to_nose: float
    upper_arm: float
    forearm: float
    thigh: float
    shank: float
    foot_length: float
    heel_height: float
    eye_distance: float
    ear_distance: float
    head_radius: float
    hand_length: float
    hand_width: float
    foot_width: float
    upper_arm_radius: float
    forearm_radius: float
    thigh_radius: float
    shank_radius: float
    #: measured lengths / age-typical lengths (1.0 when nothing was measured)
    size_factor: float = 1.0
    sources: dict[str, str] = field(default_factory=dict)
    #: median length (m) of every canonical bone seen often enough, keyed "A-B"
    bones: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BodyCalibration:
        return cls(**data)

    @classmethod
    def for_age(cls, age_months: float = anthro.DEFAULT_AGE_MONTHS) -> BodyCalibration:
        """An age-typical infant with no data (what plugins use to build a default model)."""
        return calibrate_from_bones({}, age_months)

    def scaled(self, factor: float) -> BodyCalibration:
        """Every length multiplied by `factor` (sources kept)."""
        data = self.to_dict()
        for key, value in data.items():
            if key not in ("age_months", "sources", "bones", "size_factor"):
                data[key] = value * factor
        data["bones"] = {k: v * factor for k, v in self.bones.items()}
        data["size_factor"] = self.size_factor * factor
        return BodyCalibration.from_dict(data)


def age_defaults(age_months: float) -> dict[str, float]:
    """Age-typical values (m) of every calibration field. The joint-centre fractions are our estimates."""
    m = {k: v / 100.0 for k, v in anthro.all_measurements_cm(age_months).items()}
    head_radius = m["head_circumference"] / (2 * math.pi)
    thigh_radius = m["thigh_circumference"] / (2 * math.pi)
    return {
        "hip_width": 0.62 * m["hip_breadth"],  # hip joint centres sit inside the trochanter breadth
        "shoulder_width": 1.0 * m["hip_breadth"],
        "trunk_length": 1.25 * m["hip_breadth"],
        "neck_to_nose": 1.1 * head_radius,
        "upper_arm": m["shoulder_elbow"],
        "forearm": m["elbow_hand"] - m["hand_length"],
        "thigh": m["rump_knee"] - thigh_radius,
        "shank": m["knee_sole"] - 0.35 * m["foot_length"],
        "foot_length": 0.85 * m["foot_length"],  # heel keypoint to big-toe keypoint
        "heel_height": 0.3 * m["foot_length"],
        "eye_distance": 0.45 * head_radius,
        "ear_distance": 1.7 * head_radius,
        "head_radius": head_radius,
        "hand_length": m["hand_length"],
        "hand_width": m["hand_breadth"],
        "foot_width": m["foot_breadth"],
        "upper_arm_radius": m["upper_arm_circumference"] / (2 * math.pi),
        "forearm_radius": m["forearm_circumference"] / (2 * math.pi),
        "thigh_radius": thigh_radius,
        "shank_radius": m["calf_circumference"] / (2 * math.pi),
    }


def bone_lengths(session: Session, min_confidence: float = 0.0) -> dict[str, float]:
    """Median length of every canonical bone pair in `MEASURED_BY` seen in enough frames."""
    valid = session.valid(min_confidence)
    out: dict[str, float] = {}
    pairs = {pair for pairs in MEASURED_BY.values() for pair in pairs}
    for a, b in sorted(pairs):
        if a not in session.names or b not in session.names:
            continue
        ia, ib = session.index(a), session.index(b)
        ok = valid[:, ia] & valid[:, ib]
        if ok.sum() < MIN_FRAMES_PER_BONE:
            continue
        lengths = np.linalg.norm(session.positions[ok, ia] - session.positions[ok, ib], axis=-1)
        length = float(np.median(lengths))
        if length > 1e-4:
            out[f"{a}-{b}"] = length
    return out


def calibrate(session: Session, age_months: float | None = None, min_confidence: float = 0.0) -> BodyCalibration:
    """Estimate a `BodyCalibration` from a whole session."""
    age = age_months if age_months is not None else session.subject.age_months
    return calibrate_from_bones(bone_lengths(session, min_confidence), age)


def calibrate_from_bones(bones: dict[str, float], age_months: float | None) -> BodyCalibration:
    age = anthro.DEFAULT_AGE_MONTHS if age_months is None else float(age_months)
    if not (anthro.MIN_AGE <= age <= anthro.MAX_AGE):
        raise InputError(f"age {age:g} months is outside 0–24; pass --age-months between 0 and 24")
    defaults = age_defaults(age)
    values: dict[str, float] = {}
    sources: dict[str, str] = {}
    for name, pairs in MEASURED_BY.items():
        seen = [bones[f"{a}-{b}"] for a, b in pairs if f"{a}-{b}" in bones]
        if seen:
            values[name] = float(np.mean(seen))
            sources[name] = "data"
    ratios = [values[n] / defaults[n] for n in values]
    size_factor = float(np.median(ratios)) if ratios else 1.0
    for name, default in defaults.items():
        if name not in values:
            values[name] = default * size_factor
            sources[name] = "age-scaled" if ratios else "age"
    return BodyCalibration(age_months=age, size_factor=size_factor, sources=sources, bones=dict(bones), **values)
