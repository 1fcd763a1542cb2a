"""Refuse a request with a body before reading it when its API key is missing or invalid.

FastAPI reads (and spools) a multipart upload before dependencies run, so without this an anonymous client
could make the server write up to EGOSIM_MAX_UPLOAD_BYTES to disk just to get a 401. The route dependency
(`deps.current_lab`) still does the real authentication.
"""

from __future__ import annotations

import json

from starlette.concurrency import run_in_threadpool
from starlette.types import ASGIApp, Receive, Scope, Send

from egosim.db.keys import authenticate

_WITH_BODY = {"POST", "PUT", "PATCH"}


class ApiKeyGuard:
    def __init__(self, app: ASGIApp, prefix: str = "/api/") -> None:
        self.app = app
        self.prefix = prefix

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] in _WITH_BODY and scope["path"].startswith(self.prefix):
            key = next((v.decode("latin-1") for k, v in scope["headers"] if k == b"x-api-key"), None)
            detail = None
            if not key:
                detail = "missing X-API-Key header"
            elif not await run_in_threadpool(self._valid, scope, key):
                detail = "invalid or revoked API key"
            if detail:
                body = json.dumps({"detail": detail}).encode()
                await send({"type": "http.response.start", "status": 401, "headers": [
                    (b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                    (b"www-authenticate", b"APIKey"), (b"connection", b"close")]})
                await send({"type": "http.response.body", "body": body})
                return
        await self.app(scope, receive, send)

    @staticmethod
    def _valid(scope: Scope, key: str) -> bool:
        ctx = scope["app"].state.ctx
        with ctx.db.session() as db:
            return authenticate(db, key) is not None
