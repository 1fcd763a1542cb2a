"""The dashboard in a real headless Chromium against a real `egosim serve`: key, upload, job, report, artifacts,
errors. The page's numbers are checked against what the API says about the same job."""

from __future__ import annotations

import json
import re
import time
from pathlib import Path

import httpx
import pytest
from egosim.testing.browser import enter_key

SCREENSHOT_DIR = Path("/tmp")


def test_root_redirects_and_pages_are_served_with_a_strict_policy(served):
    r = httpx.get(f"{served.url}/", follow_redirects=False)
    assert r.status_code == 307 and r.headers["location"] == "/dashboard/"
    page = httpx.get(f"{served.url}/dashboard/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    assert "default-src 'self'" in page.headers["content-security-policy"]
    for asset, kind in [("app.js", "javascript"), ("api.js", "javascript"), ("dashboard.css", "text/css"),
                        ("vendor/uplot/uPlot.esm.js", "javascript"), ("vendor/uplot/uPlot.min.css", "text/css"),
                        ("vendor/three/three.module.js", "javascript"), ("vendor/three/three.core.js", "javascript"),
                        ("vendor/three/OrbitControls.js", "javascript")]:
        r = httpx.get(f"{served.url}/dashboard/{asset}")
        assert r.status_code == 200 and kind in r.headers["content-type"], asset
    assert httpx.get(f"{served.url}/dashboard/__init__.py").status_code == 404
    paths = httpx.get(f"{served.url}/openapi.json").json()["paths"]
    assert not [p for p in paths if p == "/" or p.startswith("/dashboard")]


STATIC = Path(__file__).resolve().parents[2] / "service" / "egosim" / "dashboard" / "static"


def test_pages_load_nothing_from_elsewhere():
    own = [p for p in STATIC.iterdir() if p.is_file()]
    assert {"index.html", "app.js", "job.js"} <= {p.name for p in own}
    for path in own:
        text = path.read_text()
        assert "http://" not in text and "https://" not in text, f"{path.name} refers to another origin"
    # the vendored libraries mention URLs in comments and messages, but import and fetch nothing from elsewhere
    vendored = sorted((STATIC / "vendor").rglob("*.js"))
    assert {p.name for p in vendored} >= {"uPlot.esm.js", "three.module.js", "three.core.js", "OrbitControls.js"}
    for path in vendored:
        imports = re.findall(r"""(?:^|\n)\s*(?:import|export)\b[^;'"]*?from\s*['"]([^'"]+)['"]""", path.read_text())
        assert all(spec.startswith("./") for spec in imports), (path.name, imports)
        assert not re.search(r"""import\(\s*['"]https?:""", path.read_text()), path.name


def test_vendored_libraries_have_their_licences_and_versions():
    notes = (STATIC / "vendor" / "VERSIONS.md").read_text()
    for folder in ("uplot", "three"):
        assert (STATIC / "vendor" / folder / "LICENSE").read_text().startswith("The MIT License"), folder
        assert f"| `{folder}/` | [{folder}]" in notes
    assert "1.6.32" in notes and "0.187.0" in notes
    assert "'187'" in (STATIC / "vendor" / "three" / "three.core.js").read_text()[:2000]  # REVISION matches the note


def assert_shows(text: str, value: float, decimals: int) -> None:
    """The page's number, rounded to `decimals` (or its "< 0.01" for a tiny one), agrees with the API's value.

    The tolerance is a little over half a unit in the last place: a value exactly on a rounding boundary
    (0.0615 shown as "0.062") is binary-inexact, so exactly half a unit would fail by chance."""
    abs_tol = 0.51 * 10**-decimals
    if value is None:
        assert text == "–", text
        return
    if text.startswith("< "):
        assert 0 < value < float(text[2:]), (text, value)
    else:
        assert float(text.replace(",", "")) == pytest.approx(value, rel=0, abs=abs_tol), (text, value)


def test_upload_run_a_job_and_read_its_report(served, page, session_file, stick_plugin, tmp_path):
    page.goto(f"{served.url}/")  # the redirect takes the browser to /dashboard/
    assert page.eval("location.pathname") == "/dashboard/"
    enter_key(page, served.key)
    assert page.eval("sessionStorage.getItem('egosim.apiKey')") == served.key

    # Plugins: the example plugin is listed with its status and modalities.
    page.click("a[data-nav=plugins]")
    page.wait_for("document.querySelector('main table') !== null")
    plugins = {p["name"]: p for p in served.client().get("/api/v1/plugins").json()}
    row = page.wait_for("[...document.querySelectorAll('main tbody tr')].map(r => r.innerText)"
                        ".find(t => t.startsWith('stick'))")
    assert plugins["stick"]["version"] in row and "ok" in row
    for modality in plugins["stick"]["modalities"]:
        assert modality in row
    assert page.unlabelled_controls() == []

    # Sessions: upload with an age, see it in the table.
    page.click("a[data-nav=sessions]")
    page.wait_for("!!document.querySelector('#upload-file')")
    page.set_file("#upload-file", session_file)
    page.type_into("#upload-name", "dashboard supine")
    page.type_into("#upload-age", "8")
    page.click("#upload-submit")
    status = page.wait_for("(t => t.startsWith('Uploaded') || t.startsWith('Already') ? t : '')"
                           "(document.querySelector('#upload-status').innerText)")
    assert "45 frames" in status, status
    sessions = served.client().get("/api/v1/sessions").json()["data"]
    session = next(s for s in sessions if s["name"] == "dashboard supine")
    assert session["age_months"] == 8.0
    page.wait_for(f"document.querySelector('#session-list').innerText.includes({json.dumps(session['id'][:8])})")
    page.screenshot(SCREENSHOT_DIR / "egosim-dashboard-sessions.png")
    assert page.unlabelled_controls() == []

    # Jobs: "New job" from the session row preselects it; pick the stick embodiment and one modality.
    page.click(f"a[href='#/jobs?session={session['id']}']")
    page.wait_for("!!document.querySelector('#job-form')")
    assert page.eval("document.querySelector('#job-session').value") == session["id"]
    assert page.unlabelled_controls() == []
    page.eval("(s => { s.value = 'stick'; s.dispatchEvent(new Event('change')); })(document.querySelector('#job-embodiment'))")
    offered = page.eval("[...document.querySelectorAll('#job-modalities input')].map(i => i.value)")
    assert offered == plugins["stick"]["modalities"]
    keep = offered[:1]
    for box in offered[1:]:
        page.click(f"#job-modalities input[value={box}]")
    page.click("#job-submit")
    job_id = page.wait_for("(m => m ? m[1] : '')(location.hash.match(/^#\\/jobs\\/([0-9a-f]{32})$/))")

    # Job detail refreshes itself until the job is done.
    page.wait_for("['succeeded', 'failed', 'cancelled'].includes("
                  "document.querySelector('#job-status')?.dataset.status)", timeout=60)
    job = served.client().get(f"/api/v1/jobs/{job_id}").json()
    assert job["status"] == "succeeded", job
    assert job["modalities"] == keep
    report = job["report"]
    page.wait_for("document.querySelectorAll('#artifacts [data-artifact]').length > 0")
    page.screenshot(SCREENSHOT_DIR / "egosim-dashboard-job.png")

    shown = page.eval("Object.fromEntries([...document.querySelectorAll('[data-metric]')]"
                      ".map(m => [m.dataset.metric, m.querySelector('.metric-value').innerText]))")
    for key in ("mae_position_mm", "mae_orientation_deg", "mae_velocity_deg_per_step", "frames", "fps",
                "frames_per_second", "position_scale"):
        decimals = {"frames": 0, "frames_per_second": 0, "fps": 2}.get(key, 3)  # as the page rounds them
        assert_shows(shown[key], report[key], decimals)
    assert shown["frames"] == "45"
    per_keypoint = page.eval("Object.fromEntries([...document.querySelectorAll('[data-keypoint]')]"
                             ".map(k => [k.dataset.keypoint, k.innerText]))")
    assert per_keypoint.keys() == report["per_keypoint_mae_mm"].keys()
    for name, value in report["per_keypoint_mae_mm"].items():
        assert_shows(per_keypoint[name], value, decimals=2)
    limited = page.eval("Object.fromEntries([...document.querySelectorAll('[data-limited]')]"
                        ".map(k => [k.dataset.limited, k.innerText]))")
    assert limited == {k: v["limited_by"] for k, v in report["fit_floor"]["per_keypoint"].items()}
    timings = page.eval("Object.fromEntries([...document.querySelectorAll('[data-timing]')]"
                        ".map(t => [t.dataset.timing, t.innerText]))")
    assert timings.keys() == report["timings"].keys()
    assert_shows(timings["total"], report["timings"]["total"], decimals=3)
    flags = page.eval("Object.fromEntries([...document.querySelectorAll('[data-flag]')].map(f => [f.dataset.flag, f.innerText]))")
    assert flags["flagged_frames"] == str(report["quality"]["flagged_frames"])
    topics = page.eval("Object.fromEntries([...document.querySelectorAll('[data-topic]')].map(t => [t.dataset.topic, t.innerText]))")
    assert {t: int(n.replace(",", "")) for t, n in topics.items()} == report["streams"]

    artifacts = served.client().get(f"/api/v1/jobs/{job_id}/artifacts").json()
    links = page.eval("[...document.querySelectorAll('#artifacts [data-artifact]')].map(a => a.getAttribute('href'))")
    assert links == [f"/api/v1/jobs/{job_id}/artifacts/{a['name']}" for a in artifacts]
    assert {"report.json", "streams.mcap"} <= {a["name"] for a in artifacts}

    # Clicking a link downloads the file with the key (a plain link could not send it).
    page.send("Page.setDownloadBehavior", behavior="allow", downloadPath=str(tmp_path))
    page.click("#artifacts [data-artifact='report.json']")
    saved = tmp_path / "report.json"
    deadline = time.monotonic() + 20
    while not (saved.exists() and saved.stat().st_size == next(a["size"] for a in artifacts if a["name"] == "report.json")):
        assert time.monotonic() < deadline, f"report.json was not downloaded: {list(tmp_path.iterdir())}"
        time.sleep(0.1)
    assert json.loads(saved.read_text())["mae_position_mm"] == report["mae_position_mm"]

    # The jobs list shows it, filtered by status.
    page.click("a[data-nav=jobs]")
    page.wait_for("!!document.querySelector('#filter-status')")
    page.eval("(s => { s.value = 'succeeded'; s.dispatchEvent(new Event('change', {bubbles: true})); })"
              "(document.querySelector('#filter-status'))")
    page.wait_for(f"!!document.querySelector(\"#job-list a[href='#/jobs/{job_id}']\")")
    page.screenshot(SCREENSHOT_DIR / "egosim-dashboard-jobs.png")
    page.eval("(s => { s.value = 'failed'; s.dispatchEvent(new Event('change', {bubbles: true})); })"
              "(document.querySelector('#filter-status'))")
    # the failed filter drops this (succeeded) job; other tests on this server may have failed jobs of their own
    page.wait_for(f"!document.querySelector(\"#job-list a[href='#/jobs/{job_id}']\")")

    # Deleting the session (two clicks) removes it and its jobs.
    page.click("a[data-nav=sessions]")
    delete = "#session-list button[aria-label='Delete session dashboard supine']"
    page.click(delete)
    page.wait_for("!![...document.querySelectorAll('#session-list button')].find(b => b.innerText === 'Confirm delete')")
    page.click("#session-list button[data-armed=yes]")
    page.wait_for("document.querySelector('#upload-status').innerText.startsWith('Deleted')")
    assert served.client().get(f"/api/v1/jobs/{job_id}").status_code == 404
    assert not page.eval("document.querySelector('#error').hidden === false")
    assert page.problems() == []  # no script errors, nothing refused by the page's Content-Security-Policy


def test_wrong_key_shows_the_api_error(served, page):
    page.goto(f"{served.url}/dashboard/#/plugins")
    enter_key(page, "egk_not-a-real-key")
    # waits for this key's error itself: an error from the keyless page load must not be taken for it
    text = page.wait_for("(e => !e.hidden && e.innerText.includes('invalid or revoked') ? e.innerText : '')"
                         "(document.querySelector('#error'))")
    assert "invalid or revoked API key" in text and "401" in text
    page.screenshot(SCREENSHOT_DIR / "egosim-dashboard-wrong-key.png")

    # without a key the page says how to get one, and asks the API nothing
    page.click("#key-forget")
    help_text = page.wait_for("document.querySelector('#no-key')?.innerText")
    assert "egosim keys create --lab" in help_text and "API key" in help_text
    assert page.eval("document.querySelector('#error').hidden")
    assert page.problems() == []


def test_a_page_without_a_key_explains_how_to_get_one(served, page):
    for route in ("#/jobs", "#/sessions", "#/jobs/0123456789abcdef0123456789abcdef"):
        page.goto(f"{served.url}/dashboard/{route}")
        text = page.wait_for("document.querySelector('#no-key')?.innerText")
        assert "egosim keys create --lab YOUR-LAB" in text and "egk_" in text
        assert page.eval("document.querySelector('#error').hidden"), page.text("#error")
        assert page.eval("document.activeElement.id") == "api-key"  # the field to paste it in has the focus
    assert page.problems() == []


def test_a_bad_upload_shows_the_api_detail(served, page, tmp_path):
    bad = tmp_path / "notes.txt"
    bad.write_text("not a motion capture file\n")
    page.goto(f"{served.url}/dashboard/#/sessions")
    enter_key(page, served.key)
    page.wait_for("!!document.querySelector('#upload-file')")
    page.set_file("#upload-file", bad)
    page.click("#upload-submit")
    text = page.wait_for("(e => e.hidden ? '' : e.innerText)(document.querySelector('#error'))")
    with open(bad, "rb") as fh:
        api = served.client().post("/api/v1/sessions", files={"file": (bad.name, fh)})
    assert api.status_code >= 400
    assert api.json()["detail"] in text and str(api.status_code) in text


def test_cancel_from_the_list_and_the_detail_while_the_list_refreshes_itself(served, page, tmp_path, stick_plugin):
    from egosim.calibration import BodyCalibration
    from egosim.session import save_session
    from egosim.testing.motions import supine_motion

    # One in-process worker: a long job runs while the next two wait behind it in the queue.
    save_session(supine_motion(BodyCalibration.for_age(6.0), n_frames=1500, fps=30.0, seed=5), tmp_path / "long.npz")
    with served.client() as api, open(tmp_path / "long.npz", "rb") as fh:
        session = api.post("/api/v1/sessions", files={"file": ("long.npz", fh)}, data={"name": "long"}).json()
        # The long job holds half-way until a file that never appears, so it is still running when cancelled
        # however fast or slow the machine is.
        held = {"hold_until": str(tmp_path / "never")}
        ids = [api.post("/api/v1/jobs", json={"session_id": session["id"], "embodiment": "stick", "options": options}).json()["id"]
               for options in (held, {}, {})]
    long_job, by_api, by_list = ids

    page.goto(f"{served.url}/dashboard/#/jobs")
    enter_key(page, served.key)
    page.wait_for(f"!!document.querySelector(\"#job-list a[href='#/jobs/{by_api}']\")")
    assert "refreshing while jobs run" in page.text("#job-list")

    def row_text(job_id: str) -> str:
        return f"document.querySelector(\"#job-list a[href='#/jobs/{job_id}']\")?.closest('tr')?.innerText ?? ''"

    # Cancelled elsewhere: the list shows it without being told to refresh.
    with served.client() as api:
        assert api.post(f"/api/v1/jobs/{by_api}/cancel").status_code == 200
    page.wait_for(f"({row_text(by_api)}).includes('cancelled')", timeout=15)

    page.click(f"#job-list button[aria-label='Cancel job {by_list[:8]}']")
    page.wait_for(f"({row_text(by_list)}).includes('cancelled')", timeout=15)

    page.goto(f"{served.url}/dashboard/#/jobs/{long_job}")
    page.wait_for("!!document.querySelector('#job-cancel')")
    page.screenshot(SCREENSHOT_DIR / "egosim-dashboard-running.png")
    page.click("#job-cancel")
    page.wait_for("document.querySelector('#job-status')?.dataset.status === 'cancelled'", timeout=30)
    assert not page.eval("document.querySelector('#job-cancel')")
    assert page.problems() == []
    with served.client() as api:
        assert [api.get(f"/api/v1/jobs/{j}").json()["status"] for j in ids] == ["cancelled"] * 3
        api.delete(f"/api/v1/sessions/{session['id']}")


def test_a_refused_job_shows_the_api_detail(served, page, session_file, stick_plugin):
    with served.client() as api, open(session_file, "rb") as fh:
        session = api.post("/api/v1/sessions", files={"file": (session_file.name, fh)}).json()
    page.goto(f"{served.url}/dashboard/#/jobs?session={session['id']}")
    enter_key(page, served.key)
    page.wait_for("!!document.querySelector('#job-form')")
    page.eval("(s => { s.value = 'stick'; s.dispatchEvent(new Event('change')); })(document.querySelector('#job-embodiment'))")
    page.type_into("#job-frame-start", "999")
    page.click("#job-submit")
    text = page.wait_for("(e => e.hidden ? '' : e.innerText)(document.querySelector('#error'))")
    assert f"frames.start 999 is past the session's {session['frames']} frames" in text and "422" in text
    assert page.eval("location.hash").startswith("#/jobs?")  # stayed on the form


def test_a_jobs_warnings_are_shown_first(served, page, tmp_path, stick_plugin):
    """A job on an input the metrics cannot cover (hips only): the page shows the report's warnings (#15)."""
    from egosim.calibration import BodyCalibration
    from egosim.session import save_session
    from egosim.testing.motions import keeping_only, supine_motion

    path = tmp_path / "hips.npz"
    save_session(keeping_only(supine_motion(BodyCalibration.for_age(6.0), n_frames=20, fps=30.0, seed=11),
                              ("RHip", "LHip", "MidHip")), path)
    with served.client() as api, open(path, "rb") as fh:
        sid = api.post("/api/v1/sessions", files={"file": (path.name, fh)}).json()["id"]
        job_id = api.post("/api/v1/jobs", json={"session_id": sid, "embodiment": stick_plugin}).json()["id"]
        deadline = time.monotonic() + 60
        while (job := api.get(f"/api/v1/jobs/{job_id}").json())["status"] not in ("succeeded", "failed"):
            assert time.monotonic() < deadline, job
            time.sleep(0.1)
    assert job["status"] == "succeeded" and len(job["report"]["warnings"]) == 2, job
    page.goto(f"{served.url}/dashboard/#/jobs/{job_id}")
    enter_key(page, served.key)
    shown = page.wait_for("(l => l.length ? l : null)([...document.querySelectorAll('#warnings [data-warning]')]"
                          ".map(w => w.innerText))")
    assert shown == job["report"]["warnings"]
    # before the numbers they qualify
    assert page.eval("!!(document.querySelector('#warnings').compareDocumentPosition(document.querySelector('#report'))"
                     " & Node.DOCUMENT_POSITION_FOLLOWING)")
