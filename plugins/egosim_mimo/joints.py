"""MIMo's joint set (newest mitten version: 49 hinges, 46 independent DoF), from shared/reference/mimo.md §1.3–1.4.

Axes are in the child-body frame. Paired joints are listed once with the right-side axis; the left side is the
mirror image (mirroring the y axis turns a hinge axis (x, y, z) into (-x, y, -z) in an unrotated frame, and our
arm frames are turned 180° about x, which keeps the same rule). Ranges and springrefs are in degrees; gear is
MIMo's 18-month maximum torque (N·m), scaled with the body by the model generator.
"""

from __future__ import annotations

from dataclasses import dataclass, replace


@dataclass(frozen=True)
class JointSpec:
    name: str  # without side prefix
    body: str  # without side prefix
    axis: tuple[float, float, float]  # right side (or midline)
    range_deg: tuple[float, float]
    stiffness: float
    damping: float
    springref_deg: float = 0.0
    armature: float = 0.001
    gear: float = 0.0  # 0 = no actuator
    ctrlrange: tuple[float, float] = (-1.0, 1.0)
    paired: bool = False  # exists on both sides
    #: slaved joints follow `master` with q = coef * q_master (MIMo uses tight fixed tendons for this)
    master: str = ""
    coef: float = 0.0


TRUNK = (
    JointSpec("hip_lean1", "lower_body", (1, 0, 0), (-14, 14), 3.38, 0.77, 0, 0.01, 7.25),
    JointSpec("hip_rot1", "lower_body", (0, 0, 1), (-18, 18), 1.45, 0.29, 0, 0.01, 3.63),
    JointSpec("hip_bend1", "lower_body", (0, 1, 0), (-17, 30.5), 2.2, 0.84, 0, 0.01, 10.58, (-1, 0.765)),
    JointSpec("hip_lean2", "upper_body", (1, 0, 0), (-27, 27), 1.69, 0.38, 0, 0.01, master="hip_lean1", coef=2.0),
    JointSpec("hip_rot2", "upper_body", (0, 0, 1), (-18, 18), 1.45, 0.29, 0, 0.01, master="hip_rot1", coef=1.0),
    JointSpec("hip_bend2", "upper_body", (0, 1, 0), (-17, 30.5), 2.2, 0.84, 0, 0.01, master="hip_bend1", coef=1.0),
    JointSpec("chest_lean", "chest", (1, 0, 0), (-9, 9), 1.69, 0.38, 0, 0.01, 0.72),
    JointSpec("chest_rot", "chest", (0, 0, 1), (-18, 18), 1.45, 0.29, 0, 0.01, 0.36),
)
HEAD = (
    JointSpec("head_swivel", "head", (0, 0, 1), (-111, 111), 0.23, 0.29, 0, 0.005, 1.8),
    JointSpec("head_tilt", "head", (0, 1, 0), (-70, 81), 0.45, 0.53, 0, 0.005, 3.3, (-1, 0.55)),
    JointSpec("head_tilt_side", "head", (1, 0, 0), (-70, 70), 0.37, 0.29, 0, 0.005, 1.8),
)
EYES = (
    JointSpec("eye_horizontal", "eye", (0, 0, -1), (-45, 45), 0.00065, 0.00042, 0, 0.0002, 0.0054, paired=True),
    JointSpec("eye_vertical", "eye", (0, -1, 0), (-47, 33), 0.00065, 0.00042, 0, 0.0002, 0.0054, paired=True),
    JointSpec("eye_torsional", "eye", (1, 0, 0), (-8, 8), 0.00267, 0.00042, 0, 0.0002, 0.0037, paired=True),
)
ARM = (
    JointSpec("shoulder_horizontal", "upper_arm", (0, 1, -4), (-28, 118), 0.09, 0.05, 0, 0.004, 1.8, paired=True),
    JointSpec("shoulder_ad_ab", "upper_arm", (-1, 0, 0), (-84, 183), 0.11, 0.10, 0, 0.004, 4.0, (-0.6875, 1), True),
    JointSpec("shoulder_rotation", "upper_arm", (0, 0, -1), (-99, 67), 0.12, 0.07, 0, 0.004, 2.5, (-1, 0.64), True),
    JointSpec("elbow", "lower_arm", (0, -1, 0), (-146, 5), 0.13, 0.11, -20, 0.002, 3.6, (-1, 0.83), True),
    JointSpec("hand1", "hand", (0, 0, -1), (-90, 90), 0.22, 0.03, -20, 0.001, 0.7, paired=True),
    JointSpec("hand2", "hand", (-1, 0, 0), (-92, 86), 0.33, 0.11, 0, 0.001, 1.24, (-1, 0.57), True),
    JointSpec("hand3", "hand", (0, 1, 0), (-53, 48), 0.38, 0.11, 0, 0.001, 0.95, (-0.87, 1), True),
    JointSpec("fingers", "fingers", (-1, 0, 0), (-160, 8), 0.017, 0.018, -40, 0.0001, 0.69, (-1, 0.33), True),
)
LEG = (
    JointSpec("hip1", "upper_leg", (0, 1, 0), (-133, 20), 1.72, 1.27, -10, 0.005, 8.0, paired=True),
    JointSpec("hip2", "upper_leg", (1, 0, 0), (-51, 17), 3.51, 1.99, 0, 0.005, 6.24, paired=True),
    JointSpec("hip3", "upper_leg", (0, 0, -1), (-32, 41), 2.16, 0.75, 0, 0.005, 3.54, (-0.75, 1), True),
    JointSpec("knee", "lower_leg", (0, -1, 0), (-145, 4), 1.63, 0.53, -30, 0.003, 10.0, (-0.65, 1), True),
    JointSpec("foot1", "foot", (0, -1, 0), (-63, 32), 1.29, 0.60, -10, 0.003, 3.78, (-1, 0.5), True),
    JointSpec("foot2", "foot", (1, 0, 0), (-33, 31), 0.96, 0.37, 0, 0.003, 1.16, (-0.91, 1), True),
    JointSpec("foot3", "foot", (0, 0, 1), (-20, 30), 1.15, 0.38, 0, 0.003, 1.2, paired=True),
    JointSpec("toes", "toes", (0, -1, 0), (-60, 80), 0.106, 0.04, 0, 0.0005, 0.33, (-1, 0.3), True),
)

