// The keyboard shortcuts: one table, used by the key handler, the help overlay and the buttons'
// tooltips. Keys are KeyboardEvent.key values (letters in lower case; Shift is ignored for them).

// moves: the action moves the robot (Enter never presses its button); hold: it acts while its
// key or button is held (a tap is one step); global: its key acts whatever has the focus.
export const SHORTCUTS = [
  { action: "record-move", keys: ["m"], label: "Record a move step" },
  { action: "record-pick", keys: ["p"], label: "Record a pick step (closes the gripper)", moves: true },
  { action: "record-place", keys: ["l"], label: "Record a place step (opens the gripper)", moves: true },
  { action: "jog-x+", keys: ["ArrowUp", "w"], label: "Jog +X (away from the base); hold to keep going", moves: true, hold: true },
  { action: "jog-x-", keys: ["ArrowDown", "s"], label: "Jog −X (towards the base); hold to keep going", moves: true, hold: true },
  { action: "jog-y+", keys: ["ArrowLeft", "a"], label: "Jog +Y (left); hold to keep going", moves: true, hold: true },
  { action: "jog-y-", keys: ["ArrowRight", "d"], label: "Jog −Y (right); hold to keep going", moves: true, hold: true },
  { action: "jog-z+", keys: ["r", "PageUp"], label: "Jog up (+Z); hold to keep going", moves: true, hold: true },
  { action: "jog-z-", keys: ["f", "PageDown"], label: "Jog down (−Z); hold to keep going", moves: true, hold: true },
  { action: "jog-yaw+", keys: ["q"], label: "Turn the gripper left (+yaw); hold to keep going", moves: true, hold: true },
  { action: "jog-yaw-", keys: ["e"], label: "Turn the gripper right (−yaw); hold to keep going", moves: true, hold: true },
  { action: "gripper", keys: ["g"], label: "Open / close the gripper", moves: true },
  { action: "home", keys: ["Home"], label: "Move the robot to its home pose", moves: true },
  { action: "retract", keys: ["End"], label: "Retract: move the gripper straight up", moves: true },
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
  { action: "replay", keys: ["Enter"], label: "Replay the open demonstration", moves: true },
  { action: "replay-step", keys: ["o"], label: "Replay the selected step on its own", moves: true },
  { action: "pause", keys: ["k", "Pause"], label: "Pause / resume the replay", global: true },
  { action: "stop", keys: [" "], label: "Stop the replay (or any motion)", global: true },
  { action: "estop", keys: ["Escape"], label: "Emergency stop (also closes an open dialog)", global: true },
  { action: "undo", keys: ["u"], label: "Undo the last change to the steps (delete, re-record, move, add an example)" },
  { action: "scene-randomise", keys: ["z"], label: "Put the open demonstration's object at a random pose (in view of its hover pose)" },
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

// What is open over the page: the help overlay or a dialog (the token, a confirmation).
export function openOverlay() {
  const help = document.querySelector("#help");
  if (help && !help.hidden) return help;
  return document.querySelector("dialog[open]");
}

function closeOverlay(overlay) {
  if (overlay instanceof HTMLDialogElement) overlay.close("");
  else overlay.hidden = true;
}

export const movesRobot = (action) => Boolean(shortcutFor(action)?.moves);

// A press of a hold action's key or button: held until released (release() ends it).
export class Hold {
  constructor() {
    this.held = true;
    this.since = performance.now();
    this.listeners = [];
  }

  onRelease(listener) {
    this.listeners.push(listener);
  }

  release() {
    if (!this.held) return;
    this.held = false;
    for (const listener of this.listeners) listener();
  }
}

const holds = new Map(); // key -> the Hold of the press it started
export function releaseAll() {
  for (const hold of holds.values()) hold.release();
  holds.clear();
}

// Calls run(action, hold) for a shortcut key. In the capture phase, so that the global keys
// (Escape e-stop, Space stop, K pause) act whatever has the focus: a button clicked a moment ago
// would otherwise take Space or Enter as a press of itself. Escape also closes an open dialog
// or overlay (and works while typing); while one is open, no other shortcut acts but Space and K.
// Enter never presses a focused button that moves the robot.
export function installShortcuts(run) {
  window.addEventListener("keydown", (event) => {
    if (event.ctrlKey || event.metaKey || event.altKey || event.isComposing) return;
    const key = normalise(event.key);
    const shortcut = BY_KEY.get(key);
    const target = event.target;
    const overlay = openOverlay();
    if (key === "Escape") {
      event.preventDefault();
      event.stopPropagation();
      if (overlay) closeOverlay(overlay);
      if (isTyping(target)) target.blur();
      releaseAll();
      run("estop");
      return;
    }
    const onButton = target instanceof Element && target.closest("button, a, summary");
    if (key === "Enter" && onButton && movesRobot(onButton.dataset?.action)) {
      event.preventDefault(); // Enter does not press a button that moves the robot
      event.stopPropagation();
      return;
    }
    if (!shortcut) return;
    if (shortcut.global && !isTyping(target)) {
      event.preventDefault();
      event.stopPropagation();
      if (!event.repeat) run(shortcut.action);
      return;
    }
    if (overlay) {
      if (shortcut.action === "help" && overlay.id === "help") {
        event.preventDefault();
        run("help");
      }
      return; // nothing else acts behind a dialog or the help
    }
    if (isTyping(target)) return;
    if (key === "Enter" && onButton) return; // Enter on a focused button presses it, as usual
    event.preventDefault();
    if (shortcut.hold) {
      if (event.repeat || holds.has(key)) return; // the key is held: its first press goes on
      const hold = new Hold();
      holds.set(key, hold);
      run(shortcut.action, hold);
      return;
    }
    if (event.repeat) return;
    run(shortcut.action);
  }, true);
  window.addEventListener("keyup", (event) => {
    const key = normalise(event.key);
    if (key === " " && !isTyping(event.target)) event.preventDefault(); // Space clicks on key up
    const hold = holds.get(key);
    if (hold) {
      holds.delete(key);
      hold.release();
    }
  }, true);
  window.addEventListener("blur", releaseAll); // a key released elsewhere never comes back up
  // A button keeps the focus after a mouse click: give it back to the page, so that Enter and
  // Space mean their shortcuts and not "press the button I clicked a moment ago".
  document.addEventListener("click", (event) => {
    if (event.detail > 0) event.target.closest?.("button, summary")?.blur();
  });
  document.addEventListener("change", (event) => {
    if (event.target instanceof HTMLSelectElement) event.target.blur();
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
