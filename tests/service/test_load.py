"""Issue #19: the request path cannot stall. Bounded and loopback only; verdicts are status codes and "nothing
hangs past a generous deadline", never latency figures (bench/bench_load.py measures those).

- 200 simultaneous authenticated GETs, twice, against the embedded server (SQLite) and against PostgreSQL: every
  answer is 200 or 503 with Retry-After (never 500, never a client timeout), and /healthz answers throughout and
  right after.
- The back-pressure middleware and the failed-key limiter, driven deterministically (an ASGI app that blocks on
  an event, a fake clock).
- A flood of bad keys gets 429 with Retry-After before any DB work while good keys go on; a key in the query
  string gets 400.
"""

from __future__ import annotations

import asyncio
import secrets
import time

import httpx
import pytest
from egosim.settings import Settings

CONCURRENCY = 200
#: no request may take longer than this (the server's own queue timeout is 5 s): the "no hang" verdict
REQUEST_DEADLINE_S = 30.0
WAVE_DEADLINE_S = 45.0


def _settings(tmp_path_factory, **overrides) -> Settings:
    values = {"data_dir": tmp_path_factory.mktemp("egosim-load"), "broker_url": None, "database_url": None,
              "max_upload_bytes": 4 * 1024 * 1024, "heartbeat_s": 0.5, "stale_after_s": 3.0, "workers": 1}
    values.update(overrides)
    return Settings(**values)


@pytest.fixture(scope="module")
def sqlite_server(tmp_path_factory, serve):
    with serve(_settings(tmp_path_factory)) as server:
        yield server


@pytest.fixture(scope="module")
def postgres_server(tmp_path_factory, serve, postgres_schema_url):
    with serve(_settings(tmp_path_factory, database_url=postgres_schema_url)) as server:
        yield server


@pytest.fixture(scope="module")
def strict_server(tmp_path_factory, serve):
    """A server that limits failed keys to 5 a minute per address."""
    with serve(_settings(tmp_path_factory, auth_fail_limit=5, auth_fail_window_s=60.0)) as server:
        yield server


# -- 200 at once ------------------------------------------------------------------------------------------
async def _wave(url: str, key: str) -> tuple[list[int | str], list[int | str], list[httpx.Response]]:
    """CONCURRENCY GETs released together (each on its own connection) while /healthz is polled alongside;
    then /healthz once more. Returns (API statuses, /healthz statuses, the 503 responses); a timeout or a
    transport error is recorded as its exception's name."""
    # keep-alive below uvicorn's 5 s: a reused connection never races the server closing it
    limits = httpx.Limits(max_connections=CONCURRENCY + 10, max_keepalive_connections=CONCURRENCY + 10,
                          keepalive_expiry=2.0)
    timeout = httpx.Timeout(REQUEST_DEADLINE_S)
    statuses: list[int | str] = []
    health: list[int | str] = []
    busy: list[httpx.Response] = []
    go = asyncio.Event()
    done = asyncio.Event()

    async with httpx.AsyncClient(base_url=url, headers={"X-API-Key": key}, limits=limits, timeout=timeout) as client, \
            httpx.AsyncClient(base_url=url, timeout=timeout) as prober:

        async def one(i: int) -> None:
            await go.wait()
            path = "/api/v1/jobs?limit=5" if i % 2 else "/api/v1/sessions?limit=5"
            try:
                r = await client.get(path)
            except httpx.HTTPError as exc:
                statuses.append(type(exc).__name__)
                return
            statuses.append(r.status_code)
            if r.status_code == 503:
                busy.append(r)

        async def probe() -> None:
            await go.wait()
            while not done.is_set():
                try:
                    health.append((await prober.get("/healthz")).status_code)
                except httpx.HTTPError as exc:
                    health.append(type(exc).__name__)
                await asyncio.sleep(0.05)

        tasks = [asyncio.create_task(one(i)) for i in range(CONCURRENCY)]
        prober_task = asyncio.create_task(probe())
        go.set()
        try:
            await asyncio.wait_for(asyncio.gather(*tasks), WAVE_DEADLINE_S)
        finally:
            done.set()
            await prober_task
        try:
            health.append((await prober.get("/healthz")).status_code)  # right after the load
        except httpx.HTTPError as exc:
            health.append(type(exc).__name__)
    return statuses, health, busy


