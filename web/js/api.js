// The REST transport: JSON in, JSON out, and an error that carries the server's 4xx detail.
// The dashboard calls the typed functions of the generated web/js/rest.js, which use `api`.

export class ApiError extends Error {
  /**
   * @param {number} status
   * @param {string} detail
   */
  constructor(status, detail) {
    super(`${status}: ${detail}`);
    this.status = status;
    this.detail = detail;
  }
}

/** @param {unknown} detail */
function describe(detail) {
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) {
    // pydantic validation errors: [{loc, msg, ...}]
    return detail.map((/** @type {{loc?: unknown[], msg?: string}} */ d) => `${(d.loc || []).slice(1).join(".") || "body"}: ${d.msg}`).join("; ");
  }
  return JSON.stringify(detail);
}

/**
 * @param {string} method
 * @param {string} path
 * @param {unknown} [body]
 * @returns {Promise<any>} the JSON answer
 */
export async function api(method, path, body) {
  /** @type {RequestInit & {headers: Record<string, string>}} */
  const init = { method, headers: {} };
  // A header no HTML form can set: the server refuses control requests without it or a JSON
  // body (server/core/security.py); the token itself travels in the cookie the dashboard URL set.
  if (method !== "GET") init.headers["X-BotLab-Request"] = "1";
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const res = await fetch(path, init);
  const text = await res.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch { data = text; }
  if (!res.ok) {
    const detail = data && typeof data === "object" && "detail" in data ? data.detail : data;
    throw new ApiError(res.status, describe(detail ?? res.statusText));
  }
  return data;
}

/** What went wrong, for a toast: the server's reason when it gave one. @param {unknown} err */
export function errorText(err) {
  if (err instanceof ApiError) return err.detail;
  return err instanceof Error ? err.message : String(err);
}

/** @param {string} message @param {boolean} [isError] */
export function toast(message, isError = false) {
  const box = document.getElementById("toasts");
  if (!box) return;
  const el = document.createElement("div");
  el.className = isError ? "toast err" : "toast";
  el.textContent = message;
  box.appendChild(el);
  setTimeout(() => el.remove(), isError ? 6000 : 3000);
}
