"""The embodiment-plugin contract (CONTRACT §6). Deliberately light: no simulator, web or database imports.

A plugin is a distribution that registers, under the entry-point group ``egosim.embodiments``, a `Manifest`
object in a module that imports nothing heavier than this one::

    [project.entry-points."egosim.embodiments"]
    mimo = "egosim_mimo.manifest:MANIFEST"

The manifest names its runtime class as ``"package.module:Class"``; egosim imports it only when a job runs
(`Manifest.load`). The runtime class subclasses `Embodiment`:

1. ``__init__(calibration, options)`` builds the body for this infant (the pipeline has already calibrated it);
2. ``retarget(motion, progress)`` turns canonical keypoint targets into the embodiment's joint trajectory and its
   own keypoints (`Retargeted`);
3. ``replay(retargeted, modalities, sink, progress)`` simulates the first-person streams into ``sink``.

Behaviour annotation (CONTRACT §8; API version 2, optional): an embodiment with touch returns a `BodyMap` from
``body_map()`` (its bodies labelled with the canonical locations, and which bodies make up each touching limb)
and writes, per frame, its contacts on ``/touch/contacts`` (`CONTACTS_TOPIC`)::

    {"contacts": [{"bodies": ["left_hand", "lower_body"],          # the two bodies, names as in the body map
                   "points": [[x, y, z], [x, y, z]],              # the contact point in each body's own frame, m
                   "force": 0.8,                                  # normal force, N (null when it has none)
                   "taxels": [3, 5],                              # active sensors per body (null when none)
                   "distance": -0.0004}]}                         # signed surface distance, m (< 0: overlap)

Report contacts up to `REPORTED_DISTANCE_M` apart when you can (with their "distance"): annotation then holds a
touch through a few millimetres of tracking noise. Without "distance" a contact counts as touching.

and, when it has eyes, where its hands are seen on ``/vision/hands`` (`HAND_VIEW_TOPIC`)::

    {"eyes": {"left": {"LH": {"in_view": true, "occluded": false, "distance_m": 0.21, "area_px": 310.0}, "RH": …},
              "right": {…}}}

The pipeline turns both into self-touch and hand-regard annotations (`egosim.annotation`). API version 1
plugins (no body map) still load; they get no annotation.

Both may report where their time went as ``{"timings": {part: seconds}}`` in `Retargeted.details` and in the
dict ``replay`` returns (e.g. ``{"ik": 1.2, "dynamics": 3.4}``, ``{"vision": 2.1, "touch": 0.4}``): the report's
`timings` then show ``retarget:ik``, ``replay:vision``, … instead of one number per step (`egosim.timings`).

The pipeline (`egosim.pipeline`) does everything around it: import, cleaning, calibration, metrics, report.json,
the keypoint topics and the MCAP file. Third-party plugins run the conformance suite with one import
(`egosim.testing.conformance`).
"""

from __future__ import annotations

import abc
import importlib
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

from egosim.bodymap import BodyMap, Bound, SurfaceLabel  # noqa: F401 - part of the contract (light)
from egosim.options import Option, merge_declarations, option_problems, options_schema, resolve_options

if TYPE_CHECKING:  # numpy and the calibration are only needed by type checkers here
    import numpy as np

    from egosim.calibration import BodyCalibration

API_VERSION = 2
#: Versions this egosim loads: 2 added the optional body map and contact/hand-view streams, compatibly.
SUPPORTED_API_VERSIONS = (1, 2)
CONTACTS_TOPIC = "/touch/contacts"
#: Embodiments report near contacts out to this distance (m), with their "distance", so that annotation can
#: hold a touch through tracking noise (`egosim.annotation.events`).
REPORTED_DISTANCE_M = 0.01
HAND_VIEW_TOPIC = "/vision/hands"
ENTRY_POINT_GROUP = "egosim.embodiments"
MODALITIES: tuple[str, ...] = ("proprioception", "touch", "vision", "vestibular")


