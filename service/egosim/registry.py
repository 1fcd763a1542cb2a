"""Embodiment-plugin discovery through entry points (group ``egosim.embodiments``).

Discovery loads only each plugin's manifest module, never its simulator. A plugin that fails to load, has a
bad manifest (inconsistent option declarations included), misses a required module or duplicates a name is reported with status "error" and a warning;
it never stops the service. ``EGOSIM_PLUGINS`` (comma list) is an allow-list: when set, other plugins are
listed as disabled and cannot run.
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import os
import sys
import tempfile
import warnings
from dataclasses import dataclass
from functools import lru_cache
from importlib.metadata import EntryPoint, entry_points

from egosim.errors import InputError, PluginError
from egosim.plugin import ENTRY_POINT_GROUP, SUPPORTED_API_VERSIONS, Embodiment, Manifest
from egosim.rendering import choose_mujoco_gl

log = logging.getLogger("egosim.plugins")


@dataclass(frozen=True)
class PluginInfo:
    name: str
    status: str  # "ok" | "error" | "disabled"
    manifest: Manifest | None = None
    error: str | None = None
    distribution: str | None = None

    @property
    def version(self) -> str:
        return self.manifest.version if self.manifest else "?"

    def to_dict(self) -> dict[str, object]:
        data: dict[str, object] = {
            "name": self.name,
            "version": self.version,
            "status": self.status,
            "modalities": list(self.manifest.modalities) if self.manifest else [],
            "distribution": self.distribution,
        }
        if self.manifest:
            data["display_name"] = self.manifest.display_name or self.name
            data["description"] = self.manifest.description
            data["resizable"] = self.manifest.resizable
        if self.error:
            data["error"] = self.error
        return data


def _allow_list() -> set[str] | None:
    """The EGOSIM_PLUGINS names, or None (every plugin allowed) when it is unset or empty."""
    names = {p.strip() for p in os.environ.get("EGOSIM_PLUGINS", "").split(",") if p.strip()}
    return names or None


def _inspect(ep: EntryPoint) -> PluginInfo:
    dist = ep.dist.name if ep.dist else None
    try:
        manifest = ep.load()
    except Exception as exc:  # a broken plugin is a warning, never a crash
        return PluginInfo(ep.name, "error", error=f"cannot load manifest {ep.value}: {type(exc).__name__}: {exc}", distribution=dist)
    if not isinstance(manifest, Manifest):
        return PluginInfo(ep.name, "error", error=f"{ep.value} is not an egosim.plugin.Manifest", distribution=dist)
    if manifest.name != ep.name:
        return PluginInfo(ep.name, "error", manifest, f"manifest name {manifest.name!r} differs from entry point {ep.name!r}", dist)
    if manifest.api_version not in SUPPORTED_API_VERSIONS:
        return PluginInfo(ep.name, "error", manifest, f"plugin API version {manifest.api_version}, egosim speaks {list(SUPPORTED_API_VERSIONS)}", dist)
    problems = manifest.option_problems()
    if problems:  # a job could never be checked against such declarations
        return PluginInfo(ep.name, "error", manifest, f"bad option declarations: {'; '.join(problems[:3])}", dist)
    missing = [m for m in manifest.requires if importlib.util.find_spec(m) is None]
    if missing:
        return PluginInfo(ep.name, "error", manifest, f"missing required module(s): {', '.join(missing)}", dist)
    return PluginInfo(ep.name, "ok", manifest, distribution=dist)


@lru_cache(maxsize=1)
def discover() -> tuple[PluginInfo, ...]:
    """Every plugin registered in the environment, in name order (cached; see `refresh`)."""
    allowed = _allow_list()
    found: dict[str, PluginInfo] = {}
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        if ep.name in found:
            warnings.warn(f"egosim plugin {ep.name!r} is registered twice; keeping the first", RuntimeWarning, stacklevel=2)
            continue
        info = _inspect(ep)
        if allowed is not None and ep.name not in allowed:
            info = PluginInfo(ep.name, "disabled", info.manifest, "not in EGOSIM_PLUGINS", info.distribution)
        elif info.status == "error":
            warnings.warn(f"egosim plugin {ep.name!r} is broken: {info.error}", RuntimeWarning, stacklevel=2)
        found[ep.name] = info
    return tuple(found.values())


def refresh() -> tuple[PluginInfo, ...]:
    discover.cache_clear()
    return discover()


def available() -> list[str]:
    return [p.name for p in discover() if p.status == "ok"]


def get(name: str) -> PluginInfo:
    """The plugin called `name`, or an InputError naming the available ones."""
    for info in discover():
        if info.name == name:
            if info.status != "ok":
                raise InputError(f"embodiment {name!r} is unavailable ({info.error}); available: {', '.join(available()) or 'none'}")
            return info
    raise InputError(f"unknown embodiment {name!r}; available: {', '.join(available()) or 'none'}")


def load(name: str) -> type[Embodiment]:
    """Import the runtime class of plugin `name`. What native libraries print on import (PyBullet's build banner)
    goes to the debug log, not into a progress bar; it is shown if the import fails."""
    info = get(name)
    assert info.manifest is not None
    choose_mujoco_gl()  # before any runtime imports mujoco (egosim.rendering)
    with native_stderr_captured() as printed:
        try:
            runtime = info.manifest.load()
        except Exception as exc:
            failure = exc
        else:
            failure = None
    if failure is None:
        if printed.text:
            log.debug("plugin %s printed on import: %s", name, printed.text.strip())
        return runtime
    sys.stderr.write(printed.text)  # the import failed: whatever it printed may say why
    raise PluginError(f"embodiment {name!r} failed to import its runtime: {type(failure).__name__}: {failure}") from failure


class _Printed:
    text = ""


@contextlib.contextmanager
def native_stderr_captured():
    """File descriptor 2 into a temporary file for the block (C code writes there directly, past sys.stderr)."""
    printed = _Printed()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to capture
        yield printed
        return
    with tempfile.TemporaryFile() as sink:
        sys.stderr.flush()
        os.dup2(sink.fileno(), 2)
        try:
            yield printed
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            printed.text = sink.read().decode("utf-8", "replace")
