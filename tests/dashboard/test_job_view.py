"""The job view in a real headless Chromium on a real MIMo job: every plot draws the API's data (checked on the
uPlot data and on the canvas pixels), the scrubber, keys, plot clicks and episode buttons move the eye images,
the 3D playback and the frame markers together, at 1280×800, with no console errors."""

from __future__ import annotations

import json

import pytest
from egosim.testing.browser import enter_key

READY = "document.querySelector('#job-view-box')?.dataset.ready === 'yes'"


def open_view(page, served, job_id):
    page.goto(f"{served.url}/dashboard/#/jobs/{job_id}")
    enter_key(page, served.key)
    page.wait_for(READY, timeout=60)


def coloured_pixels(page, selector: str, rgb: tuple[int, int, int], tol: int = 40) -> int:
    """Pixels of a canvas (2D or WebGL with a preserved buffer) within `tol` of `rgb`."""
    return page.eval(f"""(() => {{
        const src = document.querySelector({json.dumps(selector)});
        const c = document.createElement('canvas'); c.width = src.width; c.height = src.height;
        const g = c.getContext('2d'); g.drawImage(src, 0, 0);
        const d = g.getImageData(0, 0, c.width, c.height).data; let n = 0;
        for (let i = 0; i < d.length; i += 4)
          if (Math.abs(d[i] - {rgb[0]}) < {tol} && Math.abs(d[i+1] - {rgb[1]}) < {tol} && Math.abs(d[i+2] - {rgb[2]}) < {tol}) n++;
        return n; }})()""")


def key(page, name: str, code: int, shift: bool = False) -> None:
    for kind in ("keyDown", "keyUp"):
        page.send("Input.dispatchKeyEvent", type=kind, key=name, code=name if len(name) > 1 else f"Key{name.upper()}",
                  windowsVirtualKeyCode=code, modifiers=8 if shift else 0)


def frame_state(page) -> dict:
    return page.eval("""(() => ({frame: window.egosimView.state.frame, slider: +document.querySelector('#frame-slider').value,
        clock: document.querySelector('#frame-clock').innerText, eyes: {...window.egosimView.eyes},
        playback: window.egosimView.playback && {...window.egosimView.playback.stats}}))()""")


def wait_frame(page, frame: int) -> dict:
    page.wait_for(f"window.egosimView.state.frame === {frame} && Object.values(window.egosimView.eyes).every(f => f === {frame})"
                  f" && (!window.egosimView.playback || window.egosimView.playback.stats.frame === {frame})")
    return frame_state(page)


def test_every_plot_draws_the_jobs_data(served, page, mimo_job):
    job_id, _ = mimo_job
    open_view(page, served, job_id)
    with served.client() as api:
        view = api.get(f"/api/v1/jobs/{job_id}/view").json()
        series = {s["name"]: api.get(f"/api/v1/jobs/{job_id}/view/series/{s['name']}", params={"max_points": 1200}).json()
                  for s in view["series"]}
    drawn = page.eval("Object.fromEntries(Object.entries(window.egosimView.plots).map(([k, p]) => [k, p.drawn]))")
    assert {"position_error", "keypoint_error", "joint_angles", "joint_limits", "vestibular_acc", "vestibular_gyro",
            "touch_locations", "hand_regard"} <= drawn.keys()

    # lines: uPlot holds exactly the API's points, and drew them (pixels in the series' colour on the canvas)
    for name in ("position_error", "vestibular_acc", "vestibular_gyro"):
        data = page.eval(f"window.egosimView.plots.{name}.u.data")
        assert data[0] == series[name]["t"] and data[1:] == series[name]["values"], name
        assert drawn[name]["points"] == sum(v is not None for col in series[name]["values"] for v in col) > 0
    assert coloured_pixels(page, "#plot-position_error canvas", (0, 114, 178)) > 200  # the error line, blue
    assert coloured_pixels(page, "#plot-vestibular canvas", (230, 159, 0)) > 100  # the y axis trace, orange
    # units on every axis (uPlot draws the labels on the canvas; these are the labels it drew)
    axis_labels = page.eval("Object.values(window.egosimView.plots).flatMap(p => p.u.axes.map(a => a.label))")
    assert all(label for label in axis_labels)
    assert {"session time (s)", "error (mm)", "acc. (m/s²)", "gyro (rad/s)", "angle (deg)",
            "location", "keypoint", "hand", "limit sensor"} <= set(axis_labels)

    # rasters: one cell per recorded value, the detected episodes outlined on their rows
    touch = series["touch_locations"]
    assert drawn["touch_locations"]["cells"] == sum(v is not None for col in touch["values"] for v in col) > 0
    located = [e for e in view["episodes"] if e["kind"] == "self_touch" and e["location"] in touch["columns"]]
    assert drawn["touch_locations"]["spans"] == len(located)
    regard = series["hand_regard"]
    assert drawn["hand_regard"]["cells"] == sum(bool(v) for col in regard["values"] for v in col)
    assert drawn["hand_regard"]["spans"] == sum(e["kind"] == "hand_regard" for e in view["episodes"])
    kp = series["keypoint_error"]
    assert drawn["keypoint_error"]["cells"] == sum(v is not None for col in kp["values"] for v in col)
    assert drawn["keypoint_error"]["vmax"] == pytest.approx(max(v for col in kp["values"] for v in col if v is not None))
    assert coloured_pixels(page, "#plot-touch canvas", (253, 231, 37), tol=60) + \
        coloured_pixels(page, "#plot-touch canvas", (68, 1, 84), tol=60) > 0  # viridis cells

    # joints: by default the ones closest to a limit; picking others redraws with those
    shown = page.eval("window.egosimView.plots.joint_angles.u.series.slice(1).map(s => s.label)")
    assert len(shown) == 6
    page.eval("(s => { for (const o of s.options) o.selected = o.value === s.options[0].value;"
              " s.dispatchEvent(new Event('change')); })(document.querySelector('#joint-pick'))")
    first = series["joint_angles"]["columns"][0]
    page.wait_for("window.egosimView.plots.joint_angles.u.series.length === 2")
    assert page.eval("window.egosimView.plots.joint_angles.u.data[1]") == series["joint_angles"]["values"][0]
    assert page.eval("window.egosimView.plots.joint_limits.u.axes[1].values") is not None
    assert first.replace("robot:", "") == page.eval("window.egosimView.plots.joint_angles.u.series[1].label")

    # the session's name and age, units in the header; fits 1280 px; every control labelled; no errors
    assert "sample 0:150" in page.text("#view-session") and "4 months old" in page.text("#view-session")
    assert page.eval("document.documentElement.scrollWidth") <= 1280
    assert page.eval("window.innerWidth") == 1280 and page.eval("window.innerHeight") == 800
    assert page.unlabelled_controls() == []
    assert page.eval("window.egosimView.timings.first_paint_ms") > 0
    assert page.problems() == []