@dataclass(frozen=True)
class Manifest:
    """What the service knows about a plugin without importing its simulator."""

    name: str
    version: str
    runtime: str  # "package.module:Class", a subclass of Embodiment, imported lazily
    display_name: str = ""
    description: str = ""
    modalities: tuple[str, ...] = ()
    #: False for bodies that cannot be resized to the infant (iCub): metrics then scale by the hip-to-neck ratio.
    resizable: bool = True
    #: importable top-level modules the runtime needs; missing ones make the plugin's status "error"
    requires: tuple[str, ...] = ()
    #: the options jobs may set, declared (`Option`: type, default, range or choices, unit, description); the
    #: JSON Schema `options_schema()` is generated from them. After construction this holds every option,
    #: those only given in `default_options` included (their types inferred from the defaults).
    options: tuple[Option, ...] = ()
    #: option defaults (JSON-able). Derived from `options`; a manifest may give defaults alone (egosim < 0.2
    #: manifests do), each then an option of its default's type (`egosim.options.Option.inferred`).
    default_options: Mapping[str, Any] = field(default_factory=dict)
    api_version: int = API_VERSION

    def __post_init__(self) -> None:
        given = dict(self.default_options)
        merged = merge_declarations(tuple(self.options), given)
        object.__setattr__(self, "options", merged)
        object.__setattr__(self, "_given_defaults", given)
        object.__setattr__(self, "default_options", {o.name: o.default for o in merged if isinstance(o, Option)})
        unknown = set(self.modalities) - set(MODALITIES)
        if unknown:
            raise ValueError(f"plugin {self.name!r}: unknown modalities {sorted(unknown)}; choose from {MODALITIES}")
        if ":" not in self.runtime:
            raise ValueError(f"plugin {self.name!r}: runtime must be 'package.module:Class', got {self.runtime!r}")

    def load(self) -> type[Embodiment]:
        """Import the runtime class (this is where the simulator gets imported)."""
        module_name, _, attr = self.runtime.partition(":")
        cls = getattr(importlib.import_module(module_name), attr)
        if not (isinstance(cls, type) and issubclass(cls, Embodiment)):
            raise TypeError(f"plugin {self.name!r}: {self.runtime} is not an egosim.plugin.Embodiment subclass")
        return cls

    def option_problems(self) -> list[str]:
        """Inconsistent option declarations (a default outside its range, an unknown type, a name twice, ...):
        the registry lists such a plugin as "error" and the conformance kit fails it."""
        return option_problems(self.options, self._given_defaults)  # type: ignore[attr-defined]

    def options_schema(self) -> dict[str, Any]:
        """The JSON Schema (2020-12 / OpenAPI 3.1) of a job's ``options`` for this plugin."""
        return options_schema(self.options)

    def resolve_options(self, options: Mapping[str, Any] | None) -> tuple[dict[str, Any], list[str]]:
        """`options` checked against the declarations (InputError naming the option and what it takes), with
        deprecated names mapped to the current ones: (the options, the deprecation warnings)."""
        resolved = resolve_options(options, self)
        return resolved.values, resolved.warnings

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "version": self.version,
            "display_name": self.display_name or self.name,
            "description": self.description,
            "modalities": list(self.modalities),
            "resizable": self.resizable,
            "api_version": self.api_version,
            "default_options": dict(self.default_options),
            "options": [o.to_dict() for o in self.options],
        }


class Progress(Protocol):
    """Progress callback: fraction in [0, 1] of the current step, optional message."""

    def __call__(self, fraction: float, message: str = "") -> None: ...


def no_progress(fraction: float, message: str = "") -> None:
    """A `Progress` that ignores everything."""


@dataclass
class Motion:
    """Retargeting targets: the cleaned canonical session."""

    positions: np.ndarray  # (T, 25, 3) metres, z up, NaN = missing, BODY_25 order
    confidence: np.ndarray  # (T, 25); treat <= min_confidence as missing
    timestamps: np.ndarray  # (T,) seconds
    fps: float
    names: tuple[str, ...]
    min_confidence: float = 0.0


