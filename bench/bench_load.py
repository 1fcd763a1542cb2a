"""Benchmark: the request path under load (#19) — 200 pollers + 20 submitters against a real `egosim serve`.

Run: .venv/bin/python bench/bench_load.py [--duration 60] [--backends embedded,postgres,celery] [--out FILE]

Per backend, `egosim serve` runs in its own process: "embedded" is the default SQLite file with in-process job
workers; "postgres" is a fresh schema in EGOSIM_TEST_POSTGRES_URL's database (dropped afterwards), also with
in-process workers; "celery" is that PostgreSQL plus a broker (EGOSIM_TEST_REDIS_URL, queues of its own) and one
`egosim worker` process, so the API process runs no jobs.
This process then runs, for --duration seconds: --pollers tasks that each GET /api/v1/jobs/{id} every
--poll-interval s (a job of their lab), --submitters tasks that each POST /api/v1/jobs (a few frames on a small
session) every --submit-interval s, and one sampler that GETs /healthz every 0.1 s. Every request has its own
connection budget (no client-side queueing) and a 30 s timeout.

It prints a markdown table (and writes it to --out when given): poll and submit latency p50/p99, requests per
second, errors (anything but the expected 200/202: 5xx — 503 counted apart — and client timeouts), /healthz p99,
and whether #19's targets are met: 0 errors, poll p99 <= 500 ms, /healthz p99 <= 100 ms. The load generator
shares the machine with the server, so figures depend on the machine and on whatever else runs on it.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import datetime as dt
import json
import os
import platform
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from collections import Counter
from pathlib import Path

import httpx
from egosim.testing.services import postgres_schema

ROOT = Path(__file__).resolve().parents[1]
REDIS_URL = os.environ.get("EGOSIM_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")
POSTGRES_URL = os.environ.get("EGOSIM_TEST_POSTGRES_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test")
TARGETS = {"errors": 0, "poll_p99_ms": 500.0, "healthz_p99_ms": 100.0}
REQUEST_TIMEOUT_S = 30.0


def pct(values: list[float], q: float) -> float | None:
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, round(q / 100 * len(ordered)) - 1))]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def egosim_process(args: list[str], env: dict[str, str], log: Path):
    """`python -m egosim.cli ARGS` with only `env`'s EGOSIM_* settings, output to `log`; stopped afterwards."""
    full_env = {k: v for k, v in os.environ.items() if not k.startswith("EGOSIM_")} | env
    with open(log, "wb") as out:
        proc = subprocess.Popen([sys.executable, "-m", "egosim.cli", *args], env=full_env, stdout=out,
                                stderr=subprocess.STDOUT)  # fmt: skip
    try:
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextlib.contextmanager
def served(env: dict[str, str], log: Path):
    """`egosim serve` in a subprocess on a free port; yields (URL, pid) once /healthz answers."""
    port = free_port()
    with egosim_process(["serve", "--port", str(port), "--log-level", "warning"], env, log) as proc:
        url = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 120
        while True:
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(f"{url}/healthz", timeout=2).status_code == 200:
                    break
            if proc.poll() is not None or time.monotonic() > deadline:
                raise SystemExit(f"egosim serve did not start; see {log}:\n{log.read_text()[-2000:]}")
            time.sleep(0.2)
        yield url, proc.pid


def worker(env: dict[str, str], log: Path):
    """One `egosim worker --concurrency 1` (Celery) process, as a context manager."""
    return egosim_process(["worker", "--concurrency", "1"], env, log)


def make_key(database_url: str) -> str:
    from egosim.db.engine import Database
    from egosim.db.keys import create_key

    db = Database(database_url)
    with db.session() as s:
        key = create_key(s, f"bench-{uuid.uuid4().hex[:8]}", "bench_load").key
    db.dispose()
    return key


def small_session(directory: Path) -> Path:
    from egosim.calibration import BodyCalibration
    from egosim.session import save_session
    from egosim.testing.motions import supine_motion

    path = directory / "bench-supine.npz"
    save_session(supine_motion(BodyCalibration.for_age(8.0), n_frames=60, fps=30.0, seed=3), path)
    return path


def choose_embodiment() -> str:
    from egosim import registry

    available = registry.available()
    for name in ("stick", "mimo"):
        if name in available:
            return name
    if not available:
        raise SystemExit("no embodiment plugin is available; see egosim plugins")
    return available[0]


