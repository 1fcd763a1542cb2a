"""Request-body size limit (Starlette and uvicorn set none): 413 before reading when Content-Length is too big,
and while streaming when a chunked body grows past the limit. Pure ASGI, so nothing is buffered here."""

from __future__ import annotations

import json

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send


class _TooLarge(HTTPException):
    """An HTTPException, so FastAPI's body parsing passes it on (as a JSON 413) instead of turning it into a 400."""

    def __init__(self, detail: str) -> None:
        super().__init__(status_code=413, detail=detail)


#: the route that takes videos: its body may be as large as EGOSIM_MAX_VIDEO_UPLOAD_BYTES (the route itself holds a
#: keypoint file to EGOSIM_MAX_UPLOAD_BYTES)
VIDEO_UPLOAD_PATH = "/api/v1/sessions"


class BodySizeLimit:
    def __init__(self, app: ASGIApp, max_bytes: int, video_max_bytes: int | None = None) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.video_max_bytes = max(video_max_bytes or 0, max_bytes)

    async def _reject(self, send: Send, detail: str, status: int = 413) -> None:
        body = json.dumps({"detail": detail}).encode()
        await send({"type": "http.response.start", "status": status, "headers": [
            (b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()), (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.max_bytes
        message = f"request body is larger than the server's limit of {limit} bytes (EGOSIM_MAX_UPLOAD_BYTES)"
        if scope.get("method") == "POST" and scope.get("path", "").rstrip("/") == VIDEO_UPLOAD_PATH:
            limit = self.video_max_bytes
            message = (f"request body is larger than the server's limit of {limit} bytes for uploads "
                       "(EGOSIM_MAX_VIDEO_UPLOAD_BYTES for videos, EGOSIM_MAX_UPLOAD_BYTES for keypoint files)")
        for name, value in scope["headers"]:
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    await self._reject(send, "Content-Length is not a number", status=400)
                    return
                if declared > limit:
                    await self._reject(send, message)
                    return
        received = 0
        started = False

        async def counted_receive() -> Message:
            nonlocal received
            msg = await receive()
            if msg["type"] == "http.request":
                received += len(msg.get("body", b""))
                if received > limit:
                    raise _TooLarge(message)
            return msg

        async def tracked_send(msg: Message) -> None:
            nonlocal started
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        try:
            await self.app(scope, counted_receive, tracked_send)
        except _TooLarge:
            if started:
                raise
            await self._reject(send, message)