ALL_SPECS: tuple[JointSpec, ...] = TRUNK + HEAD + EYES + ARM + LEG

#: Real keypoints need more than MIMo's trunk and shoulders (#11): a shoulder girdle that lifts and brings
#: forward the shoulder against the trunk (sternoclavicular elevation and protraction, pivoting at the medial
#: end of the clavicle: `model.clavicle_pivot`), ahead of the shoulder joints on the same body so those turn
#: with it. Ranges are adult clinical sternoclavicular ranges (elevation ≈ 40°, depression ≈ 10°, protraction
#: ≈ 15–20°, retraction ≈ 25–30°; no infant table exists in shared/reference); stiffness and gear are our
#: estimates, between MIMo's shoulder and trunk values.
GIRDLE = (
    JointSpec("shoulder_elevation", "upper_arm", (-1, 0, 0), (-10, 40), 0.5, 0.1, 0, 0.004, 2.0, paired=True),
    JointSpec("shoulder_protraction", "upper_arm", (0, 0, -1), (-25, 20), 0.5, 0.1, 0, 0.004, 2.0, paired=True),
)
#: "mimo": MIMo's joints exactly (46 independent DoF); "extended" (the default): the girdle, and the upper trunk
#: (hip_lean2, hip_rot2, hip_bend2) no longer slaved to the lower, so thorax and lumbar spine bend apart
#: (MIMo couples them with tight tendons; each keeps its own range and takes its master's motor).
JOINT_SETS = ("extended", "mimo")


def joint_set(name: str) -> tuple[JointSpec, ...]:
    """The joint specs of a joint set, in model order."""
    if name == "mimo":
        return ALL_SPECS
    if name != "extended":
        raise ValueError(f"joint set {name!r} is not one of {JOINT_SETS}")
    gear = {s.name: s for s in TRUNK if not s.master}
    free_trunk = tuple(
        replace(s, master="", coef=0.0, gear=gear[s.master].gear, ctrlrange=gear[s.master].ctrlrange) if s.master else s
        for s in TRUNK
    )
    return free_trunk + HEAD + EYES + GIRDLE + ARM + LEG


#: MIMo's mass (kg) at 18 months, used to scale motor strength with body size.
REFERENCE_MASS_KG = 10.905


def mirrored_axis(axis: tuple[float, float, float]) -> tuple[float, float, float]:
    """The left-side axis of a paired joint."""
    x, y, z = axis
    return (-x, y, -z)


def side_name(spec: JointSpec, side: str) -> str:
    """Joint name with MIMo's naming: `robot:right_elbow`, `robot:hip_lean1`."""
    prefix = {"R": "right_", "L": "left_", "": ""}[side]
    return f"robot:{prefix}{spec.name}"


def body_name(spec: JointSpec, side: str) -> str:
    prefix = {"R": "right_", "L": "left_", "": ""}[side]
    return f"{prefix}{spec.body}"


def expanded(specs: tuple[JointSpec, ...] = ALL_SPECS) -> list[tuple[JointSpec, str]]:
    """Every hinge of `specs` with its side ("R", "L" or "" for midline), in model order."""
    out: list[tuple[JointSpec, str]] = []
    for spec in specs:
        out.extend([(spec, "R"), (spec, "L")] if spec.paired else [(spec, "")])
    return out