class RawConnection:
    """One keep-alive HTTP/1.1 connection that sends prepared requests and reads the answer's status and body —
    a load generator that costs the 2-core machine a small fraction of what httpx does per request (httpx alone
    topped out near 190 polls/s here, so it, not the server, set the figures; `--client httpx` keeps it)."""

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, port
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None

    async def _connect(self) -> None:
        self.reader, self.writer = await asyncio.open_connection(self.host, self.port)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.reader = self.writer = None

    async def request(self, head: bytes, body: bytes = b"") -> tuple[int, bytes]:
        for attempt in (0, 1):  # a keep-alive connection the server closed between requests: reconnect once
            if self.writer is None:
                await self._connect()
            try:
                self.writer.write(head + body)
                await self.writer.drain()
                header = await self.reader.readuntil(b"\r\n\r\n")
                break
            except (ConnectionError, asyncio.IncompleteReadError):
                self.close()
                if attempt:
                    raise
        status = int(header[9:12])
        lower = header.lower()
        start = lower.find(b"\r\ncontent-length:")
        if start >= 0:
            end = lower.index(b"\r\n", start + 2)
            payload = await self.reader.readexactly(int(lower[start + 17 : end]))
        elif b"transfer-encoding: chunked" in lower:
            chunks = []
            while size := int((await self.reader.readuntil(b"\r\n")).strip(), 16):
                chunks.append(await self.reader.readexactly(size))
                await self.reader.readexactly(2)
            await self.reader.readexactly(2)
            payload = b"".join(chunks)
        else:
            payload = b""
        if b"\r\nconnection: close" in lower:
            self.close()
        return status, payload


def raw_request(method: str, path: str, host: str, key: str | None, body: bytes = b"") -> bytes:
    lines = [f"{method} {path} HTTP/1.1", f"Host: {host}"]
    if key:
        lines.append(f"X-API-Key: {key}")
    if body or method == "POST":
        lines += ["Content-Type: application/json", f"Content-Length: {len(body)}"]
    return ("\r\n".join(lines) + "\r\n\r\n").encode()


