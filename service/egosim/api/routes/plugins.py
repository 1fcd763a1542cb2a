"""Discovered embodiment plugins with their load status (manifests only: no simulator is imported)."""

from __future__ import annotations

from fastapi import APIRouter

from egosim import registry
from egosim.api.deps import LabDep
from egosim.api.schemas import PluginOut, Problem

router = APIRouter(prefix="/plugins", tags=["plugins"])


@router.get("", response_model=list[PluginOut], responses={401: {"model": Problem}}, response_model_exclude_none=True)
def list_plugins(_lab: LabDep) -> list[PluginOut]:
    out = []
    for info in registry.discover():
        data = info.to_dict()
        if info.manifest is not None:
            data["default_options"] = dict(info.manifest.default_options)
            data["options_schema"] = info.manifest.options_schema()
        out.append(PluginOut.model_validate(data))
    return out
