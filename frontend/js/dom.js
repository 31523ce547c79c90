// Small DOM and formatting helpers shared by the page's modules.
import { run } from "./actions.js";
import { addTooltip } from "./shortcuts.js";

export const $ = (selector) => document.querySelector(selector);

// el("button", {className: "small", textContent: "Go", dataset: {id: 3}}, child, ...)
export function el(tag, props = {}, ...children) {
  const node = document.createElement(tag);
  const { dataset, ...rest } = props;
  Object.assign(node, rest);
  if (dataset) Object.assign(node.dataset, dataset);
  node.append(...children.filter((child) => child !== null && child !== undefined && child !== false));
  return node;
}

// A button for an action of the SHORTCUTS table (its tooltip shows the key) that runs the
// action with `args` (e.g. the step it belongs to) when clicked.
export function actionButton(action, text, { className = "small secondary", title, args = [] } = {}) {
  const button = el("button", { className, textContent: text, type: "button", dataset: { action } });
  if (title) button.dataset.title = title;
  button.addEventListener("click", (event) => {
    event.stopPropagation();
    run(action, ...args);
  });
  addTooltip(button);
  return button;
}

export const fmt = (value, digits = 3) => Number(value).toFixed(digits);
export const fmtVector = (v) => `(${v.map((x) => fmt(x)).join(", ")})`;
export const degrees = (radians, digits = 1) => `${fmt(radians * 180 / Math.PI, digits)}°`;
export const plural = (n, word) => `${n} ${word}${n === 1 ? "" : "s"}`;

// Shows an image Blob in `img`, releasing the object URL of the one it showed before.
export function showBlob(img, blob) {
  const previous = img.dataset.objectUrl;
  const url = URL.createObjectURL(blob);
  img.dataset.objectUrl = url;
  img.src = url;
  if (previous) URL.revokeObjectURL(previous);
}

// Asks the operator in the page's own dialog; resolves to the value of the button pressed, or
// "" when it is cancelled (Escape, or Cancel). buttons: [{value, label, className}], the first
// one focused.
export function choose(title, text, buttons) {
  const dialog = $("#confirm-dialog");
  if (dialog.open) dialog.close("");
  $("#confirm-title").textContent = title;
  $("#confirm-text").textContent = text;
  const all = [...buttons, { value: "", label: "Cancel", className: "secondary" }];
  $("#confirm-buttons").replaceChildren(...all.map(({ value, label, className = "" }) =>
    el("button", { value, textContent: label, className, dataset: { choice: value } })));
  dialog.returnValue = "";
  return new Promise((resolve) => {
    dialog.addEventListener("close", () => resolve(dialog.returnValue), { once: true });
    dialog.showModal();
    $("#confirm-buttons button").focus();
  });
}
