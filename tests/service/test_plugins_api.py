"""GET /api/v1/plugins lists manifests with their status; a broken plugin is reported, never fatal; the
EGOSIM_PLUGINS allow-list disables the others for jobs too."""

from __future__ import annotations

import sys

import pytest
from egosim import registry


@pytest.fixture
def broken_plugin(tmp_path, monkeypatch):
    """A distribution whose entry point names a module that does not exist (found like any installed plugin)."""
    dist = tmp_path / "egosim_broken_example-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: egosim-broken-example\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[egosim.embodiments]\nbroken = egosim_no_such_module.manifest:MANIFEST\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.warns(RuntimeWarning, match="broken"):
        registry.refresh()
    yield "broken"
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p != str(tmp_path)])
    registry.refresh()


def test_plugins_are_listed_with_status(embedded, stick_plugin):
    with embedded.client() as client:
        plugins = {p["name"]: p for p in client.get("/api/v1/plugins").json()}
    stick = plugins["stick"]
    assert stick["status"] == "ok" and stick["version"] == "0.1.0"
    assert stick["modalities"] == ["proprioception", "vestibular"] and "bone_scale" in stick["default_options"]
    assert stick["distribution"] == "egosim-embodiment-stick"  # a third-party distribution, listed like the built-ins
    schema = stick["options_schema"]  # the declared options as JSON Schema: type, default, range, unit, description
    assert schema["additionalProperties"] is False and set(schema["properties"]) == set(stick["default_options"])
    assert schema["properties"]["bone_scale"] == {
        "type": "number", "exclusiveMinimum": 0.0, "maximum": 10.0, "default": 1.0, "x-unit": "1",
        "description": "multiplies every segment's length (the median of the input's bone lengths)"}
    for name, plugin in plugins.items():
        if plugin["status"] == "ok":
            assert set(plugin["options_schema"]["properties"]) >= set(plugin["default_options"]), name


def test_a_broken_plugin_is_an_error_entry_not_a_crash(embedded, broken_plugin, session_file, upload_file):
    with embedded.client() as client:
        plugins = {p["name"]: p for p in client.get("/api/v1/plugins").json()}
        assert plugins["broken"]["status"] == "error" and "egosim_no_such_module" in plugins["broken"]["error"]
        assert plugins["stick"]["status"] == "ok"
        sid = upload_file(client, session_file).json()["id"]
        r = client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": "broken"})
        assert r.status_code == 422 and "unavailable" in r.json()["detail"] and "stick" in r.json()["detail"]
        assert client.get("/healthz").status_code == 200


def test_allow_list_disables_other_plugins(embedded, stick_plugin, session_file, upload_file, monkeypatch):
    others = [name for name in registry.available() if name != "stick"]
    monkeypatch.setenv("EGOSIM_PLUGINS", "stick")
    registry.refresh()
    try:
        with embedded.client() as client:
            plugins = {p["name"]: p for p in client.get("/api/v1/plugins").json()}
            assert plugins["stick"]["status"] == "ok"
            assert all(plugins[name]["status"] == "disabled" for name in others)
            if others:
                sid = upload_file(client, session_file).json()["id"]
                r = client.post("/api/v1/jobs", json={"session_id": sid, "embodiment": others[0]})
                assert r.status_code == 422 and "EGOSIM_PLUGINS" in r.json()["detail"]
    finally:
        monkeypatch.delenv("EGOSIM_PLUGINS")
        registry.refresh()


def test_option_schemas_are_in_the_openapi_document(embedded, stick_plugin):
    """Each installed plugin's options are a component of the served OpenAPI document (and of the committed one,
    which `python -m egosim.api.openapi` writes the same way)."""
    import json

    from egosim.api.openapi import openapi_document
    from egosim.api.routes.plugins import options_component

    manifest = registry.get(stick_plugin).manifest
    with embedded.client(lab=None) as client:
        served = client.get("/openapi.json").json()["components"]["schemas"]
    written = json.loads(openapi_document())["components"]["schemas"]
    assert options_component("stick") == "StickOptions" and options_component("my-robot_2") == "MyRobot2Options"
    for schemas in (served, written):
        component = schemas["StickOptions"]
        assert {k: v for k, v in component.items() if k not in ("title", "description")} == manifest.options_schema()
    assert {name for name in written if name.endswith("Options")} >= {options_component(p) for p in registry.available()}
