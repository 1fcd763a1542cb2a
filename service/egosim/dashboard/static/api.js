// The dashboard's only door to the server: /api/v1 with the lab key from sessionStorage (X-API-Key).
// Errors carry the API's own `detail` text so the user sees what the server said.

export const API_PREFIX = "/api/v1";
const KEY_STORAGE = "egosim.apiKey";

export function getKey() {
  return sessionStorage.getItem(KEY_STORAGE) || "";
}

export function setKey(key) {
  sessionStorage.setItem(KEY_STORAGE, key.trim());
}

export function forgetKey() {
  sessionStorage.removeItem(KEY_STORAGE);
}

export class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
  }
}

// `detail` is a string, or FastAPI's list of validation problems ({loc, msg}).
function detailText(body, response) {
  const detail = body && body.detail;
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) {
    return detail.map((d) => {
      const where = (d.loc || []).filter((part) => part !== "body").join(".");
      return where ? `${where}: ${d.msg}` : String(d.msg);
    }).join("; ");
  }
  return `HTTP ${response.status} ${response.statusText}`.trim();
}

function headers(extra = {}) {
  const key = getKey();
  // No key: send none, so the API answers with its own "missing X-API-Key header".
  return key ? { "X-API-Key": key, ...extra } : { ...extra };
}

async function send(path, init) {
  try {
    return await fetch(API_PREFIX + path, init);
  } catch (err) {
    throw new ApiError(0, `cannot reach the egosim API (${err.message})`);
  }
}

async function failure(response) {
  let body = null;
  try {
    body = await response.json();
  } catch {
    // not JSON (a proxy's page, say): fall back to the status line
  }
  return new ApiError(response.status, detailText(body, response));
}

// JSON request: `body` is sent as JSON, `form` (FormData) as multipart. Returns the parsed answer (null for 204).
export async function api(path, { method = "GET", body, form } = {}) {
  const init = { method, headers: headers({ Accept: "application/json" }) };
  if (form) {
    init.body = form;
  } else if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const response = await send(path, init);
  if (!response.ok) throw await failure(response);
  if (response.status === 204) return null;
  return response.json();
}

// Artifacts need the key header, so a plain link cannot fetch them: download to a blob and save that.
export async function download(path, filename) {
  const response = await send(path, { headers: headers() });
  if (!response.ok) throw await failure(response);
  const url = URL.createObjectURL(await response.blob());
  const link = document.createElement("a");
  link.href = url;
  link.download = filename;
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60_000);
}

export async function health() {
  const response = await fetch("/healthz");
  return response.ok ? response.json() : null;
}

// Binary answers (eye images): the blob, and the response headers.
export async function apiBlob(path) {
  const response = await send(path, { headers: headers() });
  if (!response.ok) throw await failure(response);
  return { blob: await response.blob(), headers: response.headers };
}
