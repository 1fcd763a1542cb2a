"""Swagger UI at /docs from the files of the `swagger-ui-bundle` package: nothing is loaded from a CDN. Without
that package there is no /docs page; /openapi.json is served either way. ReDoc is not offered (its page loads
its script from a CDN)."""

from __future__ import annotations

from typing import Any

DOCS_ASSETS = "/docs/assets"


def install_docs(app: Any) -> bool:
    try:
        from swagger_ui_bundle import swagger_ui_path
    except ImportError:
        return False
    from fastapi.openapi.docs import get_swagger_ui_html
    from fastapi.staticfiles import StaticFiles

    app.mount(DOCS_ASSETS, StaticFiles(directory=str(swagger_ui_path)), name="docs-assets")

    @app.get("/docs", include_in_schema=False)
    def swagger_ui() -> Any:
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or "/openapi.json",
            title=f"{app.title} API",
            swagger_js_url=f"{DOCS_ASSETS}/swagger-ui-bundle.js",
            swagger_css_url=f"{DOCS_ASSETS}/swagger-ui.css",
            swagger_favicon_url=f"{DOCS_ASSETS}/favicon-32x32.png",
        )

    return True
