"""Annotation review in the job view (real Chromium, real MIMo job): reject, edit and add episodes, save them as a
reviewed coding of the session; the API holds what was saved (who and when on every event) and the page loads
it back after a reload."""

from __future__ import annotations

import json

import pytest
from egosim.testing.browser import enter_key

READY = "document.querySelector('#job-view-box')?.dataset.ready === 'yes'"


def test_review_edits_are_saved_as_a_reviewed_coding_and_come_back(served, page, browser, mimo_job):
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
