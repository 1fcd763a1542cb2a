// Job detail: status and progress (refreshing while it runs), cancel, the report's numbers, and the artifacts.

import { API_PREFIX, api, download } from "./api.js";
import { bytes, h, num, progressBar, shortId, statusBadge, table, when } from "./dom.js";
import { renderJobView } from "./jobview.js";

const ACTIVE = new Set(["queued", "running"]);
const REFRESH_MS = 1000;

// The report's top-level numbers (CONTRACT §3), in reading order.
const METRICS = [
  ["mae_position_mm", "Position MAE", "mm", 3],
  ["mae_orientation_deg", "Orientation MAE", "°", 3],
  ["mae_velocity_deg_per_step", "Velocity MAE", "°/step", 3],
  ["frames", "Frames", "", 0],
  ["fps", "Session rate", "fps", 2],
  ["frames_per_second", "Retarget speed", "frames/s", 0],
  ["position_scale", "Position scale", "×", 3],
  ["retarget_seconds", "Retarget time", "s", 3],
];

export async function renderJob(ctx, jobId) {
  const started = performance.now();
  const { main } = ctx;
  const body = h("div", { id: "job-detail" });
  main.append(h("p", { class: "crumbs" }, h("a", { href: "#/jobs" }, "← All jobs")),
    h("h1", { tabindex: "-1" }, "Job ", h("code", { title: jobId }, shortId(jobId))), body);

  let lastStatus = null;
  async function refresh() {
    const job = await api(`/jobs/${encodeURIComponent(jobId)}`);
    if (!ctx.isCurrent()) return;
    // Artifacts appear all at once when the job succeeds; fetch them only then, and once.
    if (job.status !== lastStatus) {
      const artifacts = job.status === "succeeded" ? await api(`/jobs/${encodeURIComponent(jobId)}/artifacts`) : [];
      if (!ctx.isCurrent()) return;
      const [warnings, ...sections] = reportSections(job.report);
      const viewBox = h("div", { id: "job-view-box" });
      body.replaceChildren(summary(ctx, job, refresh), ...(warnings ? [warnings] : []),
        ...(job.status === "succeeded" ? [viewBox] : []), ...sections, artifactSection(ctx, job, artifacts));
      lastStatus = job.status;
      if (job.status === "succeeded" && artifacts.some((a) => a.name === "streams.mcap")) {
        // the plots and playback; the rest of the page is already there
        await renderJobView(ctx, job, viewBox, started).catch((err) => {
          viewBox.replaceChildren(h("p", { class: "empty", id: "job-view-error" }, `The streams view is not available: ${err.message}`));
          if (err.status !== 409 && err.status !== 422) ctx.showError(err);
        });
      }
    } else {
      updateProgress(job);
    }
    if (ACTIVE.has(job.status)) ctx.refreshLater(() => refresh().catch(ctx.showError), REFRESH_MS);
  }
  await refresh();
}

function summary(ctx, job, refresh) {
  const active = ACTIVE.has(job.status);
  const rows = [
    ["Status", h("span", { id: "job-status", "data-status": job.status }, statusBadge(job.status))],
    ["Progress", h("span", { id: "job-progress" }, progressBar(job.progress, "job progress"),
      h("span", { class: "hint", id: "job-message" }, job.message ? ` ${job.message}` : ""))],
    ["Embodiment", h("code", {}, job.embodiment)],
    ["Session", h("code", { title: job.session_id }, shortId(job.session_id))],
    ["Modalities", (job.modalities || []).join(", ") || "default"],
    ["Options", Object.keys(job.options || {}).length ? JSON.stringify(job.options) : "defaults"],
    ["Attempts", String(job.attempts)],
    ["Created", when(job.created_at)],
    ["Started", when(job.started_at)],
    ["Finished", when(job.finished_at)],
    ["Duration", job.duration_s == null ? "–" : `${num(job.duration_s, 2)} s`],
  ];
  const cancel = h("button", { type: "button", class: "danger", id: "job-cancel", onclick: async (e) => {
    e.currentTarget.disabled = true;
    try {
      await api(`/jobs/${encodeURIComponent(job.id)}/cancel`, { method: "POST" });
      await refresh();
    } catch (err) {
      ctx.showError(err);
    }
  } }, "Cancel job");
  return h("section", { class: "card", "aria-labelledby": "summary-heading" },
    h("h2", { id: "summary-heading" }, "Summary"),
    job.error ? h("p", { class: "job-error", id: "job-error" }, h("strong", {}, "Error: "), job.error) : "",
    h("dl", { class: "facts" }, rows.map(([k, v]) => [h("dt", {}, k), h("dd", {}, v)])),
    active ? h("div", { class: "actions" }, cancel) : "");
}

function updateProgress(job) {
  const box = document.getElementById("job-progress");
  if (!box) return;
  box.replaceChildren(progressBar(job.progress, "job progress"),
    h("span", { class: "hint", id: "job-message" }, job.message ? ` ${job.message}` : ""));
}

