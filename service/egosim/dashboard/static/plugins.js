// Plugins view: what GET /plugins discovered, with load status and errors.

import { api } from "./api.js";
import { h, statusBadge, table } from "./dom.js";

export async function renderPlugins({ main }) {
  main.append(h("h1", { tabindex: "-1" }, "Embodiment plugins"));
  const plugins = await api("/plugins");
  main.append(table("Discovered plugins", [
    { label: "Name", header: true, value: (p) => h("span", {}, h("code", {}, p.name), p.display_name ? ` ${p.display_name}` : "") },
    { label: "Version", value: (p) => p.version },
    { label: "Status", value: (p) => statusBadge(p.status) },
    { label: "Modalities", value: (p) => p.modalities.length ? p.modalities.join(", ") : "none" },
    { label: "Description / error", value: (p) => p.error ? h("span", { class: "error-text" }, p.error) : (p.description || "") },
  ], plugins, { empty: "No embodiment plugins are installed." }));
}
