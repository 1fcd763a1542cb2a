// The job view: what the embodiment felt and did, frame by frame, from the job's own streams
// (GET /api/v1/jobs/{id}/view…). A frame scrubber drives the eye images, the 3D playback and a marker on every
// plot; clicking a plot seeks there. Keys (when focus is in the view, not in a text field): ←/→ one frame,
// Shift+←/→ ten, Home/End, Space play/pause, N/P next/previous episode, F next flagged frame.

import { api, apiBlob } from "./api.js";
import { h, num } from "./dom.js";
import { colourBar, EMBODIMENT_COLOR, INPUT_COLOR, linePlot, OKABE_ITO, rasterPlot } from "./plots.js";
import { createPlayback, webglAvailable } from "./playback3d.js";
import { renderReview } from "./review.js";

const MAX_POINTS = 1200;
const DEFAULT_JOINTS = 6;

export async function renderJobView(ctx, job, box, started = performance.now()) {
  const base = `/jobs/${encodeURIComponent(job.id)}/view`;
  const view = await api(base);
  if (!ctx.isCurrent()) return;
  const times = { overview_ms: performance.now() - started };
  const dt = view.frames > 1 ? view.duration_s / (view.frames - 1) : 1 / (view.fps || 30);
  const timeOf = (frame) => view.t0_s + frame * dt;
  const frameOf = (t) => Math.min(view.frames - 1, Math.max(0, Math.round((t - view.t0_s) / dt)));
  const has = Object.fromEntries(view.series.map((s) => [s.name, s]));
  const plots = {};
  const state = { frame: 0, playing: false };
  const exposed = { view, plots, timings: times, state, playback: null, eyes: {} };
  window.egosimView = exposed; // read by the browser tests and the bench (drawn data, timings)

  // -- layout ---------------------------------------------------------------------------------------------
  const slider = h("input", { id: "frame-slider", type: "range", min: "0", max: String(view.frames - 1), step: "1",
    value: "0", "aria-label": "Frame", "aria-describedby": "frame-keys" });
  const frameNumber = h("input", { id: "frame-number", type: "number", min: "0", max: String(view.frames - 1),
    step: "1", value: "0", "aria-label": "Frame number" });
  const play = h("button", { type: "button", id: "frame-play", "aria-pressed": "false" }, "Play");
  const clock = h("span", { id: "frame-clock", class: "frame-clock", "aria-live": "off" });
  const session = view.session;
  const header = h("section", { class: "card", id: "job-view", "aria-labelledby": "view-heading" },
    h("h2", { id: "view-heading" }, "What the embodiment did and sensed"),
    session ? h("p", { class: "session-line", id: "view-session" },
      h("strong", {}, session.name || "unnamed session"),
      ` · ${session.age_months == null ? "age not given" : `${num(session.age_months, 1)} months old`}`,
      ` · ${view.frames} frames at ${num(view.fps ?? session.fps, 2)} fps (${num(view.duration_s, 1)} s) · ${session.format}`)
      : "",
    session && session.notes.length ? h("details", { class: "notes", id: "view-notes" },
      h("summary", {}, `Import notes (${session.notes.length})`),
      h("ul", {}, session.notes.map((n) => h("li", {}, n)))) : "",
    h("div", { class: "scrubber" },
      h("button", { type: "button", class: "secondary", "aria-label": "Previous frame", onclick: () => seek(state.frame - 1) }, "◀"),
      slider,
      h("button", { type: "button", class: "secondary", "aria-label": "Next frame", onclick: () => seek(state.frame + 1) }, "▶"),
      play, frameNumber, clock),
    h("p", { class: "hint", id: "frame-keys" }, "Keys: ←/→ one frame, Shift+←/→ ten, Home/End, Space play/pause, " +
      "N/P next/previous episode, F next flagged frame; click a plot to go there."));

  const eyes = h("div", { class: "eyes", id: "eyes" });
  for (const side of view.eyes) {
    eyes.append(h("figure", { class: "eye" },
      h("img", { id: `eye-${side}`, alt: `${side} eye image at the current frame`, width: "192", height: "192" }),
      h("figcaption", {}, side === "anaglyph" ? "anaglyph (red left, cyan right)" : `${side} eye`)));
  }
  if (!view.eyes.length) eyes.append(h("p", { class: "empty" }, "This job has no eye images (run it with the vision modality)."));
  const canvas = h("canvas", { id: "playback", class: "playback", width: "560", height: "340",
    "aria-label": "3D playback: input keypoints and the embodiment's keypoints at the current frame", role: "img" });
  const stage = h("section", { class: "card stage", "aria-label": "Eye images and 3D playback" },
    h("div", {}, h("h3", {}, "Eyes"), eyes),
    h("div", { class: "stage-3d" }, h("h3", {}, "3D playback"), canvas,
      h("p", { class: "legend" },
        h("span", { class: "swatch", style: { background: INPUT_COLOR } }), " input keypoints ",
        h("span", { class: "swatch", style: { background: EMBODIMENT_COLOR } }), " embodiment ",
        h("span", { class: "swatch", style: { background: "#555555" } }), " body frames · grid 10 cm · drag to turn")));

  const plotBox = h("div", { id: "view-plots" });
  box.replaceChildren(header, stage, plotBox);
  const width = () => Math.max(480, plotBox.clientWidth - 4);

  function plotCard(id, title, hint, ...extra) {
    const target = h("div", { class: "plot", id: `plot-${id}` });
    const card = h("section", { class: "card plot-card", "aria-labelledby": `${id}-heading`, id: `card-${id}` },
      h("h3", { id: `${id}-heading` }, title), hint ? h("p", { class: "hint" }, hint) : "", ...extra, target);
    plotBox.append(card);
    return { card, target };
  }

  // -- frame -----------------------------------------------------------------------------------------------
  let eyeBusy = false, eyeWanted = null;
  async function showEyes(frame) {
    if (!view.eyes.length) return;
    if (eyeBusy) { eyeWanted = frame; return; }
    eyeBusy = true;
    try {
      const answers = await Promise.all(view.eyes.map((side) => apiBlob(`${base}/frames/${frame}/eyes/${side}`)));
      if (!ctx.isCurrent()) return;
      view.eyes.forEach((side, k) => {
        const img = document.getElementById(`eye-${side}`);
        if (!img) return;
        const old = img.src;
        img.src = URL.createObjectURL(answers[k].blob);
        img.dataset.frame = answers[k].headers.get("X-Egosim-Frame") || String(frame);
        exposed.eyes[side] = Number(img.dataset.frame);
        if (old.startsWith("blob:")) URL.revokeObjectURL(old);
      });
    } catch (err) {
      ctx.showError(err);
    } finally {
      eyeBusy = false;
      if (eyeWanted !== null) { const next = eyeWanted; eyeWanted = null; showEyes(next); }
    }
  }

  function seek(frame) {
    frame = Math.min(view.frames - 1, Math.max(0, Math.round(frame)));
    state.frame = frame;
    slider.value = String(frame);
    if (document.activeElement !== frameNumber) frameNumber.value = String(frame);
    const t = timeOf(frame);
    clock.textContent = `frame ${frame} / ${view.frames - 1} · t = ${t.toFixed(2)} s` +
      (inFlagged(frame) ? " · flagged" : "");
    for (const p of Object.values(plots)) p.mark(t);
    exposed.playback?.setFrame(frame);
    showEyes(frame);
  }
  const inFlagged = (f) => view.flagged.ranges.some(([a, b]) => f >= a && f < b);

  slider.addEventListener("input", () => seek(Number(slider.value)));
  frameNumber.addEventListener("change", () => seek(Number(frameNumber.value)));
  let raf = null;
  function toggle() {
    state.playing = !state.playing;
    play.textContent = state.playing ? "Pause" : "Play";
    play.setAttribute("aria-pressed", String(state.playing));
    if (!state.playing) { cancelAnimationFrame(raf); return; }
    const from = state.frame >= view.frames - 1 ? 0 : state.frame;
    const t0 = performance.now();
    const tick = (now) => {
      if (!state.playing || !ctx.isCurrent()) return;
      const f = from + Math.floor(((now - t0) / 1000) / dt);
      if (f >= view.frames - 1) { seek(view.frames - 1); toggle(); return; }
      if (f !== state.frame) seek(f);
      raf = requestAnimationFrame(tick);
    };
    raf = requestAnimationFrame(tick);
  }
  play.addEventListener("click", toggle);
  const episodeFrames = view.episodes.map((e) => frameOf(e.onset_s)).sort((a, b) => a - b);
  box.addEventListener("keydown", (e) => {
    const field = e.target.closest("input[type=number], input[type=text], select, textarea");
    if (field || e.altKey || e.ctrlKey || e.metaKey) return;
    const big = e.shiftKey ? 10 : 1;
    const keys = {
      ArrowLeft: () => seek(state.frame - big), ArrowRight: () => seek(state.frame + big),
      Home: () => seek(0), End: () => seek(view.frames - 1), " ": toggle,
      n: () => { const f = episodeFrames.find((x) => x > state.frame); if (f !== undefined) seek(f); },
      p: () => { const f = [...episodeFrames].reverse().find((x) => x < state.frame); if (f !== undefined) seek(f); },
      f: () => { const r = view.flagged.ranges.find(([a]) => a > state.frame); if (r) seek(r[0]); },
    };
    const act = keys[e.key.length === 1 ? e.key.toLowerCase() : e.key];
    if (!act || (e.target === slider && e.key.startsWith("Arrow") && !e.shiftKey)) return; // the slider steps itself
    if (e.target.tagName === "BUTTON" && e.key === " ") return; // a focused button's own Space
    e.preventDefault();
    act();
  });
  const onSeek = (t) => { seek(frameOf(t)); slider.focus({ preventScroll: true }); };

  // -- first paint: the position error ---------------------------------------------------------------------
  const flaggedBands = view.flagged.ranges.map(([a, b]) => [timeOf(a), timeOf(b - 1) + dt]);
  {
    const err = await api(`${base}/series/position_error?max_points=${MAX_POINTS}`);
    if (!ctx.isCurrent()) return;
    const thresholds = [view.flagged.error_threshold_mm].filter((v) => v != null);
    const { target } = plotCard("position_error", "Position error per frame",
      `Mean distance between the input keypoints and the embodiment's (mm). Shaded: ${view.flagged.frames} flagged ` +
      `frame${view.flagged.frames === 1 ? "" : "s"}${thresholds.length ? `; dashed: the flag threshold (${num(thresholds[0], 1)} mm)` : ""}.`);
    plots.position_error = linePlot(target, { ...err, axis: "error", width: width(), bands: flaggedBands, thresholds, onSeek,
      colors: [INPUT_COLOR] });
    target.dataset.flagged = String(view.flagged.frames);
    times.first_paint_ms = performance.now() - started;
  }
  seek(0);
  if (webglAvailable()) {
    try {
      exposed.playback = createPlayback(canvas, base, view, { onError: ctx.showError });
      exposed.playback.setFrame(0);
    } catch (err) {
      canvas.replaceWith(h("p", { class: "empty", id: "playback-off" }, `3D playback is off: ${err.message}`));
    }
  } else {
    canvas.replaceWith(h("p", { class: "empty", id: "playback-off" }, "3D playback needs WebGL, which this browser does not offer."));
  }

  // -- everything else, in parallel --------------------------------------------------------------------------
  const fetchSeries = (name, extra = "") => api(`${base}/series/${name}?max_points=${MAX_POINTS}${extra}`);
  const jobs = [];
  const touchEpisodes = view.episodes.filter((e) => e.kind === "self_touch");
  const regardEpisodes = view.episodes.filter((e) => e.kind === "hand_regard");

  if (has.keypoint_error) {
    const { target, card } = plotCard("keypoint_error", "Position error per keypoint", "Each keypoint's error over time (mm); brighter is larger.");
    jobs.push(fetchSeries("keypoint_error").then((s) => {
    plots.keypoint_error = rasterPlot(target, { t: s.t, rows: s.columns, values: s.values, unit: s.unit,
      label: "keypoint", width: width(), onSeek, rowHeight: 12 });
    card.querySelector("h3").append(" ", colourBar(plots.keypoint_error.scaleText));
  }));
  }

  if (has.joint_angles) {
    const jointCard = plotCard("joint_angles", "Joint angles against their limits",
      "Angles (deg) of the chosen joints, by default the ones that come closest to a limit; the raster below " +
      "is the limit sensor (0 free, 1 at the limit) of the same joints.");
    jobs.push((async () => {
    const limits = has.joint_limits ? await fetchSeries("joint_limits") : null;
    // the joints' names: from the overview once decoded, else the limit sensor's, else the angles' own
    const names = has.joint_angles.columns.length ? has.joint_angles.columns
      : limits?.columns.length ? limits.columns : (await api(`${base}/series/joint_angles?max_points=10`)).columns;
    const peak = (col) => Math.max(0, ...col.filter((v) => v != null));
    const order = limits
      ? limits.columns.map((n, k) => [n, peak(limits.values[k])]).sort((a, b) => b[1] - a[1]).map(([n]) => n)
      : names;
    let chosen = order.filter((n) => names.includes(n)).slice(0, DEFAULT_JOINTS);
    const picker = h("select", { id: "joint-pick", multiple: true, size: "5", "aria-label": "Joints to plot" },
      names.map((n) => h("option", { value: n, selected: chosen.includes(n) }, n.replace(/^robot:/, ""))));
    const { target } = jointCard;
    target.before(h("label", { for: "joint-pick", class: "inline-label" }, "Joints (Ctrl/Shift-click for several)"), picker);
    const rasterTarget = h("div", { class: "plot", id: "plot-joint_limits" });
    target.after(rasterTarget);
    async function draw() {
      const cols = encodeURIComponent(chosen.join(","));
      const s = await fetchSeries("joint_angles", `&columns=${cols}`);
      if (!ctx.isCurrent()) return;
      plots.joint_angles?.u.destroy();
      target.replaceChildren();
      plots.joint_angles = linePlot(target, { ...s, axis: "angle", columns: s.columns.map((c) => c.replace(/^robot:/, "")),
        width: width(), onSeek });
      if (limits) {
        const rows = chosen.filter((n) => limits.columns.includes(n));
        plots.joint_limits?.u.destroy();
        rasterTarget.replaceChildren();
        plots.joint_limits = rasterPlot(rasterTarget, { t: limits.t, rows: rows.map((n) => n.replace(/^robot:/, "")),
          values: rows.map((n) => limits.values[limits.columns.indexOf(n)]), unit: "", label: "limit sensor",
          width: width(), vmax: 1, onSeek });
      }
      seekMarks();
    }
    picker.addEventListener("change", () => {
      chosen = [...picker.selectedOptions].map((o) => o.value);
      if (chosen.length) draw().catch(ctx.showError);
    });
    await draw();
  })());
  }

  if (has.vestibular_acc) {
    const { target } = plotCard("vestibular", "Vestibular: head acceleration and angular velocity",
      "The head's accelerometer (m/s², gravity included) and gyroscope (rad/s), in the head's frame.");
    const second = h("div", { class: "plot", id: "plot-vestibular_gyro" });
    target.after(second);
    jobs.push(Promise.all([fetchSeries("vestibular_acc"), fetchSeries("vestibular_gyro")]).then(([acc, gyro]) => {
    plots.vestibular_acc = linePlot(target, { ...acc, axis: "acc.", width: width(), onSeek, height: 180 });
    plots.vestibular_gyro = linePlot(second, { ...gyro, axis: "gyro", width: width(), onSeek, height: 180 });
  }));
  }

  if (has.touch_locations) {
    const { target, card } = plotCard("touch", "Touch raster and self-touch episodes",
      `Largest contact force per touched location (TinyTouch codes, N); outlined: the ${touchEpisodes.length} detected ` +
      "self-touch episodes on their first location.");
    jobs.push(fetchSeries("touch_locations").then((s) => {
    const spans = touchEpisodes.map((e) => ({ row: s.columns.indexOf(e.location), from: e.onset_s, to: e.offset_s }));
    plots.touch_locations = rasterPlot(target, { t: s.t, rows: s.columns, values: s.values, unit: s.unit,
      label: "location", width: width(), spans, onSeek });
    card.querySelector("h3").append(" ", colourBar(plots.touch_locations.scaleText));
  }));
    if (has.touch_all_locations) {
      const all = h("div", { class: "plot", id: "plot-touch_all_locations" });
      card.append(h("p", { class: "hint" }, "Every contact on the skin per location (N), the mattress's support included:"), all);
      jobs.push(fetchSeries("touch_all_locations").then((s) => {
        plots.touch_all_locations = rasterPlot(all, { t: s.t, rows: s.columns, values: s.values, unit: s.unit,
          label: "location", width: width(), onSeek, rowHeight: 12 });
        all.previousSibling.append(" ", colourBar(plots.touch_all_locations.scaleText));
      }));
    }
  }

  if (has.hand_regard) {
    const { target } = plotCard("hand_regard", "Hand regard",
      `Frames where each hand is in view of the eyes (filled); outlined: the ${regardEpisodes.length} hand-regard episodes.`);
    jobs.push(fetchSeries("hand_regard").then((s) => {
    const spans = regardEpisodes.map((e) => ({ row: s.columns.indexOf(e.limb), from: e.onset_s, to: e.offset_s }));
    plots.hand_regard = rasterPlot(target, { t: s.t, rows: s.columns, values: s.values, unit: "", label: "hand",
      width: width(), state: true, spans, onSeek, rowHeight: 18 });
  }));
  }

  const reviewBox = h("div", { id: "review-box" });
  plotBox.append(reviewBox);
  jobs.push(renderReview(ctx, job, view, { seek, frameOf, currentTime: () => timeOf(state.frame) })
    .then((section) => reviewBox.replaceChildren(section)));

  function seekMarks() { for (const p of Object.values(plots)) p.mark(timeOf(state.frame)); }
  const results = await Promise.allSettled(jobs);
  if (!ctx.isCurrent()) return;
  for (const r of results) if (r.status === "rejected") ctx.showError(r.reason);
  seekMarks();
  times.all_ms = performance.now() - started;
  box.dataset.ready = "yes";
  let resizeTimer = null;
  window.addEventListener("resize", () => {
    clearTimeout(resizeTimer);
    resizeTimer = setTimeout(() => { if (ctx.isCurrent()) for (const p of Object.values(plots)) p.resize(width()); seekMarks(); }, 150);
  });
}

export { OKABE_ITO };
