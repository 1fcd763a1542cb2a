// Shell of the dashboard: the key form, the error banner, and a hash router (#/jobs, #/jobs/ID, #/sessions,
// #/plugins) that renders one view at a time into <main>.

import { ApiError, forgetKey, getKey, health, setKey } from "./api.js";
import { h } from "./dom.js";
import { renderJob } from "./job.js";
import { renderJobs } from "./jobs.js";
import { renderPlugins } from "./plugins.js";
import { renderSessions } from "./sessions.js";
import { renderStudies, renderStudy } from "./studies.js";

const main = document.getElementById("main");
const errorBox = document.getElementById("error");
const errorText = document.getElementById("error-text");
let timer = null;
let renderCount = 0;

function showError(err) {
  const text = err instanceof ApiError || err instanceof Error ? err.message : String(err);
  errorText.textContent = err instanceof ApiError && err.status ? `${text} (HTTP ${err.status})` : text;
  errorBox.dataset.status = err instanceof ApiError ? String(err.status) : "";
  errorBox.hidden = false;
}

function clearError() {
  errorBox.hidden = true;
  errorText.textContent = "";
}

// A view asks to be refreshed (while jobs run); a new route cancels the pending refresh.
function refreshLater(fn, ms) {
  clearTimeout(timer);
  const mine = renderCount;
  timer = setTimeout(() => { if (mine === renderCount) fn(); }, ms);
}

function parseRoute() {
  const [path, query = ""] = location.hash.replace(/^#/, "").split("?");
  const parts = path.split("/").filter(Boolean);
  return { parts, params: new URLSearchParams(query) };
}

// `moved`: the user navigated, so focus goes to the new view's heading (screen readers announce it).
async function route(moved = false) {
  clearTimeout(timer);
  renderCount += 1;
  clearError();
  const { parts, params } = parseRoute();
  const name = parts[0] || "jobs";
  for (const link of document.querySelectorAll("[data-nav]")) {
    if (link.dataset.nav === name) link.setAttribute("aria-current", "page");
    else link.removeAttribute("aria-current");
  }
  // Each render draws into its own container and reports errors only while it is the current one: a slow
  // request of a view the user has left can neither append to the next view nor show its error there.
  const current = ((n) => () => n === renderCount)(renderCount);
  const view = document.createElement("div");
  main.replaceChildren(view);
  const ctx = { main: view, params, showError: (err) => { if (current()) showError(err); }, clearError, refreshLater, isCurrent: current };
  main.setAttribute("aria-busy", "true");
  try {
    if (!getKey()) renderNoKey(ctx); // nothing to ask the API without a key: say how to get one
    else if (name === "plugins") await renderPlugins(ctx);
    else if (name === "sessions") await renderSessions(ctx);
    else if (name === "studies" && parts[1]) await renderStudy(ctx, decodeURIComponent(parts[1]));
    else if (name === "studies") await renderStudies(ctx);
    else if (name === "jobs" && parts[1]) await renderJob(ctx, decodeURIComponent(parts[1]));
    else await renderJobs(ctx);
  } catch (err) {
    ctx.showError(err);
  } finally {
    if (current()) main.removeAttribute("aria-busy");
  }
  if (!current()) return;
  if (!getKey()) {
    document.getElementById("api-key").focus({ preventScroll: true }); // where the key goes
    return;
  }
  const heading = main.querySelector("h1");
  if (heading && (moved || document.activeElement === document.body)) heading.focus({ preventScroll: true });
}

function renderNoKey(ctx) {
  const code = (text) => h("code", {}, text);
  ctx.main.append(h("h1", { tabindex: "-1" }, "This dashboard needs your lab's API key"),
    h("section", { class: "card keyhelp", id: "no-key", "aria-labelledby": "no-key-heading" },
      h("h2", { id: "no-key-heading" }, "How to get one"),
      h("p", {}, "Everything here — sessions, jobs, their plots and files — belongs to a lab, and the key says " +
        "which lab you are. Without one the server shows nothing."),
      h("ol", {},
        h("li", {}, "Ask whoever runs this egosim server for a key for your lab. They make one on the server with ",
          code("egosim keys create --lab YOUR-LAB"), "; it prints the key once, on its last line (it starts with ",
          code("egk_"), ")."),
        h("li", {}, "Paste it into the ", h("strong", {}, "API key"), " field at the top of this page and press ",
          h("strong", {}, "Use key"), "."),
        h("li", {}, "The key stays in this browser tab only (it is forgotten when the tab closes, or with ",
          h("strong", {}, "Forget"), ") and is sent to this server alone.")),
      h("p", { class: "hint" }, "A key that was shared by mistake can be revoked with ", code("egosim keys revoke"),
        " and replaced. Programs use the same key in the ", code("X-API-Key"), " header: see the ",
        h("a", { href: "/docs" }, "API documentation"), ".")));
}

function showKeyStatus() {
  const key = getKey();
  document.getElementById("key-status").textContent = key ? `using ${key.slice(0, 12)}…` : "no key set";
  document.getElementById("api-key").value = "";
}

document.getElementById("key-form").addEventListener("submit", (event) => {
  event.preventDefault();
  const value = document.getElementById("api-key").value.trim();
  if (value) setKey(value);
  showKeyStatus();
  route();
});

document.getElementById("key-forget").addEventListener("click", () => {
  forgetKey();
  showKeyStatus();
  route();
});

document.getElementById("error-close").addEventListener("click", clearError);
window.addEventListener("hashchange", () => route(true));

health().then((info) => {
  if (info) document.getElementById("version").textContent = `egosim ${info.version}`;
}).catch(() => {});

showKeyStatus();
if (!getKey()) document.getElementById("api-key").focus();
route();
