"""Benchmark: property-based API fuzzing at scale (#19) — schemathesis over the committed OpenAPI document.

Run: .venv/bin/python bench/bench_schemathesis.py [--examples 200]

Runs tests/service/test_schemathesis.py (both backends: embedded SQLite + in-process pool, PostgreSQL + Celery/
Redis) with --examples generated cases per operation instead of the suite's 10, counts the requests made and
prints one markdown line: requests per backend, failures (any 5xx or schema violation fails the test), seconds.
Needs the services the suite needs (PostgreSQL, Redis).
"""

from __future__ import annotations

import argparse
import collections
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--examples", type=int, default=200, help="generated cases per operation and backend")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        count_file = Path(tmp) / "requests.txt"
        env = dict(os.environ, EGOSIM_SCHEMATHESIS_EXAMPLES=str(args.examples),
                   EGOSIM_SCHEMATHESIS_COUNT_FILE=str(count_file))  # fmt: skip
        started = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "pytest", "tests/service/test_schemathesis.py", "-q",
                               "-p", "no:cacheprovider", "--timeout", "3000"], cwd=ROOT, env=env,
                              capture_output=True, text=True)  # fmt: skip
        seconds = time.perf_counter() - started
        lines = count_file.read_text().splitlines() if count_file.exists() else []
    per_backend = collections.Counter(line.split()[0] for line in lines)
    summary = done.stdout.strip().splitlines()[-1] if done.stdout.strip() else done.stderr.strip()[-300:]
    print(f"| {args.examples} per operation | {sum(per_backend.values())} requests "
          f"({', '.join(f'{k} {v}' for k, v in sorted(per_backend.items()))}) | {summary} | {seconds:.0f} s |")
    if done.returncode:
        print(done.stdout[-4000:], file=sys.stderr)
    return done.returncode


if __name__ == "__main__":
    sys.exit(main())
