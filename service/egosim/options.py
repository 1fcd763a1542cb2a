"""Plugin options with a schema, and the one validator every door uses (standard library only).

A manifest declares each option as an `Option` (type, default, range or choices, unit, description, deprecated
former names)::

    Option("bone_scale", 1.0, "scales every segment", exclusive_minimum=0.0, maximum=10.0, unit="1")

`Manifest.options_schema()` turns them into a JSON Schema (draft 2020-12, the OpenAPI 3.1 dialect), published in
``GET /api/v1/plugins`` and the OpenAPI document. A manifest with only ``default_options`` still works: each
option's type is inferred from its default (`Option.inferred`: a float option takes ints too, an int option only
integers, bool only true/false, a string option strings, and numbers too when its default is "auto"; an option
whose default is null takes any JSON scalar).

`resolve_options` is the validator behind the CLI (exit 2, one line), the API (422 naming the option), batches
and `Embodiment.__init__`: known names (deprecated aliases mapped to the current name, with a warning), the
declared type, range and choices, finite numbers within `MAX_MAGNITUDE`, bounded strings and lists, and the
whole options object at most `MAX_OPTIONS_BYTES` of JSON. `option_problems` is what the conformance kit and the
registry check a manifest's declarations with (a default outside its own range, an unknown type, ...).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import KW_ONLY, dataclass, field
from typing import Any

from egosim.errors import InputError

MAX_OPTIONS_BYTES = 64 * 1024
MAX_MAGNITUDE = 1e9
MAX_STRING = 1000
MAX_ITEMS = 1000
MAX_DEPTH = 4
#: a string default that stands for "choose for me"; such options also take a number (e.g. a cutoff in Hz)
AUTO = "auto"
#: the JSON types an option may have (JSON Schema names); "null" is `Option.nullable`
TYPES = ("boolean", "integer", "number", "string", "array", "object")
_SCALARS = ("boolean", "integer", "number", "string")


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _g(value: float) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


# -- plain bounded JSON (every value, whatever its declared type) ----------------------------------------
def _finite(name: str, value: int | float) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise InputError(f"option {name} must be a finite number, got {value!r}")
    if abs(value) > MAX_MAGNITUDE:
        raise InputError(f"option {name}={_short(value)} is out of range: at most {MAX_MAGNITUDE:g} in magnitude")


def _string(name: str, value: str) -> None:
    if len(value) > MAX_STRING:
        raise InputError(f"option {name} is a string of {len(value)} characters; at most {MAX_STRING}")
    if "\x00" in value:
        raise InputError(f"option {name} contains a NUL character")


def _any_json(name: str, value: Any, depth: int = 0) -> None:
    """Plain, bounded JSON: finite numbers, short strings, short lists and objects, not too deep."""
    if depth > MAX_DEPTH:
        raise InputError(f"option {name} is nested more than {MAX_DEPTH} levels deep")
    if value is None or isinstance(value, bool):
        return
    if isinstance(value, int | float):
        _finite(name, value)
    elif isinstance(value, str):
        _string(name, value)
    elif isinstance(value, list | tuple):
        if len(value) > MAX_ITEMS:
            raise InputError(f"option {name} has {len(value)} items; at most {MAX_ITEMS}")
        for item in value:
            _any_json(name, item, depth + 1)
    elif isinstance(value, Mapping):
        if len(value) > MAX_ITEMS:
            raise InputError(f"option {name} has {len(value)} entries; at most {MAX_ITEMS}")
        for key, item in value.items():
            if not isinstance(key, str):
                raise InputError(f"option {name} has a key that is not a string")
            _string(name, key)
            _any_json(f"{name}.{key}"[:100], item, depth + 1)
    else:
        raise InputError(f"option {name} has a value of type {type(value).__name__}, which is not JSON")


def _json_type(value: Any) -> str | None:
    """The JSON type of a Python value ("integer" for ints, "number" for floats), None for null or non-JSON."""
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list | tuple):
        return "array"
    if isinstance(value, Mapping):
        return "object"
    return None


# -- the declarative form ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Option:
    """One plugin option: its name, default, type, range or choices, unit and description.

    `type` is a JSON type from `TYPES` or a tuple of them ("" infers it from the default, as `inferred` does).
    "number" takes integers too. `minimum`/`maximum` (inclusive) and `exclusive_minimum`/`exclusive_maximum`
    bound numbers; `choices` lists the strings a string-typed option takes (any string when empty), e.g.
    ``type=("number", "string"), choices=("auto",)`` for a cutoff in Hz or "auto". `nullable`: null is a value
    too (say in the description what it means). `aliases`: former names, still accepted with a deprecation
    warning (an alias several options list sets each of them). `unit`: SI-style ("m", "Hz", "deg", "kg",
    "1" for a ratio); "" for none.
    """

    name: str
    default: Any
    description: str = ""
    _: KW_ONLY
    type: str | tuple[str, ...] = ""
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    exclusive_minimum: float | None = None
    exclusive_maximum: float | None = None
    choices: tuple[str, ...] = ()
    nullable: bool = False
    aliases: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        types = self.type if isinstance(self.type, tuple) else ((self.type,) if self.type else ())
        if not types:
            types = _inferred_types(self.default)
            if self.default is None:
                object.__setattr__(self, "nullable", True)
        object.__setattr__(self, "type", tuple(types))
        object.__setattr__(self, "choices", tuple(self.choices))
        object.__setattr__(self, "aliases", tuple(self.aliases))

    @property
    def types(self) -> tuple[str, ...]:
        return self.type if isinstance(self.type, tuple) else (self.type,)

    @classmethod
    def inferred(cls, name: str, default: Any) -> Option:
        """The option a bare ``default_options`` entry stands for (its type from the default, no range)."""
        return cls(name, default)

    # -- what it takes ---------------------------------------------------------------------------------------
    def _range_text(self) -> str:
        low, high = self.minimum, self.maximum
        low_open, high_open = low is None, high is None
        if low is None:
            low = self.exclusive_minimum
        if high is None:
            high = self.exclusive_maximum
        if low is not None and high is not None:
            return f" in {'(' if low_open else '['}{_g(low)}, {_g(high)}{')' if high_open else ']'}"
        if low is not None:
            return f" {'>' if low_open else '>='} {_g(low)}"
        if high is not None:
            return f" {'<' if high_open else '<='} {_g(high)}"
        return ""

    def accepts(self) -> str:
        """What this option takes, in words: 'a number in [0, 1] (Hz), "auto" or null'."""
        unit = f" ({self.unit})" if self.unit and self.unit != "1" else ""
        parts = []
        for t in self.types:
            if t == "number" or (t == "integer" and "number" not in self.types):
                parts.append(f"{'a number' if t == 'number' else 'an integer'}{self._range_text()}{unit}")
            elif t == "boolean":
                parts.append("true or false")
            elif t == "string":
                parts.append(" or ".join(f'"{c}"' for c in self.choices) if self.choices else "a string")
            elif t == "array":
                parts.append("a list")
            elif t == "object":
                parts.append("an object")
        if self.nullable:
            parts.append("null")
        return ", ".join(parts[:-1]) + (" or " if len(parts) > 1 else "") + parts[-1] if parts else "nothing"

    def check(self, value: Any, name: str | None = None) -> Any:
        """`value` for this option (given under `name`, default its own), as the plugin gets it; InputError naming
        it and what it takes. An integral float (64.0) is an integer, as in JSON Schema: it comes back as an int."""
        name = name or self.name
        _any_json(name, value)  # finite, bounded, plain JSON in every case
        if value is None:
            if not self.nullable:
                raise InputError(f"option {name} cannot be null; it must be {self.accepts()}")
            return value
        kind = _json_type(value)
        if kind == "number" and "integer" in self.types and "number" not in self.types and float(value).is_integer():
            value, kind = int(value), "integer"
        fits = kind in self.types or (kind == "integer" and "number" in self.types)
        if not fits:
            raise InputError(f"option {name} must be {self.accepts()}, got {_short(value)}")
        if kind in ("integer", "number"):
            low_ok = (self.minimum is None or value >= self.minimum) and (
                self.exclusive_minimum is None or value > self.exclusive_minimum)
            high_ok = (self.maximum is None or value <= self.maximum) and (
                self.exclusive_maximum is None or value < self.exclusive_maximum)
            if not (low_ok and high_ok):
                raise InputError(f"option {name}={_short(value)} is out of range: it must be {self.accepts()}")
        elif kind == "string" and self.choices and value not in self.choices:
            raise InputError(f"option {name}={_short(value)} is not a choice: it must be {self.accepts()}")
        return value

    # -- JSON Schema -------------------------------------------------------------------------------------------
    def schema(self) -> dict[str, Any]:
        """This option as a JSON Schema (2020-12 / OpenAPI 3.1); its unit under "x-unit"."""
        branches: list[dict[str, Any]] = []
        for t in self.types:
            if t == "integer" and "number" in self.types:
                continue
            branch: dict[str, Any] = {"type": t}
            if t in ("integer", "number"):
                for key, value in (("minimum", self.minimum), ("maximum", self.maximum),
                                   ("exclusiveMinimum", self.exclusive_minimum),
                                   ("exclusiveMaximum", self.exclusive_maximum)):
                    if value is not None:
                        branch[key] = value
            if t == "string" and self.choices:
                branch["enum"] = list(self.choices)
            branches.append(branch)
        if self.nullable:
            branches.append({"type": "null"})
        out: dict[str, Any] = branches[0] if len(branches) == 1 else {"anyOf": branches}
        out = {**out, "default": _plain(self.default)}
        if self.description:
            out["description"] = self.description
        if self.unit:
            out["x-unit"] = self.unit
        return out

    def to_dict(self) -> dict[str, Any]:
        """The declaration as plain JSON (what `egosim plugins --json` shows)."""
        data: dict[str, Any] = {"name": self.name, "type": list(self.types), "default": _plain(self.default)}
        for key in ("unit", "minimum", "maximum", "exclusive_minimum", "exclusive_maximum", "description"):
            value = getattr(self, key)
            if value not in (None, ""):
                data[key] = value
        if self.choices:
            data["choices"] = list(self.choices)
        if self.nullable:
            data["nullable"] = True
        if self.aliases:
            data["deprecated_aliases"] = list(self.aliases)
        return data

    def problems(self) -> list[str]:
        """What is wrong with this declaration (empty when it is consistent)."""
        out: list[str] = []
        where = f"option {self.name!r}"
        if not isinstance(self.name, str) or not self.name.isidentifier():
            out.append(f"{where}: a name must be an identifier (letters, digits, _)")
        unknown = [t for t in self.types if t not in TYPES]
        if unknown or not self.types:
            out.append(f"{where}: unknown type {unknown or self.type!r}; choose from {TYPES}")
            return out
        bounds = (self.minimum, self.maximum, self.exclusive_minimum, self.exclusive_maximum)
        if any(b is not None and (isinstance(b, bool) or not isinstance(b, int | float) or not math.isfinite(b))
               for b in bounds):
            out.append(f"{where}: range bounds must be finite numbers")
            return out
        if any(b is not None for b in bounds) and not {"integer", "number"} & set(self.types):
            out.append(f"{where}: a range needs a number or integer type, not {list(self.types)}")
        if self.minimum is not None and self.exclusive_minimum is not None:
            out.append(f"{where}: give minimum or exclusive_minimum, not both")
        if self.maximum is not None and self.exclusive_maximum is not None:
            out.append(f"{where}: give maximum or exclusive_maximum, not both")
        lows = [b for b in (self.minimum, self.exclusive_minimum) if b is not None]
        highs = [b for b in (self.maximum, self.exclusive_maximum) if b is not None]
        if lows and highs and max(lows) > min(highs):
            out.append(f"{where}: its range is empty ({self._range_text().strip()})")
        if self.choices and ("string" not in self.types or not all(isinstance(c, str) for c in self.choices)):
            out.append(f"{where}: choices are strings, for an option whose type includes \"string\"")
        if self.name in self.aliases:
            out.append(f"{where}: lists its own name among its aliases")
        if not isinstance(self.unit, str) or not isinstance(self.description, str):
            out.append(f"{where}: unit and description are strings")
        if not out:
            try:
                self.check(self.default)
            except InputError as exc:
                out.append(f"{where}: its default {_short(self.default)} does not fit its own declaration ({exc})")
        return out


def _inferred_types(default: Any) -> tuple[str, ...]:
    """The types a bare default stands for (module docstring)."""
    if default is None:
        return _SCALARS
    if isinstance(default, str) and default == AUTO:
        return ("string", "number")
    kind = _json_type(default)
    return (kind,) if kind else ("object",)


def _plain(value: Any) -> Any:
    """A default as JSON (tuples as lists)."""
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    return value


# -- a manifest's set of options ----------------------------------------------------------------------------
def merge_declarations(declared: Iterable[Option], defaults: Mapping[str, Any]) -> tuple[Option, ...]:
    """The declared options, then one inferred option for each default that none declares."""
    declared = tuple(declared)
    names = {getattr(o, "name", None) for o in declared}
    return declared + tuple(Option.inferred(k, v) for k, v in defaults.items() if k not in names)


def option_problems(options: Sequence[Option], defaults: Mapping[str, Any] | None = None) -> list[str]:
    """Every inconsistency in a manifest's declarations: each option's own (`Option.problems`), names or
    aliases used twice, and a ``default_options`` value that differs from the declared default."""
    out: list[str] = []
    seen: dict[str, str] = {}
    for o in options:
        if not isinstance(o, Option):
            out.append(f"{o!r} is not an egosim.plugin.Option")
            continue
        out += o.problems()
        if o.name in seen:
            out.append(f"option {o.name!r} is declared twice")
        seen[o.name] = "option"
    aliases = [(a, o) for o in options if isinstance(o, Option) for a in o.aliases]
    for alias, o in aliases:
        if seen.get(alias) == "option":
            out.append(f"option {o.name!r}: its alias {alias!r} is another option's name")
    for name, value in (defaults or {}).items():
        declared = next((o for o in options if isinstance(o, Option) and o.name == name), None)
        if declared is not None and _plain(declared.default) != _plain(value):
            out.append(f"option {name!r}: default_options says {_short(value)}, its Option {_short(declared.default)}")
    return out


def options_schema(options: Sequence[Option]) -> dict[str, Any]:
    """A JSON Schema of the whole ``options`` object (aliases as deprecated properties)."""
    properties: dict[str, Any] = {o.name: o.schema() for o in options}
    for alias, targets in _aliases(options).items():
        if alias not in properties:
            names = ", ".join(t.name for t in targets)
            properties[alias] = {**targets[0].schema(), "deprecated": True, "description": f"deprecated: use {names}"}
            properties[alias].pop("default", None)
    return {"type": "object", "properties": properties, "additionalProperties": False}


def _aliases(options: Sequence[Option]) -> dict[str, list[Option]]:
    out: dict[str, list[Option]] = {}
    for o in options:
        for alias in o.aliases:
            out.setdefault(alias, []).append(o)
    return out


@dataclass
class Resolved:
    """Options after `resolve_options`: current names only, and the deprecation warnings to show."""

    values: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def _as_options(spec: Any) -> tuple[Sequence[Option], str | None]:
    """Options from a Manifest (its `options`), a sequence of Option, or a bare defaults mapping."""
    if isinstance(spec, Mapping):
        return merge_declarations((), spec), None
    declared = getattr(spec, "options", None)
    if declared is not None:
        return tuple(declared), getattr(spec, "name", None)
    return tuple(spec), None


def resolve_options(options: Mapping[str, Any] | None, spec: Any, plugin: str | None = None) -> Resolved:
    """A job's options checked against `spec` (a Manifest, its options, or a bare defaults mapping): known names
    (aliases mapped, with a warning), declared type, range and choices, bounded size. InputError naming the
    option and what it takes."""
    declared, name = _as_options(spec)
    plugin = plugin or name or "?"
    options = dict(options or {})
    by_name = {o.name: o for o in declared}
    aliases = _aliases(declared)
    if any(not isinstance(k, str) for k in options):
        raise InputError("option names must be strings")
    unknown = sorted(k for k in options if k not in by_name and k not in aliases)
    if unknown:
        raise InputError(
            f"unknown option(s) {unknown[:10]} for embodiment {plugin!r}; known: {sorted(by_name) or 'none'}"
        )
    out = Resolved()
    for key, value in options.items():
        if key in by_name:
            out.values[key] = by_name[key].check(value)
    for key, value in options.items():
        if key in by_name:
            continue
        targets = aliases[key]
        names = [t.name for t in targets]
        given = [n for n in names if n in options]
        if given:
            raise InputError(f"option {key} is a deprecated name of {', '.join(names)}; pass only {given[0]}")
        for target in targets:
            out.values[target.name] = target.check(value, name=key)
        out.warnings.append(f"option {key} is deprecated (embodiment {plugin!r}); use {' and '.join(names)}")
    try:
        size = len(json.dumps(options, allow_nan=False))
    except (TypeError, ValueError) as exc:  # already refused above; a guard for odd mappings
        raise InputError(f"options are not plain JSON ({exc})") from exc
    if size > MAX_OPTIONS_BYTES:
        raise InputError(f"options take {size} bytes of JSON; at most {MAX_OPTIONS_BYTES}")
    return out


def check_options(options: Mapping[str, Any], spec: Any, plugin: str | None = None) -> list[str]:
    """`resolve_options` for a caller that only checks (the API, batches): InputError, or the warnings."""
    return resolve_options(options, spec, plugin).warnings


def check_option(name: str, value: Any, default: Any) -> None:
    """One option against its default alone (the inferred declaration); InputError naming the option."""
    Option.inferred(name, default).check(value)
