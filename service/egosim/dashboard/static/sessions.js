// Sessions view: upload a file (optional fps / age / name), list the lab's sessions, delete one.

import { api } from "./api.js";
import { bytes, h, num, shortId, table, when } from "./dom.js";

const PAGE = 100;

export async function renderSessions(ctx) {
  const { main } = ctx;
  const status = h("p", { class: "form-status", role: "status", "aria-live": "polite", id: "upload-status" });
  const listBox = h("div", { id: "session-list" });

  const form = h("form", { class: "card form-grid", id: "upload-form" },
    h("h2", {}, "Upload a session"),
    field("File", h("input", { id: "upload-file", name: "file", type: "file", required: true }),
      "C3D, TRC, BVH, NWB, OpenPose JSON, canonical .npz …", { wide: true }),
    field("Name", h("input", { id: "upload-name", name: "name", type: "text", maxlength: "200" }), "optional"),
    field("Frame rate (fps)", h("input", { id: "upload-fps", name: "fps", type: "number", min: "0", step: "any" }),
      "optional: when the file has none"),
    field("Age (months)", h("input", { id: "upload-age", name: "age_months", type: "number", min: "0", step: "any" }),
      "optional: infant age, for body size"),
    h("div", { class: "actions" }, h("button", { type: "submit", id: "upload-submit" }, "Upload")),
    status);

  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    ctx.clearError();
    const data = new FormData();
    const file = form.querySelector("#upload-file").files[0];
    if (!file) return;
    data.append("file", file, file.name);
    for (const name of ["name", "fps", "age_months"]) {
      const value = form.elements[name].value.trim();
      if (value) data.append(name, value);
    }
    const button = form.querySelector("#upload-submit");
    button.disabled = true;
    status.textContent = `Uploading ${file.name}…`;
    try {
      const s = await api("/sessions", { method: "POST", form: data });
      status.textContent = s.duplicate
        ? `Already uploaded: ${s.name} (${shortId(s.id)}), ${s.frames} frames.`
        : `Uploaded ${s.name} (${shortId(s.id)}): ${s.frames} frames, ${s.keypoints} keypoints at ${num(s.fps)} fps.`
          + ((s.notes || []).length ? ` Notes: ${s.notes.join("; ")}` : "");
      form.reset();
      await refresh();
    } catch (err) {
      status.textContent = "Upload failed.";
      ctx.showError(err);
    } finally {
      button.disabled = false;
    }
  });

  async function remove(session, button) {
    // Two clicks: the first arms the button, the second deletes (no modal dialog needed).
    if (button.dataset.armed !== "yes") {
      button.dataset.armed = "yes";
      button.textContent = "Confirm delete";
      button.setAttribute("aria-label", `Confirm: delete session ${session.name} and its jobs`);
      return;
    }
    button.disabled = true;
    try {
      await api(`/sessions/${encodeURIComponent(session.id)}`, { method: "DELETE" });
      status.textContent = `Deleted ${session.name}.`;
      await refresh();
    } catch (err) {
      ctx.showError(err);
      button.disabled = false;
    }
  }

  async function refresh() {
    const page = await api(`/sessions?limit=${PAGE}`);
    listBox.replaceChildren(
      h("h2", {}, "Sessions ", h("span", { class: "count" }, `(${page.count})`)),
      table("Uploaded sessions, newest first", [
        { label: "Name", header: true, value: (s) => h("span", { title: s.id }, s.name) },
        { label: "ID", value: (s) => h("code", { title: s.id }, shortId(s.id)) },
        { label: "Frames", numeric: true, value: (s) => num(s.frames) },
        { label: "Keypoints", numeric: true, value: (s) => num(s.keypoints) },
        { label: "fps", numeric: true, value: (s) => num(s.fps) },
        { label: "Format", value: (s) => s.format },
        { label: "Age (mo)", numeric: true, value: (s) => num(s.age_months, 1) },
        { label: "Size", numeric: true, value: (s) => bytes(s.size_bytes) },
        { label: "Uploaded", value: (s) => when(s.created_at) },
        { label: "Import notes", value: (s) => (s.notes || []).length
            ? h("details", { class: "notes", "data-notes": s.id }, h("summary", {}, `${s.notes.length} note${s.notes.length === 1 ? "" : "s"}`),
              h("ul", {}, s.notes.map((n) => h("li", {}, n))))
            : h("span", { class: "hint" }, "none") },
        { label: "Actions", value: (s) => h("span", { class: "row-actions" },
            h("a", { href: `#/jobs?session=${encodeURIComponent(s.id)}`, class: "button-link" }, "New job"),
            h("button", { type: "button", class: "danger", "aria-label": `Delete session ${s.name}`,
              onclick: (e) => remove(s, e.currentTarget) }, "Delete")) },
      ], page.data, { empty: "No sessions yet: upload one above." }),
      page.count > page.data.length ? h("p", { class: "hint" }, `Showing the newest ${page.data.length} of ${page.count}.`) : "");
  }

  main.append(h("h1", { tabindex: "-1" }, "Sessions"), form, listBox);
  await refresh();
}

export function field(label, input, hint, { wide = false } = {}) {
  const hintId = hint ? `${input.id}-hint` : undefined;
  if (hintId) input.setAttribute("aria-describedby", hintId);
  return h("div", { class: wide ? "field wide" : "field" },
    h("label", { for: input.id }, label),
    input,
    hint ? h("span", { class: "hint", id: hintId }, hint) : "");
}
