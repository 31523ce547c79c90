// The keyboard shortcuts: one table, used by the key handler, the help overlay and the buttons'
// tooltips. Keys are KeyboardEvent.key values (letters in lower case; Shift is ignored for them).

export const SHORTCUTS = [
  { action: "record-move", keys: ["m"], label: "Record a move step" },
  { action: "record-pick", keys: ["p"], label: "Record a pick step (closes the gripper)" },
  { action: "record-place", keys: ["l"], label: "Record a place step (opens the gripper)" },
  { action: "jog-x+", keys: ["ArrowUp", "w"], label: "Jog +X (away from the base)" },
  { action: "jog-x-", keys: ["ArrowDown", "s"], label: "Jog −X (towards the base)" },
  { action: "jog-y+", keys: ["ArrowLeft", "a"], label: "Jog +Y (left)" },
  { action: "jog-y-", keys: ["ArrowRight", "d"], label: "Jog −Y (right)" },
  { action: "jog-z+", keys: ["r", "PageUp"], label: "Jog up (+Z)" },
  { action: "jog-z-", keys: ["f", "PageDown"], label: "Jog down (−Z)" },
  { action: "jog-yaw+", keys: ["q"], label: "Turn the gripper left (+yaw)" },
  { action: "jog-yaw-", keys: ["e"], label: "Turn the gripper right (−yaw)" },
  { action: "gripper", keys: ["g"], label: "Open / close the gripper" },
  { action: "step-larger", keys: ["]"], label: "Larger jog step" },
  { action: "step-smaller", keys: ["["], label: "Smaller jog step" },
  { action: "select-previous", keys: [","], label: "Select the previous step" },
  { action: "select-next", keys: ["."], label: "Select the next step" },
  { action: "step-up", keys: ["<"], label: "Move the selected step up" },
  { action: "step-down", keys: [">"], label: "Move the selected step down" },
  { action: "rerecord", keys: ["c"], label: "Re-record the selected step at the robot's pose" },
  { action: "add-example", keys: ["x"], label: "Add an example to the selected pick step (jog above the object first)" },
  { action: "retrain", keys: ["t"], label: "Retrain the selected pick step's model" },
  { action: "heatmap", keys: ["h"], label: "Show / hide the selected pick step's heat map on the camera" },
  { action: "replay", keys: ["Enter"], label: "Replay the open demonstration" },
  { action: "replay-step", keys: ["o"], label: "Replay the selected step on its own" },
  { action: "pause", keys: ["k", "Pause"], label: "Pause / resume the replay" },
  { action: "stop", keys: [" "], label: "Stop the replay" },
  { action: "estop", keys: ["Escape"], label: "Emergency stop" },
  { action: "scene-randomise", keys: ["z"], label: "Put the chosen scene object at a random pose" },
  { action: "new-demo", keys: ["n"], label: "New demonstration (type its name, Enter)" },
  { action: "help", keys: ["?"], label: "Show / hide this help" },
];

const KEY_NAMES = { " ": "Space", ArrowUp: "↑", ArrowDown: "↓", ArrowLeft: "←", ArrowRight: "→" };

export function keyName(key) {
  return KEY_NAMES[key] ?? (key.length === 1 ? key.toUpperCase() : key);
}

export function describeKeys(shortcut) {
  return shortcut.keys.map(keyName).join(" / ");
}

function normalise(key) {
  return key.length === 1 ? key.toLowerCase() : key;
}

const BY_KEY = new Map();
for (const shortcut of SHORTCUTS) {
  for (const key of shortcut.keys) BY_KEY.set(normalise(key), shortcut);
}

export function shortcutFor(action) {
  return SHORTCUTS.find((s) => s.action === action);
}

function isTyping(target) {
  if (!(target instanceof Element)) return false;
  if (target.isContentEditable) return true;
  const tag = target.tagName;
  if (tag === "TEXTAREA" || tag === "SELECT") return true;
  if (tag === "INPUT") {
    const type = (target.getAttribute("type") || "text").toLowerCase();
    return !["button", "submit", "checkbox", "radio", "range", "reset"].includes(type);
  }
  return false;
}

// Calls run(action, event) for a shortcut key; Escape (e-stop) works even while typing.
export function installShortcuts(run) {
  document.addEventListener("keydown", (event) => {
    if (event.ctrlKey || event.metaKey || event.altKey || event.isComposing) return;
    const shortcut = BY_KEY.get(normalise(event.key));
    if (!shortcut) return;
    if (isTyping(event.target)) {
      if (shortcut.action !== "estop") return;
      event.target.blur();
    }
    // Enter and Space on a focused button click it, as usual.
    if ((event.key === "Enter" || event.key === " ") && event.target instanceof Element &&
        event.target.closest("button, a, summary")) return;
    event.preventDefault();
    run(shortcut.action, event);
  });
}

// A button with data-action gets its shortcut in its tooltip (after its own data-title, if any).
export function addTooltip(button) {
  const shortcut = shortcutFor(button.dataset.action);
  if (!shortcut) {
    if (button.dataset.title) button.title = button.dataset.title;
    return;
  }
  const base = button.dataset.title || shortcut.label;
  button.dataset.title = base;
  button.title = `${base} (${describeKeys(shortcut)})`;
}

export function addTooltips(root = document) {
  for (const button of root.querySelectorAll("[data-action]")) addTooltip(button);
}

export function renderHelp(tbody) {
  tbody.replaceChildren(...SHORTCUTS.map((shortcut) => {
    const row = document.createElement("tr");
    row.dataset.shortcut = shortcut.action;
    const keys = document.createElement("td");
    keys.append(...shortcut.keys.flatMap((key, i) => {
      const kbd = document.createElement("kbd");
      kbd.textContent = keyName(key);
      return i ? [" / ", kbd] : [kbd];
    }));
    const label = document.createElement("td");
    label.textContent = shortcut.label;
    row.append(keys, label);
    return row;
  }));
}
