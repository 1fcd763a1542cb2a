"""Cheap refusals before any real work, for every /api/ request (pure ASGI):

- `KeyPolicy` (outermost, no DB, no thread): an API key in the query string is refused with 400 (keys go in the
  X-API-Key header, so they never land in access logs or browser history); a client address with too many failed
  keys within the window gets 429 + Retry-After (`FailedKeyLimiter`, in memory, per process).
- `ApiKeyGuard` (inside the back-pressure bound): a request with a body is refused before its body is read when
  its key is missing or invalid. FastAPI reads (and spools) a multipart upload before dependencies run, so
  without this an anonymous client could make the server write up to EGOSIM_MAX_UPLOAD_BYTES to disk just to get
  a 401. The route dependency (`deps.current_lab`) still does the real authentication, for every method, and
  reports failures and successes to the same limiter.
"""

from __future__ import annotations

import hashlib
import json
import math
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from urllib.parse import parse_qsl

from starlette.concurrency import run_in_threadpool
from starlette.types import ASGIApp, Receive, Scope, Send

from egosim.db.keys import authenticate

_WITH_BODY = {"POST", "PUT", "PATCH"}
#: query parameters that look like someone put the key in the URL
QUERY_KEY_NAMES = frozenset({"api_key", "apikey", "api-key", "key", "x-api-key", "x_api_key"})


def client_address(scope: Scope) -> str:
    """The peer address (behind a reverse proxy that is the proxy: see docs/reliability.md)."""
    client = scope.get("client")
    return client[0] if client else "unknown"


def header_key(scope: Scope) -> str | None:
    return next((v.decode("latin-1") for k, v in scope["headers"] if k == b"x-api-key"), None)


async def send_json(send: Send, status: int, detail: str, headers: list[tuple[bytes, bytes]] = ()) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status, "headers": [
        (b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()), *headers]})
    await send({"type": "http.response.body", "body": body})


class FailedKeyLimiter:
    """Failed API keys per client address in a sliding window; thread-safe (current_lab runs in threads).

    A client with `limit` failures in the last `window_s` seconds gets 429 for any key this process has not
    recently accepted: a key that authenticated here (kept as its sha256 in a small LRU) is never limited, so a
    lab behind the same address as a misconfigured client keeps working. Missing keys are not counted (that is
    not a guess). Memory is bounded: at most `max_clients` addresses and `max_good` key hashes.
    """

    def __init__(self, limit: int, window_s: float, *, max_clients: int = 10_000, max_good: int = 4096,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.limit = limit
        self.window_s = window_s
        self.max_clients = max_clients
        self.max_good = max_good
        self.clock = clock
        self._failures: dict[str, deque[float]] = {}
        self._good: OrderedDict[str, None] = OrderedDict()
        self._lock = threading.Lock()

    @staticmethod
    def _digest(key: str) -> str:
        return hashlib.sha256(key.encode("utf-8", "surrogatepass")).hexdigest()

    def _recent(self, client: str, now: float) -> deque[float] | None:
        failures = self._failures.get(client)
        if failures is not None:
            while failures and failures[0] <= now - self.window_s:
                failures.popleft()
            if not failures:
                del self._failures[client]
                return None
        return failures

    def retry_after(self, client: str, key: str | None) -> float | None:
        """Seconds until `client` may try `key`, or None when it may go on now."""
        if not key:
            return None
        digest = self._digest(key)
        now = self.clock()
        with self._lock:
            if digest in self._good:
                return None
            failures = self._recent(client, now)
            if failures is None or len(failures) < self.limit:
                return None
            return max(0.0, failures[-self.limit] + self.window_s - now)

    def failed(self, client: str, key: str | None) -> None:
        if not key:
            return
        digest = self._digest(key)
        now = self.clock()
        with self._lock:
            self._good.pop(digest, None)  # a revoked key is no longer "known good"
            failures = self._recent(client, now)
            if failures is None:
                if len(self._failures) >= self.max_clients:
                    self._prune(now)
                failures = self._failures[client] = deque()
            failures.append(now)
            while len(failures) > self.limit:  # only the last `limit` failures matter
                failures.popleft()

    def succeeded(self, key: str) -> None:
        digest = self._digest(key)
        with self._lock:
            self._good[digest] = None
            self._good.move_to_end(digest)
            while len(self._good) > self.max_good:
                self._good.popitem(last=False)

    def _prune(self, now: float) -> None:
        for client in list(self._failures):
            self._recent(client, now)
        while len(self._failures) >= self.max_clients:  # still full of active addresses: forget the oldest
            del self._failures[min(self._failures, key=lambda c: self._failures[c][-1])]


class KeyPolicy:
    """400 for a key in the query string, 429 for a client with too many failed keys; no DB, no thread."""

    def __init__(self, app: ASGIApp, limiter: FailedKeyLimiter, prefix: str = "/api/") -> None:
        self.app = app
        self.limiter = limiter
        self.prefix = prefix

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["path"].startswith(self.prefix):
            query = scope.get("query_string", b"").decode("latin-1")
            named = sorted({k for k, _ in parse_qsl(query, keep_blank_values=True) if k.lower() in QUERY_KEY_NAMES})
            if named:
                await send_json(send, 400, f"API keys are not accepted in the query string (got {named[0]!r}): send the"
                                           " key in the X-API-Key header")
                return
            wait = self.limiter.retry_after(client_address(scope), header_key(scope))
            if wait is not None:
                retry = max(1, math.ceil(wait))
                await send_json(send, 429, f"too many failed API keys from this address; retry in {retry} s",
                                [(b"retry-after", str(retry).encode())])
                return
        await self.app(scope, receive, send)


class ApiKeyGuard:
    def __init__(self, app: ASGIApp, limiter: FailedKeyLimiter | None = None, prefix: str = "/api/") -> None:
        self.app = app
        self.limiter = limiter
        self.prefix = prefix

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and scope["method"] in _WITH_BODY and scope["path"].startswith(self.prefix):
            key = header_key(scope)
            detail = None
            if not key:
                detail = "missing X-API-Key header"
            elif not await run_in_threadpool(self._valid, scope, key):
                detail = "invalid or revoked API key"
            if detail:
                await send_json(send, 401, detail, [(b"www-authenticate", b"APIKey"), (b"connection", b"close")])
                return
        await self.app(scope, receive, send)

    def _valid(self, scope: Scope, key: str) -> bool:
        ok = authenticate(scope["app"].state.ctx.db, key) is not None  # a short session of its own
        if self.limiter is not None and ok:
            self.limiter.succeeded(key)
        elif self.limiter is not None:
            self.limiter.failed(client_address(scope), key)
        return ok
