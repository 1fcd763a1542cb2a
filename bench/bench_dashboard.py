#!/usr/bin/env python3
"""First paint of the dashboard's job view on the whole bundled sample (2,900 frames, 96.7 s), in headless
Chromium at 1280×800 against `egosim serve`: a MIMo job with every modality, then the job view opened on a
freshly started server with nothing cached (cold: the view is built from streams.mcap on that first request),
again (warm), and after a restart with the view kept on disk.

"First paint" = from the job page's start to the position-error plot drawn with its data (the page's own
performance.now() marks, window.egosimView.timings); "all" = every plot drawn. Also the server's CPU time to
build the view once (egosim.dashboard.views.build_view, in this process). Writes docs/benchmarks/dashboard.md.

    .venv/bin/python bench/bench_dashboard.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "benchmarks" / "dashboard.md"


def open_view(devtools: str, served, job_id: str) -> dict:
    from egosim.testing.browser import enter_key, tab

    with tab(devtools) as page:
        page.goto(f"{served.url}/dashboard/#/sessions")
        enter_key(page, served.key)
        page.wait_for("!!document.querySelector('#session-list table')")
        page.eval(f"location.hash = '#/jobs/{job_id}'")
        page.wait_for("document.querySelector('#job-view-box')?.dataset.ready === 'yes'", timeout=180)
        cold = page.eval("window.egosimView.timings")
        page.eval("location.hash = '#/jobs'")
        page.wait_for("!!document.querySelector('#job-list table')")
        page.eval(f"location.hash = '#/jobs/{job_id}'")
        page.wait_for("window.egosimView.view.job_id && document.querySelector('#job-view-box')?.dataset.ready === 'yes'",
                      timeout=180)
        warm = page.eval("window.egosimView.timings")
        problems = page.problems()
    if problems:
        raise SystemExit(f"the page reported problems: {problems}")
    return {"cold": cold, "warm": warm}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="server restarts (cold opens)")
    args = parser.parse_args(argv)

    from egosim.dashboard.views import build_view
    from egosim.python_api import sample_path
    from egosim.testing.browser import chromium, serve, wait_for_job

    runs: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="egosim-bench-dash-") as tmp:
        data, profile = Path(tmp) / "data", Path(tmp) / "profile"
        data.mkdir()
        profile.mkdir()
        with chromium(profile) as devtools:
            with serve(data) as served, served.client() as api, open(sample_path(), "rb") as fh:
                session = api.post("/api/v1/sessions", files={"file": (sample_path().name, fh)},
                                   data={"name": "bundled sample", "age_months": "4"}).json()
                job = api.post("/api/v1/jobs", json={"session_id": session["id"], "embodiment": "mimo"}).json()
                done = wait_for_job(api, job["id"], timeout=1200)
                if done["status"] != "succeeded":
                    raise SystemExit(f"the job failed: {done.get('error')}")
                report = done["report"]
                sizes = {a["name"]: a["size"] for a in api.get(f"/api/v1/jobs/{job['id']}/artifacts").json()}
            for _ in range(args.repeats):
                for stored in data.glob("cache/views/*.view.npz"):
                    stored.unlink()  # nothing kept on disk either: the view is built from streams.mcap
                with serve(data) as served:  # a new process: nothing in memory
                    runs.append(open_view(devtools, served, job["id"]))
            with serve(data) as served:  # restarted once more: the view is read back from disk
                from_disk = open_view(devtools, served, job["id"])["cold"]
        mcap = next(data.rglob(f"jobs/{job['id']}/streams.mcap"))
        cpu = []
        for _ in range(args.repeats):
            c = time.process_time()
            build_view(mcap, report)
            cpu.append(time.process_time() - c)

    def med(kind: str, key: str) -> float:
        return statistics.median(r[kind][key] for r in runs)

    result = {
        "frames": report["frames"], "streams_mcap_mb": round(sizes["streams.mcap"] / 1e6, 1),
        "cold_first_paint_ms": round(med("cold", "first_paint_ms")), "cold_all_ms": round(med("cold", "all_ms")),
        "warm_first_paint_ms": round(med("warm", "first_paint_ms")), "warm_all_ms": round(med("warm", "all_ms")),
        "build_view_cpu_s": round(statistics.median(cpu), 3), "runs": runs,
        "restart_first_paint_ms": round(from_disk["first_paint_ms"]), "restart_all_ms": round(from_disk["all_ms"]),
    }
    verdict = ", ".join(f"{label} {'met' if result[key] <= 2000 else 'not met'}" for label, key in (
        ("cold", "cold_first_paint_ms"), ("after a restart", "restart_first_paint_ms"), ("warm", "warm_first_paint_ms")))
    load = Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(f"""# Dashboard: job view first paint

Measured {datetime.now(UTC):%Y-%m-%d %H:%M} UTC by `bench/bench_dashboard.py` on {platform.machine()} ({load} load
average at the end; a shared 2-core machine, so wall times are noisy). Headless Chromium (SwiftShader WebGL) at
1280×800 against `egosim serve` (SQLite, local storage), the whole bundled sample through MIMo with every
modality: {result['frames']} frames, streams.mcap {result['streams_mcap_mb']} MB. Medians of {args.repeats}.

| | first paint (position-error plot drawn) | every plot drawn |
|---|---|---|
| cold (first open after the server starts: the view is built from streams.mcap) | {result['cold_first_paint_ms']} ms | {result['cold_all_ms']} ms |
| after a restart (the view read back from `<data_dir>/cache/views/`) | {result['restart_first_paint_ms']} ms | {result['restart_all_ms']} ms |
| warm (opened again in the same server) | {result['warm_first_paint_ms']} ms | {result['warm_all_ms']} ms |

Target: first paint ≤ 2 s on this machine — {verdict}. Building the whole view (decoding the MCAP's series once,
in the API process; `/tf` and the eye images are read later, on demand) costs {result['build_view_cpu_s']} s of
CPU; the cold open waits only for the first paint's part (keypoints, limit sensor, episodes), the rest is decoded
in the background. The view is then kept on disk, so only the first open of a job after it finished pays it (a
restart, or another API process, reads it back).

Raw numbers (ms, the page's own marks: overview answered, first paint, all plots):

```json
{json.dumps(runs, indent=1)}
```
""")
    print(json.dumps({k: v for k, v in result.items() if k != "runs"}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
