"""Annotation review in the job view (real Chromium, real MIMo job): reject, edit and add episodes, save them as a
reviewed coding of the session; the API holds what was saved (who and when on every event) and the page loads
it back after a reload."""

from __future__ import annotations

import json

import pytest
from egosim.testing.browser import enter_key

READY = "document.querySelector('#job-view-box')?.dataset.ready === 'yes'"


def test_review_edits_are_saved_as_a_reviewed_coding_and_come_back(served, page, browser, mimo_job, tmp_path):
    from egosim.testing.browser import tab

    job_id, _ = mimo_job
    with served.client() as api:
        job = api.get(f"/api/v1/jobs/{job_id}").json()
        view = api.get(f"/api/v1/jobs/{job_id}/view").json()
    episodes = sorted(view["episodes"], key=lambda e: e["onset_s"])
    assert len(episodes) >= 2, episodes
    page.goto(f"{served.url}/dashboard/#/jobs/{job_id}")
    enter_key(page, served.key)
    page.wait_for(READY, timeout=60)
    page.wait_for("document.querySelectorAll('#episodes tbody tr').length > 0")
    assert page.eval("document.querySelectorAll('#episodes tbody tr').length") == len(episodes)

    def set_field(row: int, field: str, value: str) -> None:
        page.eval(f"(e => {{ e.value = {json.dumps(value)}; e.dispatchEvent(new Event('change')); }})"
                  f"(document.querySelectorAll('#episodes tbody tr')[{row}].querySelector('[data-field={field}]'))")

    set_field(0, "keep", "reject")  # the first detection was wrong
    new_offset = round(episodes[1]["onset_s"] + 0.2, 2)
    assert new_offset < episodes[1]["offset_s"]
    set_field(1, "offset_s", str(new_offset))  # the second ended earlier
    # a missed self-touch at frame 60 (2.0 s): add it there, right hand on the left belly
    page.eval("(s => { s.value = '60'; s.dispatchEvent(new Event('input')); })(document.querySelector('#frame-slider'))")
    page.click("#review-add-touch")
    added = page.eval("[...document.querySelectorAll('#episodes tbody tr')].findIndex(r => r.dataset.origin === 'added')")
    assert added >= 0
    set_field(added, "limb", "RH")
    set_field(added, "location", "5L")
    page.click("#review-save")  # no name yet: refused, with the reason
    assert "Type your name" in page.wait_for("document.querySelector('#review-status').innerText.includes('name') && "
                                             "document.querySelector('#review-status').innerText")
    page.type_into("#review-name", "Dr. Ada Review")
    page.click("#review-save")
    status = page.wait_for("(t => t.startsWith('Saved') || t.startsWith('Not') || t.startsWith('An') || t.startsWith('The') ? t : '')"
                           "(document.querySelector('#review-status').innerText)")
    assert status.startswith("Saved"), (status, page.text("#error"))
    assert f"{len(episodes)} episodes, 1 rejected" in status and "Dr. Ada Review" in status
    set_id = page.eval("document.querySelector('#episodes').dataset.saved")
    # the saved review downloads from the page as the coding tools' files
    page.send("Page.setDownloadBehavior", behavior="allow", downloadPath=str(tmp_path))
    page.click("#review-exports [data-export=plain]")
    target = tmp_path / f"review-{job_id[:8]}-plain.csv"
    import time

    deadline = time.monotonic() + 20
    while not (target.exists() and target.stat().st_size):
        assert time.monotonic() < deadline, list(tmp_path.iterdir())
        time.sleep(0.1)
    text = target.read_text()
    assert "5L" in text and "hand_regard" in text, text  # the added touch, the kept hand regard
    assert page.problems() == []

    # what the API holds
    with served.client() as api:
        sets = api.get(f"/api/v1/sessions/{job['session_id']}/codings", params={"source": "reviewed"}).json()["data"]
        assert set_id in [s["id"] for s in sets]
        coding = api.get(f"/api/v1/codings/{set_id}").json()
    assert coding["source"] == "reviewed" and coding["files"][0].startswith(f"review-{job_id[:12]}")
    events = sorted(coding["events"], key=lambda e: e["onset_s"])
    assert len(events) == len(episodes)  # one rejected, one added
    assert all(e["data"]["reviewer"] == "Dr. Ada Review" and e["data"]["reviewed_at"] for e in events)
    touch = next(e for e in events if e["data"]["origin"] == "added")
    assert (touch["kind"], touch["limb"], touch["location"]) == ("self_touch", "RH", "5L")
    assert touch["onset_s"] == pytest.approx(2.0, abs=0.01) and touch["offset_s"] == pytest.approx(2.3, abs=0.01)
    second = episodes[1]
    edited = next(e for e in events if e["onset_s"] == pytest.approx(second["onset_s"], abs=1e-3))
    assert edited["offset_s"] == pytest.approx(new_offset) and edited["limb"] == second["limb"]
    assert not [e for e in events if e["onset_s"] == pytest.approx(episodes[0]["onset_s"], abs=1e-3)
                and e["limb"] == episodes[0]["limb"] and e["data"]["origin"] == "detected"]

    # a new tab (a reload: the key has to be typed again) shows the saved review, not the detections
    with tab(browser) as again:
        again.goto(f"{served.url}/dashboard/#/jobs/{job_id}")
        enter_key(again, served.key)
        again.wait_for(READY, timeout=60)
        text = again.wait_for("(t => t.startsWith('Loaded') ? t : '')(document.querySelector('#review-status').innerText)")
        assert "Dr. Ada Review" in text and set_id[:8] in text
        shown = again.eval("[...document.querySelectorAll('#episodes tbody tr')].map(r => ["
                           "r.querySelector('[data-field=limb]').value, r.querySelector('[data-field=location]').value,"
                           " +r.querySelector('[data-field=onset_s]').value, +r.querySelector('[data-field=offset_s]').value])")
        assert shown == [[e["limb"], e["location"] or "", pytest.approx(e["onset_s"]), pytest.approx(e["offset_s"])]
                         for e in events]
        assert again.problems() == []


