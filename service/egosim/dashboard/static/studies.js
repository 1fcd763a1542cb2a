// Studies: the lab's batches (one job per session × embodiment), and for one batch a table of sessions ×
// embodiments with each job's status and position error (a link to the job), the summary numbers per job, and
// the batch's invariance analyses with their figures.

import { api, apiBlob } from "./api.js";
import { h, num, progressBar, shortId, statusBadge, table, when } from "./dom.js";

const ACTIVE = new Set(["queued", "running"]);

export async function renderStudies(ctx) {
  const page = await api("/batches?limit=100");
  if (!ctx.isCurrent()) return;
  ctx.main.append(h("h1", { tabindex: "-1" }, "Studies"),
    h("section", { class: "card", id: "study-list", "aria-labelledby": "studies-heading" },
      h("h2", { id: "studies-heading" }, "Batches ", h("span", { class: "count" }, `(${page.count})`)),
      h("p", { class: "hint" }, "A batch runs every session through every embodiment (POST /api/v1/batches, or " +
        "egosim batch). Open one for its sessions × embodiments table and its invariance analyses."),
      table("The lab's batches, newest first", [
        { label: "Batch", header: true, value: (b) => h("a", { href: `#/studies/${b.id}`, title: b.id }, shortId(b.id)) },
        { label: "Status", value: (b) => statusBadge(b.status) },
        { label: "Progress", value: (b) => progressBar(b.progress, `progress of batch ${shortId(b.id)}`) },
        { label: "Sessions", numeric: true, value: (b) => String(b.session_ids.length) },
        { label: "Embodiments", value: (b) => b.embodiments.join(", ") },
        { label: "Jobs", numeric: true, value: (b) => String(b.jobs_total) },
        { label: "Created", value: (b) => when(b.created_at) },
      ], page.data, { empty: "No batches yet." })));
  if (page.data.some((b) => ACTIVE.has(b.status))) ctx.refreshLater(() => window.dispatchEvent(new HashChangeEvent("hashchange")), 5000);
}

export async function renderStudy(ctx, batchId) {
  const id = encodeURIComponent(batchId);
  const [batch, summary, analyses] = await Promise.all([api(`/batches/${id}`), api(`/batches/${id}/summary`),
    api("/analyses?limit=200")]);
  if (!ctx.isCurrent()) return;
  const rows = summary.rows;
  const sessions = [...new Map(rows.map((r) => [r.session_id, r.session || shortId(r.session_id)])).entries()];
  const cell = Object.fromEntries(rows.map((r) => [`${r.session_id}|${r.embodiment}`, r]));
  const matrix = h("div", { class: "table-wrap" }, h("table", { id: "study-matrix" },
    h("caption", {}, "Each session through each embodiment: the job's status and its position MAE (mm); a link opens the job"),
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "Session"),
      batch.embodiments.map((e) => h("th", { scope: "col" }, h("code", {}, e))))),
    h("tbody", {}, sessions.map(([sid, name]) => h("tr", {},
      h("th", { scope: "row" }, name),
      batch.embodiments.map((e) => {
        const r = cell[`${sid}|${e}`];
        if (!r) return h("td", {}, "–");
        return h("td", { "data-cell": `${sid}|${e}`, "data-mae": r.mae_position_mm ?? "" },
          h("a", { href: `#/jobs/${r.job_id}`, "aria-label": `job of ${name} on ${e}` }, statusBadge(r.status)),
          r.mae_position_mm == null ? "" : h("span", { class: "cell-mae" }, ` ${num(r.mae_position_mm, 2)} mm`));
      }))))));
  const skip = new Set(["job_id", "session_id", "session", "embodiment", "status", "error", "attempts"]);
  const numbers = [...new Set(rows.flatMap((r) => Object.keys(r)))]
    .filter((c) => !skip.has(c) && rows.some((r) => typeof r[c] === "number"));
  const details = table("One row per job: the report's numbers (null until the job succeeded)", [
    { label: "Job", header: true, value: (r) => h("a", { href: `#/jobs/${r.job_id}` }, shortId(r.job_id)) },
    { label: "Session", value: (r) => r.session || shortId(r.session_id) },
    { label: "Embodiment", value: (r) => h("code", {}, r.embodiment) },
    { label: "Status", value: (r) => statusBadge(r.status) },
    ...numbers.map((c) => ({ label: c.replace(/_mm$/, " (mm)").replace(/_deg$/, " (°)").replace(/_deg_per_step$/, " (°/step)")
      .replace(/_s$/, " (s)").replaceAll("_", " "), numeric: true, value: (r) => h("span", { "data-number": c }, num(r[c], 2)) })),
  ], rows);
  const mine = analyses.data.filter((a) => a.batch_id === batch.id);
  const figures = h("div", { id: "study-analyses" });
  ctx.main.append(h("p", { class: "crumbs" }, h("a", { href: "#/studies" }, "← All studies")),
    h("h1", { tabindex: "-1" }, "Study ", h("code", { title: batch.id }, shortId(batch.id))),
    h("section", { class: "card" }, h("h2", {}, "Sessions × embodiments"),
      h("p", {}, statusBadge(batch.status), " ", progressBar(batch.progress, "batch progress"),
        ` ${batch.jobs_total} jobs · created ${when(batch.created_at)}`), matrix),
    h("section", { class: "card" }, h("h2", {}, "Numbers per job"), details),
    h("section", { class: "card" }, h("h2", {}, "Invariance analyses"), figures));
  if (!mine.length) {
    figures.append(h("p", { class: "empty" }, "No analysis of this batch yet (POST /api/v1/analyses with its batch_id)."));
  }
  for (const a of mine) {
    const box = h("div", { class: "analysis", "data-analysis": a.id },
      h("h3", {}, "Analysis ", h("code", {}, shortId(a.id)), " ", statusBadge(a.status)),
      a.result?.spearman ? h("p", { class: "hint" }, "Spearman ρ: " +
        Object.entries(a.result.spearman).map(([pair, rho]) => `${pair.replace("|", " vs ")} ${num(rho, 3)}`).join(" · ")) : "");
    figures.append(box);
    if (a.status !== "succeeded") continue;
    const files = await api(`/analyses/${encodeURIComponent(a.id)}/artifacts`);
    for (const f of files.filter((x) => x.media_type === "image/png" || x.name.endsWith(".png"))) {
      const { blob } = await apiBlob(`/analyses/${encodeURIComponent(a.id)}/artifacts/${encodeURIComponent(f.name)}`);
      if (!ctx.isCurrent()) return;
      box.append(h("figure", { class: "analysis-figure" },
        h("img", { src: URL.createObjectURL(blob), alt: `${f.name} of analysis ${shortId(a.id)}` }),
        h("figcaption", {}, f.name)));
    }
  }
  if (ACTIVE.has(batch.status)) ctx.refreshLater(() => window.dispatchEvent(new HashChangeEvent("hashchange")), 3000);
}
