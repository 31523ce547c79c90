// Messages as toasts over the page (they never push the layout down): information fades after
// 5 s, errors stay until dismissed. The same message again is merged into the one shown (with a
// count); safety messages (the e-stop) are pinned above all others and never evicted by newer
// ones; a message about a topic ("connection", "auth") is cleared when that problem is over.
import { ApiError } from "./api.js";
import { $, el } from "./dom.js";

const KEEP = 4; // unpinned messages shown at most
const FADE_MS = 5000;

function find(box, key) {
  return [...box.children].find((item) => item.dataset.key === key) ?? null;
}

function dismiss(item) {
  clearTimeout(Number(item.dataset.timer));
  item.remove();
}

// say(text, kind, {pin, topic, key}): pin keeps it above the others until dismissed (or its
// topic clears); topic names the problem it is about; key merges messages (default: the text).
export function say(text, kind = "info", { pin = false, topic = "", key = text } = {}) {
  const box = $(pin ? "#messages-pinned" : "#messages-list");
  const item = find($("#messages-pinned"), key) ?? find($("#messages-list"), key);
  if (item) { // the same message again: count it and show it first
    const count = Number(item.dataset.count) + 1;
    item.dataset.count = String(count);
    item.querySelector(".count").textContent = `×${count}`;
    item.querySelector(".text").textContent = text;
    item.parentElement.prepend(item);
    if (kind !== "error" && !pin) fadeLater(item);
    return item;
  }
  const close = el("button", { className: "close", textContent: "×", title: "Dismiss", type: "button" });
  const fresh = el("div", {
    className: `message ${kind}${pin ? " pinned" : ""}`,
    dataset: { testid: `message-${kind}`, key, topic, count: "1" },
  }, el("span", { className: "text", textContent: text }), el("span", { className: "count" }), close);
  close.addEventListener("click", () => dismiss(fresh));
  box.prepend(fresh);
  const list = $("#messages-list");
  while (list.children.length > KEEP) dismiss(list.lastElementChild);
  if (kind !== "error" && !pin) fadeLater(fresh);
  return fresh;
}

function fadeLater(item) {
  clearTimeout(Number(item.dataset.timer));
  item.dataset.timer = String(setTimeout(() => item.remove(), FADE_MS));
}

// The problem `topic` is over (the server is back, the token was given): its messages go.
export function clearTopic(topic) {
  for (const item of document.querySelectorAll(`#messages .message[data-topic="${topic}"]`)) dismiss(item);
}

// The topic of a failed request: the server away, or the API token missing.
export function topicOf(error) {
  if (error instanceof ApiError && error.status === 0) return "connection";
  if (error instanceof ApiError && error.status === 401) return "auth";
  return "";
}

// What the server says, in an operator's words: no endpoints, variable names or internal scores
// (those are for scripts, which read the API's own messages), and what to do next.
const PLAIN = [
  [/[^.:;]*\bnot in view\b[^.;]*/i, "the object is not visible from the hover pose: move it into view, or jog above it and add an example here (X)"],
  [/[^.:;]*\bmotion timeout\b[^.;]*/i, "the arm did not reach its target in time (it may have hit something): check the scene, then try again"],
  [/[^.:;]*\bservo did not settle\b[^.;]*/i, "the gripper could not settle over the object: add an example of this pick (X), or move the object nearer the middle of the view"],
  [/\s*\((?:[A-Z]+ )?\/api\/[^)]*\)/g, ""], // "(POST /api/robot/estop/clear)"
  [/\b(?:GET|POST|PUT|PATCH|DELETE) \/api\/\S+/g, "the page's button"],
  [/\s*\(best Q [^)]*\)/g, ""],
  [/\bbest Q [\d.]+ *[<>]=? *[\d.]+/g, ""],
  [/\s*\(its hover pose p_hover\)/g, " (its hover pose)"],
  [/\bp_hover\b/g, "the hover pose"],
  [/\bp_target\b/g, "the grasp pose"],
  [/\bCOBOT_[A-Z_]+\b/g, "a server setting"],
  [/\bsmart_grasp\b/g, "Smart grasp"],
  [/\bclear it\b/g, "release it (Release e-stop)"],
];

export function operatorText(text) {
  let out = String(text ?? "");
  for (const [pattern, plain] of PLAIN) out = out.replace(pattern, plain);
  return out.replace(/\s{2,}/g, " ").trim();
}

export function report(error, what, options = {}) {
  const topic = options.topic ?? topicOf(error);
  if (topic === "auth") { // one message however many requests the server refused
    say("The server asks for its API token: press “API token” at the top of the page and enter it.", "error",
      { ...options, topic, key: "auth" });
    return;
  }
  if (error instanceof ApiError) {
    say(`${what}: ${operatorText(error.message)}`, "error", { ...options, topic });
  } else {
    say(`${what}: ${error}`, "error", { ...options, topic });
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
