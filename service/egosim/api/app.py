"""The FastAPI application: routers under /api/v1, health at the root, jobs dispatched on start-up."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.routing import APIRoute

from egosim import __version__
from egosim.api.errors import COMMON_RESPONSES, install_error_handlers
from egosim.api.guard import ApiKeyGuard
from egosim.api.limits import BodySizeLimit
from egosim.api.routes import annotations, artifacts, health, jobs, plugins, reports, sessions
from egosim.dashboard import mount_dashboard
from egosim.db.migrate import ensure_schema
from egosim.jobs.context import JobContext, default_worker_name
from egosim.jobs.dispatch import make_dispatcher
from egosim.settings import Settings, get_settings

API_PREFIX = "/api/v1"


def _operation_id(route: APIRoute) -> str:
    return f"{route.tags[0]}-{route.name}" if route.tags else route.name


def create_app(settings: Settings | None = None, *, run_jobs: bool = True) -> FastAPI:
    """The app. With no broker configured, `run_jobs` starts the in-process worker pool with the app."""
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        ctx = JobContext.from_settings(settings, worker=f"{default_worker_name()}:api")
        ensure_schema(ctx.db.engine, auto_migrate=settings.auto_migrate)
        dispatcher = make_dispatcher(ctx)
        if run_jobs:
            dispatcher.start()
        app.state.ctx, app.state.dispatcher = ctx, dispatcher
        try:
            yield
        finally:
            dispatcher.stop()
            ctx.db.dispose()

    app = FastAPI(
        title="egosim",
        version=__version__,
        summary="Infant keypoint sessions retargeted onto humanoid embodiments and replayed into sensory streams",
        lifespan=lifespan,
        generate_unique_id_function=_operation_id,
    )
    install_error_handlers(app)
    app.include_router(health.router)
    for module in (sessions, jobs, artifacts, plugins, reports, annotations):
        app.include_router(module.router, prefix=API_PREFIX, responses=COMMON_RESPONSES)
    mount_dashboard(app)  # static pages at /dashboard (and / redirecting there); not in the OpenAPI document
    app.add_middleware(ApiKeyGuard)  # runs after the size check: a refused key never makes us read a body
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_upload_bytes)
    return app
