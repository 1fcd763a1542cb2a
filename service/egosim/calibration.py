"""Body calibration: this infant's segment lengths from the data, age-typical sizes for the rest.

Every embodiment plugin receives a `BodyCalibration`. Lengths come from each bone's confidence-weighted
median over the frames where both ends are seen, after rejecting outlying frames (beyond OUTLIER_MADS robust
standard deviations): robust to glitches and dropped keypoints, and usable from a single frame. What keypoints
cannot determine (limb radii, hand and foot breadths, head size) comes from infant anthropometry at the given
age (`egosim.anthropometry`), scaled by how much this body's measured lengths differ from the age-typical ones,
so adult-sized data gets adult-sized widths. `uncertainty` says how well each measured value is determined.
A measured length is used as measured, even from one frame: pulling it towards age-typical proportions helped
on our synthetic sample (made from those proportions) and cost 2–8× the error on real captures.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from egosim import anthropometry as anthro
from egosim.errors import InputError
from egosim.face import measure_face
from egosim.session import Session
from egosim.stats import weighted_median

#: Fewest frames in which both ends of a bone must be seen for its length to count as measured (a session
#: shorter than twice this needs half its frames: a single frame is enough for a one-frame session).
MIN_FRAMES_PER_BONE = 5
#: Frames whose bone length is farther than this many robust standard deviations (1.4826 · MAD) from the median
#: are outliers (a swapped or misdetected keypoint) and are left out.
OUTLIER_MADS = 4.0
#: Frame-to-frame variation of a bone's measured length assumed where a session is too short (< 3 frames) to
#: show its own: 5% of the length, typical of markerless keypoints (our estimate).
SHORT_SESSION_BONE_CV = 0.05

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

#: Landmarks on each foot (one rigid part: the toes barely bend against it in these keypoints) and every pair
#: of them, measured per side; `BodyCalibration.foot` holds their side-averaged distances.
FOOT_LANDMARKS = ("Ankle", "Heel", "BigToe", "SmallToe")
FOOT_PAIRS: tuple[tuple[str, str], ...] = tuple(
    (a, b) for i, a in enumerate(FOOT_LANDMARKS) for b in FOOT_LANDMARKS[i + 1 :]
)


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
    #: per measured field: standard deviation of its value (m), from the spread of its bones over frames
    uncertainty: dict[str, float] = field(default_factory=dict)
    #: per bone "A-B": frames used (outliers left out; "face": frames of the face template) and the
    #: frame-to-frame robust standard deviation (m)
    bone_frames: dict[str, int] = field(default_factory=dict)
    bone_spread: dict[str, float] = field(default_factory=dict)
    #: this person's face template (m, `egosim.face`): nose and eyes relative to the ears; {} when the data
    #: does not show all five face landmarks together
    face: dict[str, float] = field(default_factory=dict)
    #: distances (m) between the foot's landmarks, keyed "Ankle-BigToe" etc. (FOOT_PAIRS), mean of the sides
    #: measured; {} when the data shows none (embodiments lay their feet out with `egosim.layout`)
    foot: dict[str, float] = field(default_factory=dict)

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
        """Every length multiplied by `factor` (sources, frame counts and weights kept)."""
        data = self.to_dict()
        for key, value in data.items():
            if isinstance(value, float) and key not in ("age_months", "size_factor"):
                data[key] = value * factor
        for key in ("bones", "bone_spread", "uncertainty", "face", "foot"):
            data[key] = {k: v * factor for k, v in data[key].items()}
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


@dataclass
class BoneMeasurement:
    length: float  # m, confidence-weighted median over the inlier frames
    frames: int  # frames used
    spread: float  # m, robust standard deviation of the length over those frames (0 from one frame)


def measure_bone(lengths: np.ndarray, weights: np.ndarray) -> BoneMeasurement:
    """Robust length of one bone from its per-frame lengths and weights (detector confidences)."""
    median = float(np.median(lengths))
    mad_sd = 1.4826 * float(np.median(np.abs(lengths - median)))
    keep = np.abs(lengths - median) <= OUTLIER_MADS * mad_sd if mad_sd > 0 else np.ones(len(lengths), dtype=bool)
    kept, w = lengths[keep], weights[keep]
    length = weighted_median(kept, w)
    spread = 1.4826 * float(np.median(np.abs(kept - np.median(kept)))) if len(kept) > 2 else 0.0
    return BoneMeasurement(length, int(keep.sum()), spread)


def frames_needed(n_frames: int) -> int:
    """Frames that must show a measurement for it to count (MIN_FRAMES_PER_BONE, fewer in a short session)."""
    return min(MIN_FRAMES_PER_BONE, max(1, n_frames // 2))


#: Keypoints a tracker may not give that every embodiment defines as a midpoint: where one is missing in a frame
#: and both of its ends are seen, the calibration measures from that midpoint (a 13-keypoint COCO-style pose
#: still gives the trunk length and the neck-to-nose distance).
MIDPOINTS = {"MidHip": ("RHip", "LHip"), "Neck": ("RShoulder", "LShoulder")}


def with_midpoints(
    positions: np.ndarray, confidence: np.ndarray, valid: np.ndarray, names: list[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Copies of (positions, confidence, valid) with MIDPOINTS filled in where missing and both ends seen."""
    positions, confidence, valid = positions.copy(), confidence.copy(), valid.copy()
    for name, (a, b) in MIDPOINTS.items():
        if name not in names or a not in names or b not in names:
            continue
        k, ia, ib = names.index(name), names.index(a), names.index(b)
        fill = ~valid[:, k] & valid[:, ia] & valid[:, ib]
        positions[fill, k] = (positions[fill, ia] + positions[fill, ib]) / 2
        confidence[fill, k] = np.minimum(confidence[fill, ia], confidence[fill, ib])
        valid[fill, k] = True
    return positions, confidence, valid