async def load(url: str, key: str, session_path: Path, embodiment: str, args: argparse.Namespace) -> dict:
    limits = httpx.Limits(max_connections=args.pollers + args.submitters + 10,
                          max_keepalive_connections=args.pollers + args.submitters + 10,
                          keepalive_expiry=2.0)  # below uvicorn's 5 s, so no request races a server-side close
    poll_ms: list[float] = []
    submit_ms: list[float] = []
    health_ms: list[float] = []
    outcomes: Counter[str] = Counter()
    async with httpx.AsyncClient(base_url=url, headers={"X-API-Key": key}, limits=limits,
                                 timeout=REQUEST_TIMEOUT_S) as client, \
            httpx.AsyncClient(base_url=url, timeout=REQUEST_TIMEOUT_S) as prober:
        r = await client.post("/api/v1/sessions", files={"file": (session_path.name, session_path.read_bytes())})
        r.raise_for_status()
        session_id = r.json()["id"]
        job = {"session_id": session_id, "embodiment": embodiment, "frames": {"start": 0, "stop": 5}}
        r = await client.post("/api/v1/jobs", json=job)
        r.raise_for_status()
        job_id = r.json()["id"]
        stop_at = time.perf_counter() + args.duration

        host, port = url.removeprefix("http://").rsplit(":", 1)
        raw = args.client == "raw"
        job_body = json.dumps(job).encode()
        poll_head = raw_request("GET", f"/api/v1/jobs/{job_id}", host, key)
        submit_head = raw_request("POST", "/api/v1/jobs", host, key, job_body)
        health_head = raw_request("GET", "/healthz", host, None)

        async def timed(call, expected: int, into: list[float], kind: str) -> None:
            started = time.perf_counter()
            try:
                status = await asyncio.wait_for(call(), REQUEST_TIMEOUT_S)
            except (httpx.HTTPError, OSError, asyncio.IncompleteReadError, TimeoutError) as exc:
                outcomes[f"{kind} {type(exc).__name__}"] += 1
                return
            into.append((time.perf_counter() - started) * 1000)
            outcomes[f"{kind} {status}" if status != expected else f"{kind} ok"] += 1

        def caller(head: bytes, body: bytes, fallback):
            """A call returning the status: over its own raw connection, or through httpx."""
            if not raw:
                return lambda: _status(fallback())
            conn = RawConnection(host, int(port))

            async def call() -> int:
                try:
                    return (await conn.request(head, body))[0]
                except BaseException:
                    conn.close()
                    raise

            return call

        async def poller(i: int) -> None:
            call = caller(poll_head, b"", lambda: client.get(f"/api/v1/jobs/{job_id}"))
            await asyncio.sleep(args.poll_interval * i / args.pollers)  # spread the first wave
            while time.perf_counter() < stop_at:
                await timed(call, 200, poll_ms, "poll")
                await asyncio.sleep(args.poll_interval)

        async def submitter(i: int) -> None:
            call = caller(submit_head, job_body, lambda: client.post("/api/v1/jobs", json=job))
            await asyncio.sleep(args.submit_interval * i / max(1, args.submitters))
            while time.perf_counter() < stop_at:
                await timed(call, 202, submit_ms, "submit")
                await asyncio.sleep(args.submit_interval)

        async def sampler() -> None:
            call = caller(health_head, b"", lambda: prober.get("/healthz"))
            while time.perf_counter() < stop_at:
                await timed(call, 200, health_ms, "healthz")
                await asyncio.sleep(0.1)

        started, cpu_started = time.perf_counter(), time.process_time()
        await asyncio.gather(*(poller(i) for i in range(args.pollers)), *(submitter(i) for i in range(args.submitters)),
                             sampler())
        elapsed = time.perf_counter() - started
        after = caller(health_head, b"", lambda: prober.get("/healthz"))
        for _ in range(3):  # right after the load
            await timed(after, 200, health_ms, "healthz")
        client_cpu = time.process_time() - cpu_started
    errors = sum(n for what, n in outcomes.items() if not what.endswith(" ok"))
    busy = sum(n for what, n in outcomes.items() if what.endswith(" 503"))
    requests = sum(outcomes.values())
    return {
        "requests": requests, "rps": requests / elapsed, "errors": errors, "busy_503": busy,
        "poll_p50": pct(poll_ms, 50), "poll_p99": pct(poll_ms, 99), "submit_p50": pct(submit_ms, 50),
        "submit_p99": pct(submit_ms, 99), "healthz_p99": pct(health_ms, 99), "healthz_n": len(health_ms),
        "outcomes": dict(sorted(outcomes.items())),
        "client_cpu_ms_per_request": 1000 * client_cpu / max(1, requests),
    }


async def _status(response) -> int:
    return (await response).status_code


def run_backend(entry: str, args: argparse.Namespace, workdir: Path, session_path: Path, embodiment: str) -> dict:
    """`entry`: a backend, optionally with variants: "+thread" (jobs in the API process, EGOSIM_JOB_ISOLATION),
    "+Np" (N API processes, EGOSIM_API_PROCESSES), e.g. "embedded+thread" or "postgres+2p"."""
    name, *variants = entry.split("+")
    data_dir = workdir / entry.replace("+", "-")
    data_dir.mkdir()
    env = {"EGOSIM_DATA_DIR": str(data_dir), "EGOSIM_WORKERS": str(args.workers)}
    for variant in variants:
        if variant == "thread":
            env["EGOSIM_JOB_ISOLATION"] = "thread"
        elif variant.endswith("p") and variant[:-1].isdigit():
            env["EGOSIM_API_PROCESSES"] = variant[:-1]
        else:
            raise SystemExit(f"unknown variant {variant!r} in {entry!r}; use +thread or +Np")
    if args.max_in_flight:
        env["EGOSIM_API_MAX_IN_FLIGHT"] = str(args.max_in_flight)
    with contextlib.ExitStack() as stack:
        if name in ("postgres", "celery"):
            env["EGOSIM_DATABASE_URL"] = stack.enter_context(postgres_schema(POSTGRES_URL, "egosim_bench"))
        if name == "celery":  # jobs in a worker process of their own: the API process only answers requests
            env["EGOSIM_BROKER_URL"] = REDIS_URL
            env["EGOSIM_QUEUE_PREFIX"] = f"egosim-bench-{uuid.uuid4().hex[:8]}"
            stack.enter_context(worker(env, workdir / f"{name}-worker.log"))
        database_url = env.get("EGOSIM_DATABASE_URL") or f"sqlite:///{(data_dir / 'egosim.sqlite3').resolve()}"
        url, pid = stack.enter_context(served(env, workdir / f"{name}-serve.log"))
        key = make_key(database_url)
        print(f"{name}: {args.pollers} pollers + {args.submitters} submitters for {args.duration:g} s ...", file=sys.stderr)
        before = process_cpu_s(pid)
        result = asyncio.run(load(url, key, session_path, embodiment, args))
        # The API process alone (its job child processes are not counted): what one request costs the server.
        result["server_cpu_ms_per_request"] = 1000 * (process_cpu_s(pid) - before) / max(1, result["requests"])
        return result


