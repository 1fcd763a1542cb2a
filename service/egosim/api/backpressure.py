"""Back-pressure: at most `max_in_flight` API requests are handled at once; the rest wait briefly, then get 503.

Each admitted request uses at most one DB connection and one thread at a time, and the DB pool and the thread
limiter are sized larger than `max_in_flight` (Settings.resolved_db_pool_capacity / resolved_api_threads), so an
admitted request never waits for either: the "every thread waits for a connection held by a request that waits
for a thread" stall cannot form. A request beyond the bound waits on the event loop (no thread, no connection)
for up to `queue_timeout_s`, then gets ``503 {"detail": ...}`` with ``Retry-After``; past `max_queued` waiting
requests it gets that answer at once. Only paths under `prefix` count: /healthz, /readyz, the dashboard's static
files and the OpenAPI document never wait here.

Pure ASGI (no BaseHTTPMiddleware), and loop-agnostic: the counter is plain state and each waiter gets an
`anyio.Event` made in its own loop.
"""

from __future__ import annotations

import json
import math
from collections import deque

import anyio
from starlette.types import ASGIApp, Receive, Scope, Send


class Backpressure:
    def __init__(self, app: ASGIApp, max_in_flight: int, queue_timeout_s: float = 5.0, max_queued: int = 1000,
                 prefix: str = "/api/") -> None:
        self.app = app
        self.max_in_flight = max_in_flight
        self.queue_timeout_s = queue_timeout_s
        self.max_queued = max_queued
        self.prefix = prefix
        self.in_flight = 0
        self.rejected = 0  # 503s given so far (for tests and the curious)
        self._waiters: deque[anyio.Event] = deque()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not scope["path"].startswith(self.prefix):
            await self.app(scope, receive, send)
            return
        if not await self._acquire():
            self.rejected += 1
            await self._reject(send)
            return
        try:
            await self.app(scope, receive, send)
        finally:
            self._release()

    async def _acquire(self) -> bool:
        if self.in_flight < self.max_in_flight and not self._waiters:
            self.in_flight += 1
            return True
        if len(self._waiters) >= self.max_queued or self.queue_timeout_s <= 0:
            return False
        waiter = anyio.Event()
        self._waiters.append(waiter)
        try:
            with anyio.move_on_after(self.queue_timeout_s):
                await waiter.wait()
        except BaseException:  # cancelled from outside: give back a slot handed to us, or leave the queue
            if waiter.is_set():
                self._release()
            else:
                self._waiters.remove(waiter)
            raise
        if waiter.is_set():  # _release handed its slot straight to us (in_flight was not decremented)
            return True
        self._waiters.remove(waiter)  # timed out
        return False

    def _release(self) -> None:
        if self._waiters:
            self._waiters.popleft().set()  # the slot goes straight to the longest waiter: in_flight stays
        else:
            self.in_flight -= 1

    async def _reject(self, send: Send) -> None:
        retry = max(1, math.ceil(self.queue_timeout_s))
        body = json.dumps({"detail": f"the server is busy ({self.max_in_flight} API requests in flight); retry in {retry} s"
                                     " (EGOSIM_API_MAX_IN_FLIGHT)"}).encode()
        await send({"type": "http.response.start", "status": 503, "headers": [
            (b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
            (b"retry-after", str(retry).encode())]})
        await send({"type": "http.response.body", "body": body})
