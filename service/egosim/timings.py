"""Where a job's time goes: `report.json` → `"timings"` (CONTRACT §14).

Steps are timed back to back, so they sum to the job's wall time (`total`); a step whose plugin reports its own
parts (`details["timings"]` of `Retargeted` or of `replay`'s result, seconds per part) is split into
`"retarget:ik"`, `"replay:vision"`, … plus `"<step>:other"` for what the parts leave, so the sum still holds.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any


class Stopwatch:
    """Times consecutive steps of one job; `report()` gives the `timings` object."""

    def __init__(self, already: Mapping[str, float] | None = None) -> None:
        self.started = time.perf_counter()
        self.steps: dict[str, float] = {}
        self.before = dict(already or {})  # steps timed by the caller before this one started (import)

    @contextmanager
    def step(self, name: str) -> Iterator[None]:
        begun = time.perf_counter()
        try:
            yield
        finally:
            self.steps[name] = self.steps.get(name, 0.0) + time.perf_counter() - begun

    def split(self, name: str, parts: Any) -> None:
        """Replace step `name` by the plugin's parts of it (ignored unless a {str: seconds} mapping)."""
        if name not in self.steps or not isinstance(parts, Mapping):
            return
        clean = {str(k): float(v) for k, v in parts.items() if isinstance(v, (int, float)) and v >= 0}
        whole = self.steps[name]
        split = {f"{name}:{part}": seconds for part, seconds in clean.items()}
        split[f"{name}:other"] = max(whole - sum(clean.values()), 0.0)
        # in place, so the steps stay in the order they ran
        self.steps = {k2: v2 for k, v in self.steps.items() for k2, v2 in (split.items() if k == name else [(k, v)])}

    def report(self) -> dict[str, float]:
        """Every step in seconds, `other` for the time between them, and `total`."""
        elapsed = time.perf_counter() - self.started
        out = {**self.before, **self.steps}
        out["other"] = max(elapsed - sum(self.steps.values()), 0.0)
        out["total"] = elapsed + sum(self.before.values())
        return {k: round(v, 4) for k, v in out.items()}