def bone_measurements(session: Session, min_confidence: float = 0.0) -> dict[str, BoneMeasurement]:
    """Robust length of every canonical bone pair in `MEASURED_BY` seen in enough frames (MidHip and Neck
    standing in as midpoints where the data lacks them, `MIDPOINTS`)."""
    names = list(session.names)
    positions, confidence, valid = with_midpoints(
        session.positions, session.confidence, session.valid(min_confidence), names
    )
    needed = frames_needed(session.n_frames)
    out: dict[str, BoneMeasurement] = {}
    pairs = {pair for pairs in MEASURED_BY.values() for pair in pairs}
    pairs |= {(side + a, side + b) for side in "RL" for a, b in FOOT_PAIRS}
    for a, b in sorted(pairs):
        if a not in session.names or b not in session.names:
            continue
        ia, ib = names.index(a), names.index(b)
        ok = valid[:, ia] & valid[:, ib]
        if ok.sum() < needed:
            continue
        lengths = np.linalg.norm(positions[ok, ia] - positions[ok, ib], axis=-1)
        weights = np.minimum(confidence[ok, ia], confidence[ok, ib]).astype(float)
        measured = measure_bone(lengths, weights)
        if measured.length > 1e-4:
            out[f"{a}-{b}"] = measured
    return out


def calibrate(session: Session, age_months: float | None = None, min_confidence: float = 0.0) -> BodyCalibration:
    """Estimate a `BodyCalibration` from a session of any length (one frame included)."""
    age = age_months if age_months is not None else session.subject.age_months
    measured = bone_measurements(session, min_confidence)
    calibration = calibrate_from_bones(
        {k: m.length for k, m in measured.items()}, age, {k: _standard_error(m) for k, m in measured.items()}
    )
    calibration.bone_frames = {k: m.frames for k, m in measured.items()}
    calibration.bone_spread = {k: m.spread for k, m in measured.items()}
    face, frames = measure_face(
        session.positions,
        session.confidence,
        session.valid(min_confidence),
        session.names,
        frames_needed(session.n_frames),
    )
    if face:
        calibration.face = face
        calibration.sources["face"] = "data"
        calibration.bone_frames["face"] = frames
    return calibration


def foot_distances(bones: dict[str, float]) -> dict[str, float]:
    """Side-averaged distances between foot landmarks, from the per-side bones measured ("RAnkle-RHeel" ...)."""
    out = {}
    for a, b in FOOT_PAIRS:
        seen = [bones[f"{s}{a}-{s}{b}"] for s in "RL" if f"{s}{a}-{s}{b}" in bones]
        if seen:
            out[f"{a}-{b}"] = float(np.mean(seen))
    return out


def _standard_error(m: BoneMeasurement) -> float:
    """Standard error (m) of a bone's median length: ≈ 1.2533 σ/√n from its spread over frames, or from
    SHORT_SESSION_BONE_CV where too few frames show a spread."""
    sd = m.spread if m.frames >= 3 else SHORT_SESSION_BONE_CV * m.length
    return 1.2533 * sd / math.sqrt(m.frames)


def calibrate_from_bones(
    bones: dict[str, float], age_months: float | None, errors: dict[str, float] | None = None
) -> BodyCalibration:
    """A calibration from measured bone lengths (m, keyed "A-B"); `errors` (each bone's standard error, m) give
    each measured value's `uncertainty`."""
    age = anthro.DEFAULT_AGE_MONTHS if age_months is None else float(age_months)
    if not (anthro.MIN_AGE <= age <= anthro.MAX_AGE):
        raise InputError(f"age {age:g} months is outside 0–24; pass --age-months between 0 and 24")
    defaults = age_defaults(age)
    values: dict[str, float] = {}
    sources: dict[str, str] = {}
    uncertainty: dict[str, float] = {}
    for name, pairs in MEASURED_BY.items():
        seen = [f"{a}-{b}" for a, b in pairs if f"{a}-{b}" in bones]
        if seen:
            values[name] = float(np.mean([bones[k] for k in seen]))
            sources[name] = "data"
            if errors is not None:  # the mean of its bones' lengths
                uncertainty[name] = math.sqrt(sum(errors[k] ** 2 for k in seen)) / len(seen)
    ratios = [values[n] / defaults[n] for n in values]
    size_factor = float(np.median(ratios)) if ratios else 1.0
    for name, default in defaults.items():
        if name not in values:
            values[name] = default * size_factor
            sources[name] = "age-scaled" if ratios else "age"
    foot = foot_distances(bones)
    if foot:
        sources["foot"] = "data"
    return BodyCalibration(
        age_months=age,
        size_factor=size_factor,
        sources=sources,
        bones=dict(bones),
        uncertainty=uncertainty,
        foot=foot,
        **values,
    )
