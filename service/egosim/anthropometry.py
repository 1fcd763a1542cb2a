"""Age-typical infant body sizes (0–24 months), for what keypoints cannot measure.

Values: AnthroKids (NIST 1977) group means as fitted by MIMo v2's growth model, sampled at 0, 1, 3, 6, 12, 18
and 24 months (shared/reference/mimo.md §2); circumferences and breadths not tabulated there by age are scaled
from MIMo's 18-month reference values by the head/hip growth of the tabulated ones. All values in centimetres.
Between samples we interpolate linearly in log(age + 1), which follows the fitted a·ln(age + b) + c curves.
"""

from __future__ import annotations

import math

import numpy as np

AGES_MONTHS = np.array([0.0, 1.0, 3.0, 6.0, 12.0, 18.0, 24.0])

TABLE_CM: dict[str, tuple[float, ...]] = {
    "head_circumference": (34.4, 38.5, 41.5, 43.7, 45.9, 47.3, 48.3),
    "hip_breadth": (9.8, 13.1, 14.6, 15.6, 16.6, 17.1, 17.6),
    "shoulder_elbow": (10.8, 11.2, 12.0, 12.9, 14.6, 15.8, 16.9),
    "elbow_hand": (14.6, 15.2, 16.3, 17.6, 19.6, 21.2, 22.5),
    "hand_length": (6.4, 6.8, 7.4, 8.0, 8.9, 9.5, 9.9),
    "rump_knee": (14.2, 14.6, 15.4, 16.7, 19.3, 21.8, 24.3),
    "knee_sole": (14.7, 15.3, 16.2, 17.6, 20.0, 22.2, 24.2),
    "foot_length": (8.1, 8.4, 9.0, 9.8, 11.1, 12.3, 13.2),
}

#: MIMo's 18-month reference sizes (cm) for measurements without an age table here.
REFERENCE_18M_CM: dict[str, float] = {
    "upper_arm_circumference": 14.7,
    "forearm_circumference": 14.5,
    "thigh_circumference": 24.4,
    "calf_circumference": 19.5,  # mid-calf, between thigh (24.4) and ankle; AnthroKids 18-month group mean ≈ 19–20
    "hand_breadth": 4.6,
    "fist_breadth": 5.5,
    "foot_breadth": 5.0,
}
#: Which tabulated measurement each untabulated one grows with.
GROWS_WITH = {
    "upper_arm_circumference": "shoulder_elbow",
    "forearm_circumference": "elbow_hand",
    "thigh_circumference": "rump_knee",
    "calf_circumference": "knee_sole",
    "hand_breadth": "hand_length",
    "fist_breadth": "hand_length",
    "foot_breadth": "foot_length",
}

MIN_AGE, MAX_AGE = 0.0, 24.0
DEFAULT_AGE_MONTHS = 6.0


def measurement_cm(name: str, age_months: float) -> float:
    """One anthropometric measurement (cm) at `age_months` in [0, 24]."""
    if not (MIN_AGE <= age_months <= MAX_AGE) or math.isnan(age_months):
        raise ValueError(f"age {age_months} months is outside the infant tables (0–24 months)")
    x = np.log(AGES_MONTHS + 1.0)
    xa = math.log(age_months + 1.0)
    if name in TABLE_CM:
        return float(np.interp(xa, x, TABLE_CM[name]))
    base = GROWS_WITH[name]
    growth = measurement_cm(base, age_months) / measurement_cm(base, 18.0)
    return REFERENCE_18M_CM[name] * growth


def all_measurements_cm(age_months: float) -> dict[str, float]:
    names = list(TABLE_CM) + list(REFERENCE_18M_CM)
    return {n: measurement_cm(n, age_months) for n in names}
