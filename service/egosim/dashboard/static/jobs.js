// Jobs view: start a job (session + embodiment + modalities), list jobs with filters, cancel; the list refreshes
// itself while any shown job is queued or running.

import { api } from "./api.js";
import { h, num, progressBar, shortId, statusBadge, table, when } from "./dom.js";
import { field } from "./sessions.js";

const STATUSES = ["queued", "running", "succeeded", "failed", "cancelled"];
const ACTIVE = new Set(["queued", "running"]);
const REFRESH_MS = 1500;
const PAGE = 100;

export async function renderJobs(ctx) {
  const { main, params } = ctx;
  const [sessions, plugins] = await Promise.all([api("/sessions?limit=500"), api("/plugins")]);
  const usable = plugins.filter((p) => p.status === "ok");
  main.append(h("h1", { tabindex: "-1" }, "Jobs"), createForm(ctx, sessions.data, usable, params.get("session")));

  const filters = h("form", { class: "filters", id: "job-filters", "aria-label": "Filter jobs" },
    field("Status", h("select", { id: "filter-status" },
      h("option", { value: "" }, "any"), STATUSES.map((s) => h("option", { value: s }, s)))),
    field("Embodiment", h("select", { id: "filter-embodiment" },
      h("option", { value: "" }, "any"), plugins.map((p) => h("option", { value: p.name }, p.name)))),
    field("Progress at least (%)", h("input", { id: "filter-progress", type: "number", min: "0", max: "100", step: "1", value: "0" })),
    h("div", { class: "actions" }, h("button", { type: "submit", class: "secondary" }, "Refresh")));
  const listBox = h("div", { id: "job-list", "aria-live": "off" });
  main.append(h("section", { class: "card", "aria-labelledby": "jobs-heading" },
    h("h2", { id: "jobs-heading" }, "All jobs"), filters, listBox));

  const session = Object.fromEntries(sessions.data.map((s) => [s.id, s]));

  async function cancel(job, button) {
    button.disabled = true;
    try {
      await api(`/jobs/${encodeURIComponent(job.id)}/cancel`, { method: "POST" });
    } catch (err) {
      ctx.showError(err);
    }
    await refresh();
  }

  async function refresh() {
    const query = new URLSearchParams({ limit: String(PAGE) });
    const status = filters.querySelector("#filter-status").value;
    const embodiment = filters.querySelector("#filter-embodiment").value;
    if (status) query.set("status", status);
    if (embodiment) query.set("embodiment", embodiment);
    let page;
    try {
      page = await api(`/jobs?${query}`);
    } catch (err) {
      ctx.showError(err);
      return;
    }
    if (!ctx.isCurrent()) return;
    const minProgress = Number(filters.querySelector("#filter-progress").value || 0) / 100;
    const shown = page.data.filter((j) => j.progress >= minProgress - 1e-9);
    listBox.replaceChildren(
      h("p", { class: "hint" }, `${shown.length} shown of ${page.count} matching`,
        page.data.some((j) => ACTIVE.has(j.status)) ? " · refreshing while jobs run" : ""),
      table("Jobs, newest first", [
        { label: "Job", header: true, value: (j) => h("a", { href: `#/jobs/${j.id}`, title: j.id }, shortId(j.id)) },
        { label: "Session", value: (j) => session[j.session_id]?.name || shortId(j.session_id) },
        { label: "Embodiment", value: (j) => h("code", {}, j.embodiment) },
        { label: "Status", value: (j) => statusBadge(j.status) },
        { label: "Progress", value: (j) => h("span", {}, progressBar(j.progress, `progress of job ${shortId(j.id)}`),
            j.message && ACTIVE.has(j.status) ? h("span", { class: "hint" }, ` ${j.message}`) : "") },
        { label: "Created", value: (j) => when(j.created_at) },
        { label: "Duration", numeric: true, value: (j) => j.duration_s == null ? "–" : `${num(j.duration_s, 1)} s` },
        { label: "Actions", value: (j) => ACTIVE.has(j.status)
            ? h("button", { type: "button", class: "danger", "aria-label": `Cancel job ${shortId(j.id)}`,
                onclick: (e) => cancel(j, e.currentTarget) }, "Cancel")
            : "" },
      ], shown, { empty: "No jobs match." }));
    if (page.data.some((j) => ACTIVE.has(j.status))) ctx.refreshLater(refresh, REFRESH_MS);
  }

  filters.addEventListener("submit", (e) => { e.preventDefault(); refresh(); });
  filters.addEventListener("change", () => refresh());
  await refresh();
}

function createForm(ctx, sessions, plugins, preselected) {
  const sessionSelect = h("select", { id: "job-session", required: true },
    sessions.map((s) => h("option", { value: s.id, selected: s.id === preselected },
      `${s.name} · ${s.frames} frames · ${shortId(s.id)}`)));
  const embodimentSelect = h("select", { id: "job-embodiment", required: true },
    plugins.map((p) => h("option", { value: p.name }, `${p.name} ${p.version}`)));
  const modalityBox = h("fieldset", { class: "modalities", id: "job-modalities" });
  const start = h("input", { id: "job-frame-start", type: "number", min: "0", step: "1" });
  const stop = h("input", { id: "job-frame-stop", type: "number", min: "1", step: "1" });
  const submit = h("button", { type: "submit", id: "job-submit" }, "Start job");

  function showModalities() {
    const plugin = plugins.find((p) => p.name === embodimentSelect.value);
    modalityBox.replaceChildren(h("legend", {}, "Modalities"),
      ...(plugin?.modalities || []).map((m) => h("label", { class: "check" },
        h("input", { type: "checkbox", name: "modality", value: m, checked: true }), ` ${m}`)),
      plugin && !plugin.modalities.length ? h("span", { class: "hint" }, "this embodiment offers no streams") : "");
  }
  embodimentSelect.addEventListener("change", showModalities);
  showModalities();

  const form = h("form", { class: "card form-grid", id: "job-form" },
    h("h2", {}, "Start a job"),
    field("Session", sessionSelect, undefined, { wide: true }),
    field("Embodiment", embodimentSelect),
    modalityBox,
    field("First frame", start, "optional"),
    field("Stop before frame", stop, "optional"),
    h("div", { class: "actions" }, submit));
  if (!sessions.length || !plugins.length) {
    submit.disabled = true;
    form.append(h("p", { class: "hint" }, !sessions.length
      ? h("span", {}, "Upload a session first (", h("a", { href: "#/sessions" }, "Sessions"), ").")
      : "No embodiment plugin loads: see Plugins."));
  }

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    ctx.clearError();
    const body = {
      session_id: sessionSelect.value,
      embodiment: embodimentSelect.value,
      modalities: [...modalityBox.querySelectorAll("input:checked")].map((i) => i.value),
    };
    if (start.value !== "" || stop.value !== "") {
      body.frames = {};
      if (start.value !== "") body.frames.start = Number(start.value);
      if (stop.value !== "") body.frames.stop = Number(stop.value);
    }
    submit.disabled = true;
    try {
      const job = await api("/jobs", { method: "POST", body });
      location.hash = `#/jobs/${job.id}`;
    } catch (err) {
      ctx.showError(err);
    } finally {
      submit.disabled = false;
    }
  });
  return form;
}
