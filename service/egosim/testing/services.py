"""Helpers for tests that need real services or processes (PostgreSQL, Redis, Chromium, `egosim` itself)."""

from __future__ import annotations

import os
import random
import socket
import sys
from pathlib import Path


def unavailable(reason: str) -> None:
    """Skip, unless CI says the services must be there (EGOSIM_REQUIRE_SERVICES=1): then it is a failure."""
    import pytest

    if os.environ.get("EGOSIM_REQUIRE_SERVICES"):
        pytest.fail(reason)
    pytest.skip(reason)


def egosim_command() -> list[str]:
    """The `egosim` console script beside this interpreter, or `python -m egosim.cli` when it is not installed."""
    script = Path(sys.executable).with_name("egosim")
    return [str(script)] if script.exists() else [sys.executable, "-m", "egosim.cli"]


def _ephemeral_ports() -> range:
    """The range the kernel takes outgoing connections' local ports from (Linux; IANA's range elsewhere)."""
    try:
        low, high = map(int, Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split())
    except (OSError, ValueError):
        low, high = 49152, 65535
    return range(low, high + 1)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now, outside the ephemeral range: between this check and
    the server's bind, no outgoing connection of a busy machine can take it (only another bind could)."""
    ephemeral = _ephemeral_ports()
    candidates = [p for p in range(20000, 32768) if p not in ephemeral] or list(range(1024, 20000))
    for port in random.Random().sample(candidates, min(200, len(candidates))):
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise RuntimeError("no free TCP port on 127.0.0.1 outside the ephemeral range")
