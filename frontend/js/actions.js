// The page's actions by name: the SHORTCUTS table's keys, the buttons' data-action attributes and
// the modules that implement them all meet here. run(name, ...args) runs one (a step's own
// buttons pass the step; a shortcut passes nothing and the action takes the selected step).

const ACTIONS = new Map();

export function register(table) {
  for (const [name, fn] of Object.entries(table)) ACTIONS.set(name, fn);
}

export function run(action, ...args) {
  const fn = ACTIONS.get(action);
  return fn ? fn(...args) : undefined;
}

// Static buttons with data-action run their action on click (a form's submit button is left to
// its form's submit handler).
export function bindButtons(root = document) {
  for (const button of root.querySelectorAll("button[data-action]")) {
    if (button.form && button.type === "submit") continue;
    button.addEventListener("click", () => run(button.dataset.action));
  }
}
