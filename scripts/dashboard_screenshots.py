#!/usr/bin/env python3
"""Screenshots of every dashboard view, regenerated from a real run: `egosim serve` on a temporary data folder,
the bundled sample uploaded, a MIMo job on it (every modality), then headless Chromium at 1280×800 on each view.
Writes docs/dashboard/*.png (and prints one JSON line with the job view's timings in this run).

    .venv/bin/python scripts/dashboard_screenshots.py [--frames 0:900] [--out docs/dashboard]

Needs Chromium (scripts/dev setup installs Debian's) and the mimo plugin; takes about a minute."""

from __future__ import annotations

import argparse
import base64
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def capture(page, path: Path, selector: str | None = None) -> None:
    """The viewport, or the whole of one element (scrolled to, full height)."""
    params: dict = {"format": "png"}
    if selector:
        box = page.eval(f"(r => [r.x + scrollX, r.y + scrollY, r.width, r.height])"
                        f"(document.querySelector({json.dumps(selector)}).getBoundingClientRect())")
        params |= {"clip": {"x": box[0], "y": box[1], "width": box[2], "height": box[3], "scale": 1},
                   "captureBeyondViewport": True}
    path.write_bytes(base64.b64decode(page.send("Page.captureScreenshot", **params)["data"]))
    print(f"wrote {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}", file=sys.stderr)


def studies(served, devtools, out: Path, tmp: Path, problems: list[str]) -> None:
    """A study: two 20 s pieces of the bundled sample × MIMo and EMFANT, and its invariance analysis."""
    from egosim.python_api import sample_path
    from egosim.session import load_session, save_session
    from egosim.testing.browser import enter_key, tab, wait_for_job

    whole = load_session(sample_path())
    ids = []
    with served.client() as api:
        for k, (a, b) in enumerate(((0, 600), (1200, 1800))):
            path = tmp / f"piece-{k}.npz"
            save_session(whole.slice(a, b), path)
            with open(path, "rb") as fh:
                ids.append(api.post("/api/v1/sessions", files={"file": (path.name, fh)},
                                    data={"name": f"bundled sample, frames {a}-{b}", "age_months": "4"}).json()["id"])
        batch = api.post("/api/v1/batches", json={"session_ids": ids, "embodiments": ["mimo", "emfant"]}).json()
        for job in batch["jobs"]:
            wait_for_job(api, job["id"], timeout=900)
        analysis = api.post("/api/v1/analyses", json={"kind": "invariance", "batch_id": batch["id"], "session_id": ids[0],
                                                      "options": {"k_max": 20}}).json()
        _wait_analysis(api, analysis["id"])
    with tab(devtools) as page:
        page.goto(f"{served.url}/dashboard/#/studies/{batch['id']}")
        enter_key(page, served.key)
        page.wait_for("document.querySelectorAll('#study-analyses img').length >= 1 || "
                      "!!document.querySelector('#study-analyses .empty')", timeout=120)
        page.wait_for("[...document.querySelectorAll('#study-analyses img')].every(i => i.complete)")
        capture(page, out / "study.png", "main")
        problems.extend(page.problems())


def _wait_analysis(api, analysis_id: str) -> None:
    import time

    deadline = time.monotonic() + 900
    while api.get(f"/api/v1/analyses/{analysis_id}").json()["status"] in ("queued", "running"):
        if time.monotonic() > deadline:
            raise TimeoutError(f"analysis {analysis_id} did not finish")
        time.sleep(0.5)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", default="0:900", help="frames of the bundled sample to run (start:stop)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "dashboard")
    args = parser.parse_args(argv)
    start, stop = (int(x) for x in args.frames.split(":"))

    from egosim.python_api import sample_path
    from egosim.testing.browser import chromium, enter_key, serve, tab, wait_for_job

    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="egosim-screens-") as tmp:
        data, profile = Path(tmp) / "data", Path(tmp) / "profile"
        data.mkdir()
        profile.mkdir()
        with serve(data) as served, chromium(profile) as devtools:
            with served.client() as api, open(sample_path(), "rb") as fh:
                session = api.post("/api/v1/sessions", files={"file": (sample_path().name, fh)},
                                   data={"name": "synthetic infant (bundled sample)", "age_months": "4"}).json()
                job = api.post("/api/v1/jobs", json={"session_id": session["id"], "embodiment": "mimo",
                                                     "frames": {"start": start, "stop": stop}}).json()
                done = wait_for_job(api, job["id"], timeout=900)
                if done["status"] != "succeeded":
                    print(f"the job did not succeed: {done.get('error')}", file=sys.stderr)
                    return 1
                view = api.get(f"/api/v1/jobs/{job['id']}/view").json()
                # the episode whose eye image shows most (largest PNG), for the eyes and the 3D view
                dt = view["duration_s"] / max(1, view["frames"] - 1)
                onsets = sorted({round((e["onset_s"] - view["t0_s"]) / dt) for e in view["episodes"]}) or [0]
                sizes = {f: len(api.get(f"/api/v1/jobs/{job['id']}/view/frames/{f}/eyes/left").content) for f in onsets}
                frame = max(sizes, key=sizes.get)

            with tab(devtools) as page:
                page.goto(f"{served.url}/dashboard/#/jobs")
                page.wait_for("!!document.querySelector('#no-key')")
                capture(page, args.out / "no-key.png")
                enter_key(page, served.key)
                page.goto(f"{served.url}/dashboard/#/sessions")
                page.wait_for("!!document.querySelector('#session-list table')")
                page.eval("document.querySelector('#session-list details')?.setAttribute('open', '')")
                capture(page, args.out / "sessions.png")
                page.goto(f"{served.url}/dashboard/#/jobs")
                page.wait_for("!!document.querySelector('#job-list table')")
                capture(page, args.out / "jobs.png")
                page.goto(f"{served.url}/dashboard/#/jobs/{job['id']}")
                page.wait_for("document.querySelector('#job-view-box')?.dataset.ready === 'yes'", timeout=120)
                timings = page.eval("window.egosimView.timings")
                page.eval(f"(s => {{ s.value = '{frame}'; s.dispatchEvent(new Event('input')); }})"
                          "(document.querySelector('#frame-slider'))")
                page.wait_for(f"Object.values(window.egosimView.eyes).every(f => f === {frame}) && "
                              f"window.egosimView.playback?.stats.frame === {frame}")
                page.eval("document.querySelector('#job-view').scrollIntoView()")
                capture(page, args.out / "job-view.png")  # what a 1280×800 screen shows first
                capture(page, args.out / "job-view-plots.png", "#job-view-box")  # the whole view
                capture(page, args.out / "job-report.png", "#report")
                page.wait_for("document.querySelectorAll('#episodes tbody tr').length > 0")
                capture(page, args.out / "review.png", "#episodes")
                problems = page.problems()
            studies(served, devtools, args.out, Path(tmp), problems)
    print(json.dumps({"job_frames": view["frames"], "frame_shown": frame, "timings_ms": timings,
                      "problems": problems}))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