def process_cpu_s(pid: int) -> float:
    """User + system CPU seconds of one process so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def ms(value: float | None) -> str:
    return "–" if value is None else f"{value:.0f}" if value >= 10 else f"{value:.1f}"


def table(results: dict[str, dict], args: argparse.Namespace) -> str:
    lines = [
        f"## Request path under load ({dt.date.today().isoformat()})",
        "",
        f"{args.pollers} pollers (every {args.poll_interval:g} s) + {args.submitters} submitters (every "
        f"{args.submit_interval:g} s) for {args.duration:g} s, `egosim serve` with {args.workers} in-process worker(s), "
        f"in-flight bound {args.max_in_flight or 'default'}, {args.client} client; "
        f"{platform.machine()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at the end "
        "(client and server on the same machine).",
        "",
        "| backend | requests | req/s | poll p50 ms | poll p99 ms | submit p50 ms | submit p99 ms | errors (503) "
        "| /healthz p99 ms | server / client CPU ms per request | targets met |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        met = (r["errors"] <= TARGETS["errors"] and (r["poll_p99"] or 1e9) <= TARGETS["poll_p99_ms"]
               and (r["healthz_p99"] or 1e9) <= TARGETS["healthz_p99_ms"])
        lines.append(f"| {name} | {r['requests']} | {r['rps']:.0f} | {ms(r['poll_p50'])} | {ms(r['poll_p99'])} | "
                     f"{ms(r['submit_p50'])} | {ms(r['submit_p99'])} | {r['errors']} ({r['busy_503']}) | "
                     f"{ms(r['healthz_p99'])} | {r['server_cpu_ms_per_request']:.2f} / {r['client_cpu_ms_per_request']:.2f} | "
                     f"{'yes' if met else 'no'} |")
    lines += ["", f"Targets (#19): {TARGETS['errors']} errors, poll p99 ≤ {TARGETS['poll_p99_ms']:g} ms, /healthz p99 ≤ "
              f"{TARGETS['healthz_p99_ms']:g} ms.", ""]
    for name, r in results.items():
        lines.append(f"- {name} outcomes: " + ", ".join(f"{k} {v}" for k, v in r["outcomes"].items()))
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of load per backend")
    parser.add_argument("--backends", default="embedded,postgres,celery",
                        help="comma list of embedded, postgres (both with in-process job workers), celery (PostgreSQL + "
                             "Redis + one worker process); a variant may follow: +thread (jobs in the API process), "
                             "+Np (N API processes)")  # fmt: skip
    parser.add_argument("--pollers", type=int, default=200)
    parser.add_argument("--poll-interval", type=float, default=1.0, help="seconds between one poller's requests")
    parser.add_argument("--submitters", type=int, default=20)
    parser.add_argument("--submit-interval", type=float, default=5.0, help="seconds between one submitter's jobs")
    parser.add_argument("--workers", type=int, default=1, help="in-process job workers of the server")
    parser.add_argument("--max-in-flight", type=int, help="the server's EGOSIM_API_MAX_IN_FLIGHT (default: its own)")
    parser.add_argument("--client", choices=("raw", "httpx"), default="raw",
                        help="load generator: prepared requests on raw keep-alive connections (light), or httpx")
    parser.add_argument("--out", type=Path, help="also write the markdown table here")
    args = parser.parse_args(argv)
    embodiment = choose_embodiment()
    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="egosim-bench-load-") as tmp:
        workdir = Path(tmp)
        session_path = small_session(workdir)
        for entry in args.backends.split(","):
            if entry.split("+")[0] not in ("embedded", "postgres", "celery"):
                raise SystemExit(f"unknown backend {entry!r}; use embedded, postgres and/or celery")
            results[entry] = run_backend(entry, args, workdir, session_path, embodiment)
    text = table(results, args)
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
