"""Every error is JSON ``{"detail": ...}`` with a 4xx the client can act on; a 500 only for our own bugs."""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

from egosim.api.schemas import Problem
from egosim.errors import InputError

log = logging.getLogger("egosim.api")

#: answers every route may give, declared so the OpenAPI document (and schemathesis) know them
COMMON_RESPONSES: dict[int | str, dict] = {
    400: {"model": Problem, "description": "malformed request (e.g. a body that is not JSON)"},
    401: {"model": Problem, "description": "missing, invalid or revoked X-API-Key"},
    413: {"model": Problem, "description": "request body larger than EGOSIM_MAX_UPLOAD_BYTES"},
    422: {"model": Problem, "description": "invalid request"},
}


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(InputError)
    async def input_error(_: Request, exc: InputError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=exc.http_status)

    @app.exception_handler(Exception)
    async def internal_error(request: Request, exc: Exception) -> JSONResponse:
        log.exception("internal error on %s %s", request.method, request.url.path)
        return JSONResponse({"detail": f"internal error ({type(exc).__name__}); see the server log"}, status_code=500)