def _touches(events):
    return sorted((e["limb"], e["location"], round(e["onset_s"], 2), round(e["offset_s"], 2))
                  for e in events if e["kind"] == "self_touch")


@pytest.mark.parametrize("fmt", ["tinytouch", "datavyu", "plain"])
def test_a_review_exports_and_re_imports_to_the_same_episodes(served, mimo_job, fmt):
    import io
    import zipfile

    job_id, _ = mimo_job
    csv = ("limb,location,onset,offset,behaviour\nRH,5L,1.000,1.400,touch\nLH,3L,2.100,2.600,touch\n"
           "LF,2R,3.000,3.300,touch\nLH,,0.500,0.900,hand_regard\n")
    with served.client() as api:
        job = api.get(f"/api/v1/jobs/{job_id}").json()
        saved = api.post(f"/api/v1/sessions/{job['session_id']}/codings",
                         files={"files": (f"review-{fmt}.csv", csv.encode())},
                         data={"source": "reviewed", "fps": "30"}).json()
        original = api.get(f"/api/v1/codings/{saved['id']}").json()
        answer = api.get(f"/api/v1/codings/{saved['id']}/export", params={"format": fmt})
        assert answer.status_code == 200, answer.text
        if fmt == "plain":
            files = {"files": ("reimport.csv", answer.content)}
            assert answer.headers["content-type"].startswith("text/csv")
        else:
            assert answer.headers["content-type"] == "application/zip"
            archive = zipfile.ZipFile(io.BytesIO(answer.content))
            files = [("files", (name, archive.read(name))) for name in archive.namelist()]
        again = api.post(f"/api/v1/sessions/{job['session_id']}/codings", files=files,
                         data={"source": "manual", "fps": "30"})
        assert again.status_code == 201, again.text
        back = api.get(f"/api/v1/codings/{again.json()['id']}").json()
        other_lab = api.get(f"/api/v1/codings/{'0' * 32}/export").status_code
    assert _touches(back["events"]) == _touches(original["events"])
    assert len(_touches(original["events"])) == 3
    if fmt == "plain":  # the plain CSV keeps hand regard too
        assert sum(e["kind"] == "hand_regard" for e in back["events"]) == 1
    assert other_lab == 404


def test_agreement_bars_show_the_manual_and_detected_distributions(served, page, mimo_job):
    job_id, _ = mimo_job
    csv = b"limb,location,onset,offset,behaviour\nLH,5L,1.0,1.4,touch\nLH,3L,2.0,2.5,touch\nRH,3R,3.0,3.4,touch\n"
    with served.client() as api:
        job = api.get(f"/api/v1/jobs/{job_id}").json()
        manual = api.post(f"/api/v1/sessions/{job['session_id']}/codings", files={"files": ("manual-fig5.csv", csv)},
                          data={"source": "manual"}).json()
        newest = api.get(f"/api/v1/sessions/{job['session_id']}/codings", params={"source": "manual", "limit": 1}).json()
    assert newest["data"][0]["id"] == manual["id"]
    page.goto(f"{served.url}/dashboard/#/jobs/{job_id}")
    enter_key(page, served.key)
    page.wait_for(READY, timeout=60)
    page.wait_for("document.querySelectorAll('#agreement [data-group]').length > 0")
    bars = page.eval("[...document.querySelectorAll('#agreement .agreement-bar')].map(b => [b.closest('[data-hand]').dataset.hand,"
                     " b.dataset.group, b.dataset.region, +b.dataset.value, b.firstChild.getBoundingClientRect().width"
                     " / b.getBoundingClientRect().width])")
    detected = job["report"]["annotations"]["self_touch"]["distribution"]
    seen = {(hand, group, region): (value, width) for hand, group, region, value, width in bars}
    for hand in ("LH", "RH"):
        for region, value in manual["distribution"][hand].items():
            shown, width = seen[(hand, "manual", region)]
            assert shown == pytest.approx(value) and width == pytest.approx(value, abs=0.02)  # drawn to scale
        for region, value in detected[hand].items():
            assert seen[(hand, "detected", region)][0] == pytest.approx(value)
        tv = 0.5 * sum(abs(detected[hand][r] - manual["distribution"][hand][r]) for r in detected[hand])
        shown_tv = float(page.eval(f"document.querySelector('#agreement [data-tv={hand}]').innerText"))
        assert shown_tv == pytest.approx(tv, abs=0.006)
    assert manual["distribution"]["LH"]["torso"] == pytest.approx(0.5)
    assert page.problems() == []