@dataclass
class Retargeted:
    """What `Embodiment.retarget` returns."""

    #: (T, 25, 3) the embodiment's own keypoints in canonical order, world frame, metres; NaN where it has none
    keypoints: np.ndarray
    joint_names: list[str]
    #: (T, J) joint coordinates (rad for hinges, m for slides) in `joint_names` order
    joint_positions: np.ndarray
    #: (T, 7) root pose, position xyz + quaternion wxyz, world frame; None for a fixed base
    root_poses: np.ndarray | None = None
    #: (T,) number of joints within the safety margin of a limit (quality flags)
    limit_hits: np.ndarray | None = None
    #: JSON-able summary numbers merged into report.json under "embodiment" (e.g. iterations, tracking error)
    details: dict[str, Any] = field(default_factory=dict)
    #: anything the plugin wants to hand from retarget to replay (not serialised)
    state: dict[str, Any] = field(default_factory=dict)


class StreamSink(Protocol):
    """Where `replay` writes streams (implemented by `egosim.streams.McapSink`). Times are ns since session start.

    Topics must start with a modality prefix (CONTRACT §7): /proprioception/, /touch/, /vision/, /vestibular/,
    /keypoints/, /annotations/ or /tf.
    """

    def write_transforms(
        self,
        log_time_ns: int,
        parents: Sequence[str],
        children: Sequence[str],
        translations: np.ndarray,  # (N, 3) metres
        quaternions_wxyz: np.ndarray,  # (N, 4)
    ) -> None: ...

    def write_json(self, topic: str, log_time_ns: int, message: Mapping[str, Any], schema_name: str | None = None) -> None: ...

    def write_image(self, topic: str, log_time_ns: int, rgb: np.ndarray, frame_id: str) -> None: ...

    def write_joint_states(
        self,
        topic: str,
        log_time_ns: int,
        names: Sequence[str],
        positions: np.ndarray,
        velocities: np.ndarray | None = None,
        efforts: np.ndarray | None = None,
    ) -> None: ...


class Embodiment(abc.ABC):
    """Base class of every embodiment runtime. Subclasses set `manifest` and implement the two steps."""

    manifest: ClassVar[Manifest]

    def __init__(self, calibration: BodyCalibration, options: Mapping[str, Any] | None = None) -> None:
        self.calibration = calibration
        # the one validator (egosim.options): names, declared types, ranges and choices; InputError naming the
        # option. Deprecated names are mapped to the current ones (the pipeline reports them in the report).
        given, deprecated = self.manifest.resolve_options(options)
        for line in deprecated:
            warnings.warn(line, DeprecationWarning, stacklevel=2)
        self.options = {**self.manifest.default_options, **given}

    @abc.abstractmethod
    def retarget(self, motion: Motion, progress: Progress = no_progress) -> Retargeted:
        """Per-frame joint trajectory and embodiment keypoints for the targets."""

    @abc.abstractmethod
    def replay(
        self,
        retargeted: Retargeted,
        modalities: Sequence[str],
        sink: StreamSink,
        progress: Progress = no_progress,
    ) -> dict[str, Any]:
        """Simulate the requested modalities into `sink`; return JSON-able report details (may be empty)."""

    def body_map(self) -> BodyMap | None:
        """This body's surface labelled with the canonical locations (API version 2); None: no annotation."""
        return None

    def scene(self, retargeted: Retargeted) -> Sequence[Mapping[str, Any]] | None:
        """This body's geometry for Foxglove's 3D panel (``/scene/body``), called after `replay`: entities as
        `egosim.streams.McapSink.write_scene` takes them, each in the ``/tf`` frame of its body so it moves with
        it (`egosim.scene.mujoco_entities` builds them from a MuJoCo model). None (the default): no geometry."""
        return None

    def close(self) -> None:  # noqa: B027 - optional hook, deliberately not abstract
        """Release simulator resources (called by the pipeline in all cases)."""