def _check_waves(server) -> None:
    for _ in range(2):  # the issue saw the second wave fail worse than the first
        statuses, health, busy = asyncio.run(_wave(server.url, server.keys["a"]))
        assert len(statuses) == CONCURRENCY
        unexpected = sorted({s for s in statuses if s not in (200, 503)}, key=str)
        assert not unexpected, f"answers other than 200/503 (timeouts count): {unexpected} in {statuses}"
        for r in busy:
            assert r.headers.get("retry-after", "").isdigit() and "detail" in r.json(), (r.headers, r.text)
        assert health and all(s == 200 for s in health), f"/healthz did not always answer 200: {health}"
    with server.client() as client:  # and the server is fine afterwards
        assert client.get("/api/v1/jobs").status_code == 200
        assert client.get("/readyz").status_code == 200


def test_200_concurrent_requests_on_sqlite(sqlite_server):
    _check_waves(sqlite_server)


@pytest.mark.integration
def test_200_concurrent_requests_on_postgres(postgres_server):
    _check_waves(postgres_server)


def test_pool_and_threads_are_sized_from_the_bound(sqlite_server):
    s = sqlite_server.settings
    assert s.resolved_db_pool_capacity > s.api_max_in_flight
    assert s.resolved_api_threads > s.api_max_in_flight
    with pytest.raises(ValueError, match="EGOSIM_DB_POOL_CAPACITY"):
        Settings(api_max_in_flight=50, db_pool_capacity=20)
    with pytest.raises(ValueError, match="EGOSIM_API_THREADS"):
        Settings(api_max_in_flight=50, api_threads=20)


def test_last_used_is_recorded_outside_the_request(sqlite_server):
    from egosim.db.engine import Database
    from egosim.db.keys import list_keys

    key = sqlite_server.new_key("touched-lab")
    with sqlite_server.client(lab=None) as client:
        assert client.get("/api/v1/jobs", headers={"X-API-Key": key}).status_code == 200
    db = Database(sqlite_server.settings.resolved_database_url)
    with db.session() as s:
        rows = list_keys(s, "touched-lab")
    db.dispose()
    assert rows and rows[0]["last_used_at"] is not None


# -- back-pressure, deterministically -----------------------------------------------------------------------
def test_backpressure_admits_queues_and_refuses():
    from egosim.api.backpressure import Backpressure

    async def scenario() -> None:
        release = asyncio.Event()
        entered = 0

        async def app(scope, receive, send):
            nonlocal entered
            entered += 1
            if scope["path"] != "/healthz":
                await release.wait()
            await send({"type": "http.response.start", "status": 200, "headers": []})
            await send({"type": "http.response.body", "body": b"ok"})

        mw = Backpressure(app, max_in_flight=2, queue_timeout_s=0.3, max_queued=1)

        async def call(path: str) -> tuple[int, dict[bytes, bytes]]:
            sent: list[dict] = []

            async def send(msg):
                sent.append(msg)

            async def receive():
                return {"type": "http.request", "body": b""}

            await mw({"type": "http", "path": path, "method": "GET", "headers": []}, receive, send)
            return sent[0]["status"], dict(sent[0]["headers"])

        held = [asyncio.create_task(call("/api/v1/jobs")) for _ in range(2)]
        await asyncio.sleep(0.05)
        assert mw.in_flight == 2 and entered == 2
        assert await asyncio.wait_for(call("/healthz"), 5) == (200, {})  # not subject to the bound
        waiting = asyncio.create_task(call("/api/v1/jobs"))  # queued (max_queued=1) ...
        await asyncio.sleep(0.05)
        status, headers = await asyncio.wait_for(call("/api/v1/jobs"), 5)  # ... so this one is refused at once
        assert status == 503 and headers[b"retry-after"] == b"1"
        status, headers = await asyncio.wait_for(waiting, 5)  # the queued one times out after 0.3 s
        assert status == 503 and headers[b"retry-after"] == b"1"
        waiting = asyncio.create_task(call("/api/v1/jobs"))
        await asyncio.sleep(0.05)
        release.set()  # the two held requests finish: the waiter gets a slot handed over
        assert [await asyncio.wait_for(t, 5) for t in held] == [(200, {}), (200, {})]
        assert (await asyncio.wait_for(waiting, 5))[0] == 200
        assert mw.in_flight == 0 and not mw._waiters

    asyncio.run(scenario())