// [the warnings section or null, then the rest]
function reportSections(report) {
  if (!report) return [null];
  const metricCards = h("section", { class: "card", "aria-labelledby": "report-heading", id: "report" },
    h("h2", { id: "report-heading" }, "Report"),
    h("dl", { class: "metrics" }, METRICS.filter(([key]) => key in report).map(([key, label, unit, digits]) =>
      h("div", { class: "metric", "data-metric": key },
        h("dt", {}, label),
        h("dd", {}, h("span", { class: "metric-value" }, num(report[key], digits)),
          unit ? h("span", { class: "unit" }, ` ${unit}`) : "")))));

  const quality = Object.entries(report.quality || {});
  const qualitySection = h("section", { class: "card", "aria-labelledby": "quality-heading", id: "quality" },
    h("h2", { id: "quality-heading" }, "Quality flags"),
    table("Frames flagged as suspicious", [
      { label: "Flag", header: true, value: ([k]) => k.replaceAll("_", " ") },
      { label: "Value", numeric: true, value: ([k, v]) => h("span", {
        class: k.endsWith("_frames") && v > 0 ? "flagged" : "", "data-flag": k }, num(v, 3)) },
    ], quality, { empty: "The report has no quality flags." }));

  const streams = Object.entries(report.streams || {});
  const streamSection = h("section", { class: "card", "aria-labelledby": "streams-heading", id: "streams" },
    h("h2", { id: "streams-heading" }, "Streams"),
    table("Messages per MCAP topic", [
      { label: "Topic", header: true, value: ([topic]) => h("code", {}, topic) },
      { label: "Messages", numeric: true, value: ([topic, n]) => h("span", { "data-topic": topic }, num(n, 0)) },
    ], streams, { empty: "No streams were written." }));

  const perKeypoint = Object.entries(report.per_keypoint_mae_mm || {}).sort((a, b) => (b[1] ?? -1) - (a[1] ?? -1));
  const worst = Math.max(1e-9, ...perKeypoint.map(([, v]) => v || 0));
  const floors = (report.fit_floor || {}).per_keypoint || {};
  const keypointSection = h("section", { class: "card", "aria-labelledby": "keypoints-heading", id: "per-keypoint" },
    h("h2", { id: "keypoints-heading" }, "Per-keypoint position error"),
    h("p", { class: "hint" }, "Noise floor: what the data's own noise explains (jitter, body parts changing " +
      "length); limited by \u201cmodel\u201d where the error exceeds it by more than " +
      `${num((report.fit_floor || {}).margin_mm ?? 2, 1)} mm.`),
    table("Mean absolute position error per keypoint, largest first", [
      { label: "Keypoint", header: true, value: ([name]) => name },
      { label: "MAE (mm)", numeric: true, value: ([name, v]) => h("span", { "data-keypoint": name }, num(v, 2)) },
      { label: "Noise floor (mm)", numeric: true, value: ([name]) =>
          h("span", { "data-floor": name }, floors[name] ? num(floors[name].floor_mm, 2) : "–") },
      { label: "Limited by", value: ([name]) => h("span", { "data-limited": name,
          class: floors[name]?.limited_by === "model" ? "flagged" : "" }, floors[name]?.limited_by || "–") },
      { label: "", value: ([, v]) => h("span", { class: "bar", "aria-hidden": "true" },
          h("span", { class: "bar-fill", style: { width: `${Math.round(100 * (v || 0) / worst)}%` } })) },
    ], perKeypoint, { empty: "The report has no per-keypoint errors." }));

  const timings = Object.entries(report.timings || {});
  const timingSection = h("section", { class: "card", "aria-labelledby": "timings-heading", id: "timings" },
    h("h2", { id: "timings-heading" }, "Time per step"),
    table("Seconds per step of the job; the steps add up to the total", [
      { label: "Step", header: true, value: ([step]) => h("code", {}, step) },
      { label: "Seconds", numeric: true, value: ([step, v]) => h("span", { "data-timing": step }, num(v, 3)) },
    ], timings, { empty: "The report has no timings." }));

  // What the metrics cannot cover on this input (egosim.metrics.coverage): shown first, never hidden.
  const warnings = report.warnings || [];
  const warningSection = warnings.length
    ? h("section", { class: "card warning", role: "alert", "aria-labelledby": "warnings-heading", id: "warnings" },
      h("h2", { id: "warnings-heading" }, "Warnings"),
      h("ul", {}, warnings.map((w) => h("li", { "data-warning": "" }, w))))
    : null;
  return [warningSection, metricCards, h("div", { class: "two-col" }, qualitySection, streamSection), keypointSection,
    timingSection];
}

function artifactSection(ctx, job, artifacts) {
  const section = h("section", { class: "card", "aria-labelledby": "artifacts-heading", id: "artifacts" },
    h("h2", { id: "artifacts-heading" }, "Artifacts"));
  if (job.status !== "succeeded") {
    section.append(h("p", { class: "empty" }, "Artifacts appear when the job has succeeded."));
    return section;
  }
  section.append(h("ul", { class: "artifacts" }, artifacts.map((a) => {
    const path = `/jobs/${encodeURIComponent(job.id)}/artifacts/${encodeURIComponent(a.name)}`;
    return h("li", {},
      h("a", { href: API_PREFIX + path, download: a.name, "data-artifact": a.name, onclick: async (e) => {
        e.preventDefault(); // the link needs the key header: fetch it, then save the blob
        try {
          await download(path, a.name);
        } catch (err) {
          ctx.showError(err);
        }
      } }, a.name),
      h("span", { class: "hint" }, ` ${bytes(a.size)} · ${a.media_type}`));
  })));
  if (!artifacts.length) section.append(h("p", { class: "empty" }, "This job recorded no artifacts."));
  return section;
}
