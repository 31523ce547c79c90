// fetch() for the REST API: JSON in and out (or a Blob, or the raw Response); a non-2xx answer
// throws an ApiError carrying the server's {"detail": "..."} message. A 401 asks for the API
// token (auth.js) and retries with the one the operator gives (until they cancel).
import { authHeaders, requestToken, token } from "./auth.js";
import { emit, store } from "./store.js";

// Whether the server answered the last request ("reachable" is published when that changes).
function reached(yes) {
  if (store.reachable === yes) return;
  store.reachable = yes;
  emit("reachable", yes);
}

export class ApiError extends Error {
  constructor(status, detail, path) {
    super(detail);
    this.status = status;
    this.path = path;
  }
}

async function detailOf(response) {
  const text = await response.text();
  let data = text;
  try { data = JSON.parse(text); } catch { /* not JSON: the text itself */ }
  let detail = data && typeof data === "object" ? data.detail : data;
  if (typeof detail !== "string") detail = detail ? JSON.stringify(detail) : response.statusText;
  return detail;
}

// options: json (a body to send as JSON), body + contentType (any other body), as: "json"
// (default), "blob" ({blob, headers}) or "response" (the Response, body unread).
export async function request(method, path, { json, body, contentType, as = "json" } = {}) {
  const headers = {};
  if (json !== undefined) {
    headers["content-type"] = "application/json";
    body = JSON.stringify(json);
  } else if (contentType) {
    headers["content-type"] = contentType;
  } else if (method !== "GET") {
    headers["content-type"] = "application/json"; // the server refuses other sites' "simple" requests
  }
  for (;;) {
    const sent = token();
    let response;
    try {
      response = await fetch(path, { method, body, headers: authHeaders(headers) });
    } catch {
      reached(false);
      throw new ApiError(0, "the server cannot be reached (is it running, and is the network up?)", path);
    }
    reached(true);
    if (!response.ok) {
      const detail = await detailOf(response);
      if (response.status === 401 && await requestToken(sent, detail)) continue; // with the new token
      throw new ApiError(response.status, detail, path);
    }
    if (as === "response") return response;
    if (as === "blob") return { blob: await response.blob(), headers: response.headers };
    const text = await response.text();
    if (!text) return null;
    try { return JSON.parse(text); } catch { return text; }
  }
}

export const get = (path) => request("GET", path);
export const post = (path, body) => request("POST", path, { json: body ?? {} });
export const patch = (path, body) => request("PATCH", path, { json: body });
export const del = (path) => request("DELETE", path);
export const getBlob = (path) => request("GET", path, { as: "blob" });
