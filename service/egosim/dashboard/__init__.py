"""The lab web dashboard: static HTML/CSS/JS served by the API app at /dashboard (no build step, nothing fetched
from elsewhere). The page talks to /api/v1 with the key the user pastes, like any other client."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import RedirectResponse
from fastapi.staticfiles import StaticFiles
from starlette.responses import Response
from starlette.types import Scope

STATIC_DIR = Path(__file__).resolve().parent / "static"
DASHBOARD_PATH = "/dashboard"

# The page loads only its own files and talks only to this origin; nothing may frame it (the key is typed there).
_SECURITY_HEADERS = {
    "Content-Security-Policy": "default-src 'self'; img-src 'self' data: blob:; object-src 'none'; "
                               "base-uri 'none'; form-action 'self'; frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
}


class _DashboardFiles(StaticFiles):
    async def get_response(self, path: str, scope: Scope) -> Response:
        response = await super().get_response(path, scope)
        response.headers.update(_SECURITY_HEADERS)
        return response


def mount_dashboard(app: FastAPI) -> None:
    """Serve the dashboard at /dashboard/ and send / there. Neither appears in the OpenAPI document."""

    @app.get("/", include_in_schema=False)
    def root() -> RedirectResponse:
        return RedirectResponse(f"{DASHBOARD_PATH}/", status_code=307)

    # html=True serves index.html for the folder and sends /dashboard to /dashboard/.
    app.mount(DASHBOARD_PATH, _DashboardFiles(directory=STATIC_DIR, html=True), name="dashboard")
