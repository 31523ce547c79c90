// The page's actions by name: the SHORTCUTS table's keys, the buttons' data-action attributes and
// the modules that implement them all meet here. run(name, ...args) runs one (a step's own
// buttons pass the step; a shortcut passes nothing and the action takes the selected step; a
// held key or button of a hold action passes its Hold).
import { Hold, shortcutFor } from "./shortcuts.js";

const ACTIONS = new Map();

export function register(table) {
  for (const [name, fn] of Object.entries(table)) ACTIONS.set(name, fn);
}

export function run(action, ...args) {
  const fn = ACTIONS.get(action);
  return fn ? fn(...args) : undefined;
}

// A button of a hold action (a jog) acts while it is pressed: from the pointer going down to it
// going up or leaving the button. Pressed from the keyboard, it is one step.
export function bindHold(button, action, ...args) {
  let hold = null;
  const release = () => {
    hold?.release();
    hold = null;
  };
  button.addEventListener("pointerdown", (event) => {
    if (event.button !== 0 || button.disabled) return;
    event.preventDefault(); // no focus, no text selection
    release();
    hold = new Hold();
    button.setPointerCapture?.(event.pointerId);
    run(action, ...args, hold);
  });
  for (const type of ["pointerup", "pointercancel", "lostpointercapture"]) button.addEventListener(type, release);
  button.addEventListener("click", (event) => {
    if (event.detail === 0) run(action, ...args); // from the keyboard: one step
  });
}

// Static buttons with data-action run their action on click (a form's submit button is left to
// its form's submit handler).
export function bindButtons(root = document) {
  for (const button of root.querySelectorAll("button[data-action]")) {
    if (button.form && button.type === "submit") continue;
    if (shortcutFor(button.dataset.action)?.hold) bindHold(button, button.dataset.action);
    else button.addEventListener("click", () => run(button.dataset.action));
  }
}
