// Messages at the top of the page: information fades after 5 s, errors stay until dismissed.
import { ApiError } from "./api.js";
import { $, el } from "./dom.js";

const KEEP = 4; // messages shown at most
const FADE_MS = 5000;

export function say(text, kind = "info") {
  const box = $("#messages");
  const close = el("button", { className: "close", textContent: "×", title: "Dismiss", type: "button" });
  const item = el("div", { className: `message ${kind}`, dataset: { testid: `message-${kind}` } },
    el("span", { textContent: text }), close);
  close.addEventListener("click", () => item.remove());
  box.prepend(item);
  while (box.children.length > KEEP) box.lastElementChild.remove();
  if (kind !== "error") setTimeout(() => item.remove(), FADE_MS);
}

export function report(error, what) {
  if (error instanceof ApiError) {
    const status = error.status ? ` (${error.status})` : "";
    say(`${what}: ${error.message}${status}`, "error");
  } else {
    say(`${what}: ${error}`, "error");
    console.warn(error);
  }
}

// Runs fn; on failure says `what` went wrong and returns undefined.
export async function attempt(what, fn) {
  try {
    return await fn();
  } catch (error) {
    report(error, what);
    return undefined;
  }
}
