"""The studies view in a real Chromium: a real batch (two sessions × stick and MIMo) as a sessions × embodiments
table whose cells are the summary's statuses and position errors with links to the jobs, and the batch's
invariance analysis with its status (and figures once it succeeded)."""

from __future__ import annotations

import time

import pytest
from egosim.testing.browser import enter_key


@pytest.fixture(scope="module")
def batch(served, stick_plugin, tmp_path_factory):
    from egosim import registry
    from egosim.calibration import BodyCalibration
    from egosim.session import save_session
    from egosim.testing.motions import supine_motion
    from egosim.testing.services import unavailable

    if "mimo" not in registry.available():
        unavailable("the mimo embodiment is not installed (scripts/dev setup installs it)")
    folder = tmp_path_factory.mktemp("study")
    ids = []
    with served.client() as api:
        for k, seed in enumerate((21, 22)):
            path = folder / f"infant-{k}.npz"
            save_session(supine_motion(BodyCalibration.for_age(6.0), n_frames=90, fps=30.0, seed=seed), path)
            with open(path, "rb") as fh:
                ids.append(api.post("/api/v1/sessions", files={"file": (path.name, fh)},
                                    data={"name": f"study infant {k}"}).json()["id"])
        created = api.post("/api/v1/batches", json={"session_ids": ids, "embodiments": ["stick", "mimo"]})
        assert created.status_code == 202, created.text
        batch_id = created.json()["id"]
        deadline = time.monotonic() + 300
        while (b := api.get(f"/api/v1/batches/{batch_id}").json())["status"] in ("queued", "running"):
            assert time.monotonic() < deadline, b
            time.sleep(0.3)
        analysis = api.post("/api/v1/analyses", json={"kind": "invariance", "batch_id": batch_id, "session_id": ids[0],
                                                     "options": {"k_max": 4, "permutations": 50}})
        assert analysis.status_code == 202, analysis.text
        analysis_id = analysis.json()["id"]
        if analysis_id:
            deadline = time.monotonic() + 300
            while api.get(f"/api/v1/analyses/{analysis_id}").json()["status"] in ("queued", "running"):
                assert time.monotonic() < deadline
                time.sleep(0.3)
    return batch_id, ids, analysis_id


def test_a_study_is_a_sessions_by_embodiments_table_with_links(served, page, batch):
    batch_id, session_ids, analysis_id = batch
    with served.client() as api:
        summary = api.get(f"/api/v1/batches/{batch_id}/summary").json()
        analysis = api.get(f"/api/v1/analyses/{analysis_id}").json() if analysis_id else None
        figures = [a["name"] for a in api.get(f"/api/v1/analyses/{analysis_id}/artifacts").json()
                   if a["name"].endswith(".png")] if analysis_id else []
    page.goto(f"{served.url}/dashboard/#/studies")
    enter_key(page, served.key)
    page.click(f"#study-list a[href='#/studies/{batch_id}']")
    page.wait_for("!!document.querySelector('#study-matrix')")
    assert page.eval("[...document.querySelectorAll('#study-matrix thead th')].map(t => t.innerText)") == \
        ["Session", "stick", "mimo"]
    assert page.eval("[...document.querySelectorAll('#study-matrix tbody th')].map(t => t.innerText)") == \
        ["study infant 0", "study infant 1"]
    cells = page.eval("Object.fromEntries([...document.querySelectorAll('#study-matrix [data-cell]')].map(c => [c.dataset.cell,"
                      " [c.querySelector('a').getAttribute('href'), c.querySelector('.badge').innerText, c.dataset.mae]]))")
    assert len(cells) == 4 == len(summary["rows"])
    for row in summary["rows"]:
        href, status, mae = cells[f"{row['session_id']}|{row['embodiment']}"]
        assert href == f"#/jobs/{row['job_id']}" and status == row["status"] == "succeeded"
        assert float(mae) == pytest.approx(row["mae_position_mm"])
    # the numbers per job: the report's position error among them, as the summary has it
    shown = page.eval("[...document.querySelectorAll('[data-number=mae_position_mm]')].map(e => +e.innerText)")
    assert sorted(shown) == pytest.approx(sorted(round(r["mae_position_mm"], 2) for r in summary["rows"]), abs=0.006)
    if analysis:
        page.wait_for(f"!!document.querySelector('[data-analysis=\"{analysis_id}\"]')")
        assert analysis["status"] in page.text(f"[data-analysis='{analysis_id}']")
        if figures:
            page.wait_for(f"document.querySelectorAll('[data-analysis=\"{analysis_id}\"] img').length === {len(figures)}",
                          timeout=30)
            assert page.eval(f"[...document.querySelectorAll('[data-analysis=\"{analysis_id}\"] img')].every(i => i.naturalWidth > 0)")
    # a link opens the job
    first = summary["rows"][0]
    page.click(f"#study-matrix [data-cell='{first['session_id']}|{first['embodiment']}'] a")
    page.wait_for(f"location.hash === '#/jobs/{first['job_id']}' && !!document.querySelector('#job-status')")
    assert page.problems() == []
