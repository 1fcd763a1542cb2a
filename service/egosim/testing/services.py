"""Helpers for tests that need real services or processes (PostgreSQL, Redis, Chromium, `egosim` itself)."""

from __future__ import annotations

import os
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


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
