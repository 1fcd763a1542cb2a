"""The FastAPI application: routers under /api/v1, health at the root, jobs dispatched on start-up."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import anyio.to_thread
from fastapi import FastAPI
from fastapi.routing import APIRoute

from egosim import __version__
from egosim.api.backpressure import Backpressure
from egosim.api.docs import install_docs
from egosim.api.errors import COMMON_RESPONSES, install_error_handlers
from egosim.api.guard import ApiKeyGuard, FailedKeyLimiter, KeyPolicy
from egosim.api.headers import SecurityHeaders
from egosim.api.limits import BodySizeLimit
from egosim.api.routes import analyses, annotations, artifacts, batches, health, jobs, plugins, reports, sessions, views
from egosim.api.routes.coding_exports import router as coding_exports
from egosim.dashboard import mount_dashboard
from egosim.db.migrate import ensure_schema
from egosim.jobs.context import JobContext, default_worker_name
from egosim.jobs.dispatch import make_dispatcher
from egosim.jobs.housekeeping import Housekeeper
from egosim.settings import Settings, get_settings

API_PREFIX = "/api/v1"


def _operation_id(route: APIRoute) -> str:
    return f"{route.tags[0]}-{route.name}" if route.tags else route.name


def create_app(settings: Settings | None = None, *, run_jobs: bool = True) -> FastAPI:
    """The app. With no broker configured, `run_jobs` starts the in-process worker pool with the app."""
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        ctx = JobContext.from_settings(settings, worker=f"{default_worker_name()}:api",
                                       pool_capacity=settings.resolved_db_pool_capacity)  # docs/reliability.md
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.resolved_api_threads
        ensure_schema(ctx.db.engine, auto_migrate=settings.auto_migrate)
        dispatcher = make_dispatcher(ctx)
        housekeeper = Housekeeper(ctx)  # retention and orphaned objects (egosim.jobs.housekeeping)
        if run_jobs:
            dispatcher.start()
            housekeeper.start()
        app.state.ctx, app.state.dispatcher = ctx, dispatcher
        try:
            yield
        finally:
            housekeeper.stop()
            dispatcher.stop()
            ctx.db.dispose()

    app = FastAPI(
        title="egosim",
        version=__version__,
        summary="Infant keypoint sessions retargeted onto humanoid embodiments and replayed into sensory streams",
        lifespan=lifespan,
        generate_unique_id_function=_operation_id,
        docs_url=None, redoc_url=None,  # no CDN pages: /docs is served from local files (install_docs)
    )
    install_docs(app)
    plugins.install_option_schemas(app)  # each plugin's options as components/schemas/<Name>Options
    install_error_handlers(app)
    app.include_router(health.router)
    for module in (sessions, jobs, artifacts, plugins, reports, annotations, batches, analyses, views):
        app.include_router(module.router, prefix=API_PREFIX, responses=COMMON_RESPONSES)
    app.include_router(coding_exports, prefix=API_PREFIX, responses=COMMON_RESPONSES)
    mount_dashboard(app)  # static pages at /dashboard (and / redirecting there); not in the OpenAPI document
    # outermost last: KeyPolicy (400 query key / 429 failed keys, no DB) → Backpressure → BodySizeLimit → ApiKeyGuard
    app.state.auth_limiter = limiter = FailedKeyLimiter(settings.auth_fail_limit, settings.auth_fail_window_s)
    app.add_middleware(ApiKeyGuard, limiter=limiter)  # runs after the size check: a refused key never makes us read a body
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_upload_bytes, video_max_bytes=settings.max_video_upload_bytes)
    app.add_middleware(Backpressure, max_in_flight=settings.api_max_in_flight,
                       queue_timeout_s=settings.api_queue_timeout_s, max_queued=settings.api_max_queued)
    app.add_middleware(KeyPolicy, limiter=limiter)
    app.add_middleware(SecurityHeaders)  # outermost: nosniff, no-referrer, DENY, no-store on every answer
    return app
