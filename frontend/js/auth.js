// The API token (COBOT_API_TOKEN). When the server answers 401, the page asks for the token once
// (one dialog, however many requests were refused meanwhile), keeps it in sessionStorage and
// retries. fetch sends it as "Authorization: Bearer"; URLs a browser loads by itself (the events
// WebSocket, <img> sources) carry it as ?access_token=.

import { emit } from "./store.js";

const STORAGE_KEY = "cobot.apiToken";
const listeners = [];
let pending = null; // the dialog's answer while it is open
let declined = false; // the operator cancelled: no dialog again until they ask for one

// Whether the page waits for a token (the dialog is open, or the operator cancelled it): the
// e-stop says so, and what polls in the background waits instead of asking again and again.
export function tokenNeeded() {
  return Boolean(pending) || declined;
}

export function token() {
  return sessionStorage.getItem(STORAGE_KEY);
}

export function authHeaders(headers = {}) {
  const current = token();
  return current ? { ...headers, authorization: `Bearer ${current}` } : headers;
}

export function withToken(url) {
  const current = token();
  if (!current || !url) return url;
  const address = new URL(url, location.href);
  address.searchParams.set("access_token", current);
  return address.origin === location.origin ? address.pathname + address.search : address.href;
}

// Called after the operator gives a token from the header's button: the page reloads what
// could not load without it (requests refused while the dialog is open retry by themselves).
export function onTokenChange(listener) {
  listeners.push(listener);
}

// A request sent with token `sent` got 401 because of `reason`: true once there is a token
// worth retrying with (a new one, from the dialog or from another request's dialog).
export async function requestToken(sent, reason) {
  if (token() !== sent) return true;
  if (pending) return pending;
  if (declined) return false;
  return askForToken(reason);
}

// Opens the dialog (the header's "API token" button does, too, even after a cancel).
export function askForToken(reason = "", { fromButton = false } = {}) {
  if (pending) return pending;
  const wasDeclined = declined;
  declined = false;
  const dialog = document.querySelector("#token-dialog");
  const input = document.querySelector("#token-input");
  document.querySelector("#token-button").hidden = false;
  document.querySelector("#token-reason").textContent = reason;
  input.value = "";
  pending = new Promise((resolve) => {
    dialog.addEventListener("close", () => {
      pending = null;
      const given = input.value.trim();
      if (dialog.returnValue !== "ok" || !given) {
        declined = true;
        resolve(false);
        emit("auth", { needed: true });
        return;
      }
      sessionStorage.setItem(STORAGE_KEY, given);
      resolve(true);
      emit("auth", { needed: false });
      if (fromButton || wasDeclined) for (const listener of listeners) listener();
    }, { once: true });
  });
  dialog.returnValue = "";
  dialog.showModal();
  emit("auth", { needed: true });
  input.focus();
  return pending;
}

export function installTokenDialog() {
  const dialog = document.querySelector("#token-dialog");
  document.querySelector("#token-cancel").addEventListener("click", () => dialog.close(""));
  document.querySelector("#token-button").addEventListener("click", () => askForToken("", { fromButton: true }));
}