def test_scrubber_keys_clicks_and_episodes_move_everything_together(served, page, mimo_job):
    job_id, _ = mimo_job
    open_view(page, served, job_id)
    with served.client() as api:
        view = api.get(f"/api/v1/jobs/{job_id}/view").json()
        skeleton = api.get(f"/api/v1/jobs/{job_id}/view/skeleton", params={"start": 11, "stop": 12}).json()
    state = wait_frame(page, 0)
    assert state["eyes"] == {"left": 0, "right": 0, "anaglyph": 0}
    assert page.eval("document.querySelector('#eye-left').naturalWidth") == 64

    # keys: → one frame, Shift+→ ten, ← back one
    page.eval("document.querySelector('#frame-play').focus()")
    key(page, "ArrowRight", 39)
    wait_frame(page, 1)
    key(page, "ArrowRight", 39, shift=True)
    wait_frame(page, 11)
    state = frame_state(page)
    assert state["slider"] == 11 and state["clock"].startswith("frame 11 / 149 · t = 0.37 s")
    # the 3D playback shows frame 11's keypoints, both skeletons drawn (blue input, vermillion embodiment)
    assert state["playback"]["inputPoints"] == sum(p is not None and p[0] is not None for p in skeleton["input"][0])
    assert state["playback"]["embodimentPoints"] > 0
    # (the harness's Chromium renders WebGL in software: --enable-unsafe-swiftshader)
    assert not page.eval("!!document.querySelector('#playback-off')"), page.text("#job-view")
    assert coloured_pixels(page, "#playback", (0, 114, 178), tol=30) > 20
    assert coloured_pixels(page, "#playback", (213, 94, 0), tol=30) > 20
    # every plot's frame marker sits at frame 11's time
    marks = page.eval("""Object.fromEntries(Object.entries(window.egosimView.plots).map(([k, p]) =>
        [k, [parseFloat(p.u.over.querySelector('.frame-marker').style.left), p.u.valToPos(window.egosimView.view.t0_s +
         11 * window.egosimView.view.duration_s / 149, 'x')]]))""")
    for name, (left, expected) in marks.items():
        assert left == pytest.approx(expected, abs=0.5), name
    key(page, "End", 35)
    wait_frame(page, 149)
    key(page, "Home", 36)
    wait_frame(page, 0)

    # a click on the position-error plot goes to the frame under the pointer
    box = page.eval("(r => [r.x, r.y, r.width, r.height])(window.egosimView.plots.position_error.u.over.getBoundingClientRect())")
    page.eval("window.egosimView.plots.position_error.u.over.scrollIntoView({block: 'center'})")
    box = page.eval("(r => [r.x, r.y, r.width, r.height])(window.egosimView.plots.position_error.u.over.getBoundingClientRect())")
    x, y = box[0] + box[2] * 0.5, box[1] + box[3] * 0.5
    for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
        page.send("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left" if kind != "mouseMoved" else "none", clickCount=1)
    page.wait_for("window.egosimView.state.frame > 60 && window.egosimView.state.frame < 90")

    # an episode's Go button shows its first frame; N goes to the next episode
    episodes = sorted(view["episodes"], key=lambda e: e["onset_s"])
    assert episodes, "the sample's first 150 frames have episodes"
    dt = view["duration_s"] / (view["frames"] - 1)
    # (the rows are the detections, or a review another test saved: take the row's own onset)
    first_onset = page.eval("+document.querySelector('#episodes tbody tr:first-child [data-field=onset_s]').value")
    page.click("#episodes tbody tr:first-child button")
    wait_frame(page, round((first_onset - view["t0_s"]) / dt))
    onset = round((episodes[0]["onset_s"] - view["t0_s"]) / dt)
    page.eval(f"(s => {{ s.value = '{onset}'; s.dispatchEvent(new Event('input')); }})(document.querySelector('#frame-slider'))")
    wait_frame(page, onset)
    if len(episodes) > 1:
        page.eval("document.querySelector('#frame-play').focus()")
        key(page, "n", 78)
        following = [round((e["onset_s"] - view["t0_s"]) / dt) for e in episodes]
        nxt = min(f for f in following if f > onset)
        wait_frame(page, nxt)

    # Space plays, and playing moves the frames on by themselves
    page.eval("document.querySelector('#frame-slider').focus()")
    key(page, "Home", 36)
    wait_frame(page, 0)
    key(page, " ", 32)
    page.wait_for("window.egosimView.state.playing && window.egosimView.state.frame >= 5", timeout=20)
    key(page, " ", 32)
    assert not page.eval("window.egosimView.state.playing")
    assert page.problems() == []