# -- failed keys and query keys ---------------------------------------------------------------------------
def test_failed_key_limiter_window():
    from egosim.api.guard import FailedKeyLimiter

    now = [1000.0]
    limiter = FailedKeyLimiter(3, 60.0, clock=lambda: now[0])
    limiter.succeeded("good")
    for _ in range(3):
        assert limiter.retry_after("1.2.3.4", "bad") is None
        limiter.failed("1.2.3.4", "bad")
        now[0] += 1
    assert limiter.retry_after("1.2.3.4", "other-bad") == pytest.approx(57.0)
    assert limiter.retry_after("1.2.3.4", "good") is None  # a key accepted before is never limited
    assert limiter.retry_after("1.2.3.4", None) is None  # a missing key is not a guess (401 as usual)
    assert limiter.retry_after("5.6.7.8", "bad") is None  # per address
    now[0] += 58
    assert limiter.retry_after("1.2.3.4", "bad") is None  # the window slid past the first two failures
    limiter.failed("1.2.3.4", "good")  # e.g. revoked since: no longer "known good" ...
    limiter.failed("1.2.3.4", "bad")
    assert limiter.retry_after("1.2.3.4", "good") == pytest.approx(1.0)  # ... so limited like any other


def test_failed_key_flood_gets_429_and_good_keys_go_on(strict_server):
    url, good = strict_server.url, strict_server.keys["a"]
    with httpx.Client(base_url=url, timeout=REQUEST_DEADLINE_S) as client:
        assert client.get("/api/v1/jobs", headers={"X-API-Key": good}).status_code == 200
        codes = []
        for i in range(12):
            bad = {"X-API-Key": f"egk_{secrets.token_urlsafe(16)}"}
            r = client.post("/api/v1/jobs", json={}, headers=bad) if i % 3 == 0 else client.get("/api/v1/jobs", headers=bad)
            codes.append(r.status_code)
            if r.status_code == 429:
                assert int(r.headers["retry-after"]) >= 1 and "too many failed" in r.json()["detail"], r.text
        assert codes[:5] == [401] * 5 and codes[5:] == [429] * 7, codes
        assert client.get("/api/v1/jobs", headers={"X-API-Key": good}).status_code == 200
        assert client.get("/api/v1/jobs").status_code == 401  # no key: still told what is missing
        assert client.get("/healthz").status_code == 200


@pytest.mark.parametrize("name", ["api_key", "key", "apikey", "x-api-key", "API_KEY"])
def test_key_in_query_string_is_400(sqlite_server, name):
    with sqlite_server.client() as client:  # even with a valid header: the URL must not carry a key
        r = client.get(f"/api/v1/jobs?{name}={sqlite_server.keys['a']}")
    assert r.status_code == 400 and "X-API-Key header" in r.json()["detail"], r.text


def test_healthz_is_fast_path(sqlite_server):
    started = time.monotonic()
    with sqlite_server.client(lab=None) as client:
        assert client.get("/healthz").status_code == 200
    assert time.monotonic() - started < REQUEST_DEADLINE_S
