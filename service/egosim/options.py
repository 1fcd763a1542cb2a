"""Job options checked against a plugin's `Manifest.default_options` before a job is queued (standard library only).

The defaults are the schema: each value must have its default's type (a float option takes ints too, an int
option only integers, bool only true/false, a string option strings, and numbers too when its default is
"auto"; an option whose default is null takes any JSON scalar), numbers must be finite and within
`MAX_MAGNITUDE`, strings and lists bounded, and the whole options object at most `MAX_OPTIONS_BYTES` of JSON.
The plugin still checks its own ranges and choices when the job starts; this keeps junk out of the database.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

from egosim.errors import InputError

MAX_OPTIONS_BYTES = 64 * 1024
MAX_MAGNITUDE = 1e9
MAX_STRING = 1000
MAX_ITEMS = 1000
MAX_DEPTH = 4
#: a string default that stands for "choose for me"; such options also take a number (e.g. a cutoff in Hz)
AUTO = "auto"


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _number(name: str, value: Any, *, integer: bool) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"option {name} must be {'an integer' if integer else 'a number'}, got {_short(value)}")
    if integer and not isinstance(value, int):
        raise InputError(f"option {name} must be an integer, got {_short(value)}")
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
        _number(name, value, integer=False)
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


def check_option(name: str, value: Any, default: Any) -> None:
    """One option against its default (see the module docstring); InputError naming the option."""
    _any_json(name, value)  # finite, bounded, plain JSON in every case
    if default is None:
        if isinstance(value, list | tuple | Mapping):
            raise InputError(f"option {name} takes a single value (number, string, true/false or null), not {type(value).__name__}")
        return
    if value is None:
        raise InputError(f"option {name} cannot be null; its default is {_short(default)}")
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise InputError(f"option {name} must be true or false, got {_short(value)}")
    elif isinstance(default, int):
        _number(name, value, integer=True)
    elif isinstance(default, float):
        _number(name, value, integer=False)
    elif isinstance(default, str):
        if isinstance(value, str):
            return
        if default == AUTO and isinstance(value, int | float) and not isinstance(value, bool):
            return
        wanted = '"auto" or a number' if default == AUTO else "a string"
        raise InputError(f"option {name} must be {wanted}, got {_short(value)}")
    elif isinstance(default, list | tuple):
        if not isinstance(value, list | tuple):
            raise InputError(f"option {name} must be a list, got {_short(value)}")
    elif isinstance(default, Mapping):
        if not isinstance(value, Mapping):
            raise InputError(f"option {name} must be an object, got {_short(value)}")


def check_options(options: Mapping[str, Any], defaults: Mapping[str, Any], plugin: str) -> None:
    """Every option of a job against the plugin's defaults: known names, matching types, bounded size."""
    unknown = set(options) - set(defaults)
    if unknown:
        raise InputError(
            f"unknown option(s) {sorted(unknown)[:10]} for embodiment {plugin!r}; known: {sorted(defaults) or 'none'}"
        )
    for name, value in options.items():
        check_option(name, value, defaults[name])
    try:
        size = len(json.dumps(dict(options), allow_nan=False))
    except (TypeError, ValueError) as exc:  # already refused above; a guard for odd mappings
        raise InputError(f"options are not plain JSON ({exc})") from exc
    if size > MAX_OPTIONS_BYTES:
        raise InputError(f"options take {size} bytes of JSON; at most {MAX_OPTIONS_BYTES}")
