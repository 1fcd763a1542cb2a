"""The invariance analysis's options (docs/analysis.md explains each default). Standard library only: the API
validates a request's options without importing numpy."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

from egosim.errors import InputError

#: The seed paper's three sensory streams, the default feature set.
PAPER_MODALITIES: tuple[str, ...] = ("touch", "proprioception", "vision")
#: Every modality the reader can turn into window features.
MODALITIES: tuple[str, ...] = ("touch", "proprioception", "vision", "vestibular")
TOUCH_LOCATIONS = ("numbers", "all", "regions")
SHUFFLES = ("windows", "circular")


@dataclass(frozen=True)
class InvarianceOptions:
    window_s: float = 1.0  # window length, seconds
    overlap: float = 0.5  # fraction of a window shared with the next one (hop = window_s × (1 − overlap))
    modalities: tuple[str, ...] | None = None  # None: the paper's three, those every embodiment wrote
    touch_locations: str = "numbers"  # numbers: TinyTouch's 14 numbers per side; all: 32 locations; regions: 6
    touch_distance_m: float = 0.003  # a hand touches a location when it is this close (annotation's onset reach)
    vision_grid: int = 8  # grey grid per eye: vision_grid × vision_grid cells
    k_max: int = 50  # the index curve runs over K = 1 … k_max latent dimensions
    k_headline: int = 20  # K of the triangle and the headline index (the paper's plateau)
    neighbours: int = 1  # k of the kNN transfer: a hit when the same window is among the k nearest
    tolerance_windows: int = 0  # a hit may also be a window this many steps from the same one
    permutations: int = 1000  # shuffles of the permutation tests
    index_permutations: int = 200  # shuffles of the index's own test (each refits GPA: dearer than ρ's)
    curve_shuffles: int = 10  # shuffles per K for the index curve's shuffled baseline (0: none)
    shuffle: str = "windows"  # windows: any order (the paper); circular: a random rotation of the window order
    seed: int = 0
    reflection: bool = True  # GPA may mirror a latent space (PCA's component signs are arbitrary)
    gpa_iterations: int = 500
    gpa_tolerance: float = 1e-8

    def __post_init__(self) -> None:
        def bad(what: str) -> InputError:
            return InputError(f"invariance option {what}")

        if not (math.isfinite(self.window_s) and self.window_s > 0):
            raise bad(f"window_s={self.window_s!r} must be a positive number of seconds (default 1.0)")
        if not 0 <= self.overlap < 1:
            raise bad(f"overlap={self.overlap!r} must be in [0, 1) (a fraction of the window; default 0.5)")
        if self.modalities is not None:
            unknown = [m for m in self.modalities if m not in MODALITIES]
            if unknown or not self.modalities:
                raise bad(f"modalities={list(self.modalities)!r}: choose from {', '.join(MODALITIES)}")
        if self.touch_locations not in TOUCH_LOCATIONS:
            raise bad(f"touch_locations={self.touch_locations!r}: choose {', '.join(TOUCH_LOCATIONS)}")
        if not 0 <= self.touch_distance_m <= 0.01:
            raise bad(f"touch_distance_m={self.touch_distance_m!r} must be in [0, 0.01] m (how far embodiments "
                      "report near contacts)")  # fmt: skip
        if not 1 <= self.vision_grid <= 64:
            raise bad(f"vision_grid={self.vision_grid!r} must be 1…64 cells per side (default 8)")
        if self.k_max < 1 or self.k_headline < 1:
            raise bad(f"k_max={self.k_max!r} and k_headline={self.k_headline!r} must be ≥ 1")
        if self.neighbours < 1 or self.tolerance_windows < 0:
            raise bad(f"neighbours={self.neighbours!r} must be ≥ 1 and tolerance_windows={self.tolerance_windows!r} ≥ 0")
        if self.permutations < 1 or self.index_permutations < 0:
            raise bad(f"permutations={self.permutations!r} must be ≥ 1 (default 1000), index_permutations ≥ 0")
        if self.curve_shuffles < 0:
            raise bad(f"curve_shuffles={self.curve_shuffles!r} must be ≥ 0 (default 10)")
        if self.shuffle not in SHUFFLES:
            raise bad(f"shuffle={self.shuffle!r}: choose {', '.join(SHUFFLES)}")
        if self.gpa_iterations < 1 or not self.gpa_tolerance > 0:
            raise bad("gpa_iterations must be ≥ 1 and gpa_tolerance > 0")

    @property
    def hop_s(self) -> float:
        return self.window_s * (1.0 - self.overlap)

    @classmethod
    def from_dict(cls, options: Mapping[str, Any] | None) -> InvarianceOptions:
        """Options from JSON (the API's ``options``, the CLI's flags); unknown keys and wrong types are an
        `InputError` naming the known ones."""
        if options is None:
            return cls()
        if isinstance(options, InvarianceOptions):
            return options
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(options) - set(known))
        if unknown:
            raise InputError(f"unknown invariance option(s) {', '.join(unknown)}; known: {', '.join(known)}")
        values: dict[str, Any] = {}
        for key, raw in options.items():
            default = getattr(cls(), key)
            try:
                values[key] = _coerce(key, raw, default)
            except (TypeError, ValueError):
                raise InputError(f"invariance option {key}={raw!r} has the wrong type (default: {default!r})") from None
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["modalities"] = list(self.modalities) if self.modalities is not None else None
        return out


def _coerce(key: str, raw: Any, default: Any) -> Any:
    if key == "modalities":
        if raw is None:
            return None
        items = raw.split(",") if isinstance(raw, str) else list(raw)
        return tuple(str(m).strip() for m in items if str(m).strip())
    if isinstance(default, bool):
        if isinstance(raw, str):
            if raw.lower() in ("1", "true", "yes"):
                return True
            if raw.lower() in ("0", "false", "no"):
                return False
            raise ValueError(raw)
        if not isinstance(raw, bool):
            raise TypeError(raw)
        return raw
    if isinstance(default, int):
        return _int(raw)
    if isinstance(default, float):
        if isinstance(raw, bool):
            raise TypeError(raw)
        return float(raw)
    if not isinstance(raw, str):
        raise TypeError(raw)
    return raw


def _int(raw: Any) -> int:
    if isinstance(raw, bool):
        raise TypeError(raw)
    value = float(raw)
    if value != int(value):
        raise ValueError(raw)
    return int(value)
