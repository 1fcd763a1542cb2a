"""Discovered embodiment plugins with their load status (manifests only: no simulator is imported)."""

from __future__ import annotations

import re
from typing import Any

from fastapi import APIRouter, FastAPI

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


def options_component(name: str) -> str:
    """The OpenAPI component holding plugin `name`'s option schema: "mimo" -> "MimoOptions"."""
    return "".join(part[:1].upper() + part[1:] for part in re.split(r"[^A-Za-z0-9]+", name) if part) + "Options"


def install_option_schemas(app: FastAPI) -> None:
    """Publish every installed plugin's option schema in the OpenAPI document, as components/schemas/<Name>Options
    (JobCreate.options takes the one of the job's embodiment). Manifests only: no simulator is imported."""
    generate = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema:
            return app.openapi_schema
        spec = generate()
        schemas = spec.setdefault("components", {}).setdefault("schemas", {})
        for info in registry.discover():
            if info.manifest is not None:
                schemas[options_component(info.name)] = {
                    "title": options_component(info.name),
                    "description": f"options of a job on the embodiment {info.name!r} (POST /jobs, JobCreate.options)",
                    **info.manifest.options_schema(),
                }
        return spec

    app.openapi = openapi  # type: ignore[method-assign]
