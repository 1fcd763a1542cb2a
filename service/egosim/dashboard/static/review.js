// Annotation review, in the job view: the detected self-touch and hand-regard episodes as editable rows (keep or
// reject; limb, location, onset, offset), missed ones added at the current frame, and the result saved as a
// "reviewed" coding of the session (POST /sessions/{id}/codings, plain CSV, source=reviewed) with the reviewer's
// name and the time on every row. The newest review of this job is loaded back on the next visit.

import { api, download } from "./api.js";
import { h, num, shortId, when } from "./dom.js";

const LIMBS = { self_touch: ["LH", "RH", "LF", "RF"], hand_regard: ["LH", "RH"] };
const REVIEWER = "egosim.reviewer";
const REGIONS = ["head", "torso", "left_arm", "right_arm", "left_leg", "right_leg"];

function csvCell(value) {
  const text = value == null ? "" : String(value);
  return /[",\n]/.test(text) ? `"${text.replaceAll('"', '""')}"` : text;
}

export async function renderReview(ctx, job, view, { seek, frameOf, currentTime }) {
  const section = h("section", { class: "card", id: "episodes", "aria-labelledby": "episodes-heading" });
  const prefix = `review-${job.id.slice(0, 12)}`;
  let saved = null;
  try {
    const sets = await api(`/sessions/${encodeURIComponent(job.session_id)}/codings?source=reviewed&limit=100`);
    const mine = sets.data.find((s) => (s.files || []).some((f) => f.startsWith(prefix)));
    if (mine) saved = await api(`/codings/${encodeURIComponent(mine.id)}`);
  } catch (err) {
    ctx.showError(err);
  }
  const start = saved
    ? saved.events.map((e) => ({ ...e, keep: true, origin: e.data?.origin || "detected" }))
    : view.episodes.map((e) => ({ ...e, keep: true, origin: "detected" }));
  const rows = start.map((e, k) => ({ id: k, kind: e.kind, limb: e.limb, location: e.location || "",
    onset_s: e.onset_s, offset_s: e.offset_s, keep: e.keep, origin: e.origin }));
  let nextId = rows.length;

  const tbody = h("tbody");
  const status = h("p", { class: "form-status", role: "status", "aria-live": "polite", id: "review-status" },
    saved ? `Loaded the review saved by ${saved.events[0]?.data?.reviewer || "?"} on ${when(saved.events[0]?.data?.reviewed_at)} ` +
      `(coding ${shortId(saved.id)}).` : "Not reviewed yet: these are the episodes as detected.");
  const reviewer = h("input", { id: "review-name", type: "text", maxlength: "80", required: true,
    value: localStorage.getItem(REVIEWER) || "", autocomplete: "name" });

  function row(r) {
    const limb = h("select", { "aria-label": `limb of ${r.kind.replace("_", " ")} at ${num(r.onset_s, 2)} s`, "data-field": "limb" },
      LIMBS[r.kind].map((l) => h("option", { value: l, selected: l === r.limb }, l)));
    limb.addEventListener("change", () => { r.limb = limb.value; });
    const location = h("input", { type: "text", size: "5", maxlength: "12", value: r.location, "data-field": "location",
      disabled: r.kind !== "self_touch", "aria-label": `location of ${r.kind.replace("_", " ")} at ${num(r.onset_s, 2)} s` });
    location.addEventListener("change", () => { r.location = location.value.trim(); });
    const time = (field) => {
      r[field] = Number(Number(r[field]).toFixed(3)); // ms: finer than any frame rate codes
      const input = h("input", { type: "number", step: "0.001", min: "0", value: String(r[field]), class: "time",
        "data-field": field, "aria-label": `${field === "onset_s" ? "onset" : "offset"} (s) of ${r.kind.replace("_", " ")} at ${num(r.onset_s, 2)} s` });
      input.addEventListener("change", () => { r[field] = Number(input.value); });
      return input;
    };
    const keep = h("select", { "data-field": "keep", "aria-label": `decision on ${r.kind.replace("_", " ")} at ${num(r.onset_s, 2)} s` },
      h("option", { value: "keep", selected: r.keep }, "keep"), h("option", { value: "reject", selected: !r.keep }, "reject"));
    const tr = h("tr", { "data-episode": r.kind, "data-origin": r.origin, class: r.keep ? "" : "rejected" },
      h("td", {}, h("button", { type: "button", class: "secondary", onclick: () => seek(frameOf(r.onset_s)),
        "aria-label": `Go to the ${r.kind.replace("_", " ")} at ${num(r.onset_s, 2)} s` }, "Go")),
      h("td", {}, r.kind.replace("_", " "), r.origin === "added" ? h("span", { class: "hint" }, " (added)") : ""),
      h("td", {}, limb), h("td", {}, location), h("td", { class: "num" }, time("onset_s")),
      h("td", { class: "num" }, time("offset_s")), h("td", {}, keep));
    keep.addEventListener("change", () => { r.keep = keep.value === "keep"; tr.className = r.keep ? "" : "rejected"; });
    return tr;
  }
  function redraw() { tbody.replaceChildren(...rows.map(row)); }

  function add(kind) {
    const t = currentTime();
    rows.push({ id: nextId++, kind, limb: "LH", location: kind === "self_touch" ? "5L" : "", onset_s: Number(t.toFixed(2)),
      offset_s: Number((t + 0.3).toFixed(2)), keep: true, origin: "added" });
    rows.sort((a, b) => a.onset_s - b.onset_s);
    redraw();
    tbody.querySelector("tr[data-origin=added] select[data-field=limb]")?.focus();
  }

  async function save(button) {
    const name = reviewer.value.trim();
    if (!name) { status.textContent = "Type your name first: every reviewed row records who reviewed it."; reviewer.focus(); return; }
    for (const r of rows) {
      if (!(r.offset_s > r.onset_s)) { status.textContent = `An episode at ${num(r.onset_s, 2)} s ends before it starts: fix its offset.`; return; }
      if (r.kind === "self_touch" && r.keep && !r.location) { status.textContent = `The touch at ${num(r.onset_s, 2)} s has no location.`; return; }
    }
    localStorage.setItem(REVIEWER, name);
    const at = new Date().toISOString();
    const lines = ["limb,location,onset,offset,behaviour,origin,reviewer,reviewed_at,job"];
    for (const r of rows.filter((x) => x.keep)) {
      lines.push([r.limb, r.kind === "self_touch" ? r.location : "", r.onset_s.toFixed(3), r.offset_s.toFixed(3),
        r.kind === "self_touch" ? "touch" : "hand_regard", r.origin, name, at, job.id].map(csvCell).join(","));
    }
    const form = new FormData();
    const slug = name.toLowerCase().replace(/[^a-z0-9]+/g, "-").replace(/^-|-$/g, "").slice(0, 40) || "reviewer";
    form.append("files", new Blob([lines.join("\n") + "\n"], { type: "text/csv" }), `${prefix}-${slug}.csv`);
    form.append("source", "reviewed");
    button.disabled = true;
    try {
      const set = await api(`/sessions/${encodeURIComponent(job.session_id)}/codings`, { method: "POST", form });
      const kept = rows.filter((x) => x.keep).length;
      status.textContent = `Saved as reviewed coding ${shortId(set.id)} by ${name} (${kept} episode${kept === 1 ? "" : "s"}, ` +
        `${rows.length - kept} rejected).`;
      section.dataset.saved = set.id;
      showExports(set.id);
    } catch (err) {
      status.textContent = "Not saved.";
      ctx.showError(err);
    } finally {
      button.disabled = false;
    }
  }

  const saveButton = h("button", { type: "button", id: "review-save", onclick: (e) => save(e.currentTarget) }, "Save review");
  const exports = h("p", { class: "review-exports", id: "review-exports" });
  function showExports(setId) {
    const labels = { tinytouch: "TinyTouch export", datavyu: "Datavyu CSVs", plain: "plain CSV" };
    exports.replaceChildren("Download the saved review as ", ...Object.entries(labels).flatMap(([fmt, label], k) => [
      k ? " · " : "",
      h("button", { type: "button", class: "link", "data-export": fmt, onclick: () =>
        download(`/codings/${encodeURIComponent(setId)}/export?format=${fmt}`,
          `review-${job.id.slice(0, 8)}-${fmt}.${fmt === "plain" ? "csv" : "zip"}`).catch(ctx.showError) }, label)]));
  }
  if (saved) showExports(saved.id);

  // Agreement with the session's newest manual coding: per hand, the share of touch episodes whose first
  // location lies in each region (the seed paper's Figure 5), detected / reviewed / manual side by side.
  const agreement = h("div", { id: "agreement" });
  async function showAgreement() {
    let manual = null;
    try {
      const sets = await api(`/sessions/${encodeURIComponent(job.session_id)}/codings?source=manual&limit=1`);
      manual = sets.data[0] || null;
    } catch (err) {
      ctx.showError(err);
      return;
    }
    const detected = job.report?.annotations?.self_touch?.distribution;
    if (!manual || !detected) {
      agreement.replaceChildren(h("p", { class: "hint" }, manual ? "" : "Upload a manual coding of this session " +
        "(POST /api/v1/sessions/{id}/codings) to see how the detected touches agree with it."));
      return;
    }
    const groups = [["detected", detected, "#0072B2"], ...(saved ? [["reviewed", saved.distribution, "#009E73"]] : []),
      ["manual", manual.distribution, "#E69F00"]];
    const tv = (a, b) => 0.5 * REGIONS.reduce((sum, r) => sum + Math.abs((a?.[r] || 0) - (b?.[r] || 0)), 0);
    agreement.replaceChildren(
      h("h3", {}, `Agreement with the manual coding ${shortId(manual.id)}`),
      h("p", { class: "hint" }, "Share of each hand's touch episodes by the region first touched (%). " +
        "Total variation: 0 the same distribution, 1 none in common."),
      h("div", { class: "agreement" }, ["LH", "RH"].map((hand) => h("figure", { class: "agreement-hand", "data-hand": hand },
        h("figcaption", {}, `${hand === "LH" ? "Left" : "Right"} hand · total variation detected–manual `,
          h("strong", { "data-tv": hand }, num(tv(detected[hand], manual.distribution[hand]), 2))),
        REGIONS.map((region) => h("div", { class: "agreement-row" },
          h("span", { class: "agreement-label" }, region.replace("_", " ")),
          h("span", { class: "agreement-bars" }, groups.map(([name, dist, colour]) => {
            const value = dist?.[hand]?.[region] || 0;
            return h("span", { class: "agreement-bar", "data-group": name, "data-region": region, "data-value": String(value),
              title: `${name}: ${num(100 * value, 0)} %` },
              h("span", { class: "agreement-fill", style: { width: `${Math.round(100 * value)}%`, background: colour } }),
              h("span", { class: "agreement-value" }, `${num(100 * value, 0)}`));
          }))))))),
      h("p", { class: "legend" }, groups.map(([name, , colour]) => [h("span", { class: "swatch", style: { background: colour } }), ` ${name} `])));
  }
  showAgreement();
  section.append(
    h("h3", { id: "episodes-heading" }, `Episodes to review (${rows.length})`),
    h("p", { class: "hint" }, "Check each detected episode against the eye images and the 3D view (Go), keep or reject " +
      "it, correct its limb, location (TinyTouch code, e.g. 5L) or times, add the ones the detector missed at the " +
      "current frame, then save: the result is a reviewed coding of this session, which later jobs compare with."),
    h("div", { class: "table-wrap" }, h("table", {},
      h("caption", {}, "Self-touch and hand-regard episodes (times in s of session time)"),
      h("thead", {}, h("tr", {}, ["", "Kind", "Limb", "Location", "Onset (s)", "Offset (s)", "Decision"]
        .map((c, k) => h("th", { scope: "col", class: k === 4 || k === 5 ? "num" : "" }, c)))),
      tbody)),
    h("div", { class: "review-actions" },
      h("button", { type: "button", class: "secondary", id: "review-add-touch", onclick: () => add("self_touch") }, "Add a missed self-touch here"),
      h("button", { type: "button", class: "secondary", id: "review-add-regard", onclick: () => add("hand_regard") }, "Add a missed hand regard here"),
      h("label", { for: "review-name" }, "Reviewer"), reviewer, saveButton),
    status, exports, agreement);
  redraw();
  return section;
}
