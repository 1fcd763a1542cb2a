"""Every error is JSON ``{"detail": ...}`` with a 4xx the client can act on; a 500 only for our own bugs."""

from __future__ import annotations

import logging
import re
from collections.abc import Mapping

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


#: an absolute POSIX path of two or more parts (not an API route, not inside a URL): only its last part is kept
_ABSOLUTE_PATH = re.compile(r"(?<![\w.:/~-])/(?!api/)(?:[^\s'\"()\[\]:,;/]+/)+([^\s'\"()\[\]:,;/]*)")
MAX_DETAIL = 2000


def scrub_detail(message: str, names: Mapping[str, str] | None = None) -> str:
    """An error detail fit for a client: `names` maps server paths (or names) to what the client knows them by
    (e.g. the spooled upload -> its original file name); any other absolute path is cut to its last part; no
    traceback, one line, bounded length."""
    text = str(message)
    for server, client in sorted((names or {}).items(), key=lambda kv: -len(kv[0])):
        if server:
            text = text.replace(server, client)
    text = text.split("Traceback (most recent call last)")[0]
    text = _ABSOLUTE_PATH.sub(lambda m: m.group(1), text)
    text = " ".join(text.split())
    text = text.encode("utf-8", "backslashreplace").decode("utf-8")  # undecodable bytes (surrogates) quoted
    return text if len(text) <= MAX_DETAIL else text[: MAX_DETAIL - 3] + "..."


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(InputError)
    async def input_error(_: Request, exc: InputError) -> JSONResponse:
        return JSONResponse({"detail": scrub_detail(str(exc)) or "invalid input"}, status_code=exc.http_status)

    @app.exception_handler(Exception)
    async def internal_error(request: Request, exc: Exception) -> JSONResponse:
        log.exception("internal error on %s %s", request.method, request.url.path)
        return JSONResponse({"detail": f"internal error ({type(exc).__name__}); see the server log"}, status_code=500)
