// The open demonstration's steps: recording, selection, the per-step buttons (replay this step,
// re-record, add an example, move up / down, delete), drag and drop to reorder, the controller.
import { register } from "./actions.js";
import { del, get, patch, post } from "./api.js";
import { withToken } from "./auth.js";
import { $, actionButton, choose, el, fmt, fmtVector, plural } from "./dom.js";
import { attempt, say } from "./messages.js";
import { emit, on, selectedStep, stepName, store } from "./store.js";

// The controllers a step may name, as the server lists them (GET /api/controllers: name,
// description, the actions each runs, those it runs by default); empty until they are loaded.
let controllers = [];

const stepsUrl = (step) => `/api/demonstrations/${step.demonstration_id}/steps/${step.id}`;

// -- the open demonstration -------------------------------------------------------------------

export async function openDemo(id, { select } = {}) {
  const demo = await attempt("Could not open the demonstration", () => get(`/api/demonstrations/${id}`));
  if (!demo) return;
  const changed = store.demo?.id !== demo.id;
  setDemo(demo, select ?? (changed ? defaultSelection(demo) : store.selectedStepId));
}

export async function refreshDemo(options) {
  if (store.demo) await openDemo(store.demo.id, options);
}

export function closeDemo(id) {
  if (store.demo?.id === id) setDemo(null, null);
}

function setDemo(demo, selectedId) {
  store.demo = demo;
  renderSteps();
  loadUndo();
  emit("demo", demo);
  select(demo?.steps.some((s) => s.id === selectedId) ? selectedId : defaultSelection(demo));
}

// The first pick step (what the training panel and the heat map are about), else the first step.
function defaultSelection(demo) {
  const steps = demo?.steps ?? [];
  return (steps.find((s) => s.action === "pick") ?? steps[0])?.id ?? null;
}

function select(id) {
  const changed = store.selectedStepId !== id;
  store.selectedStepId = id;
  for (const item of document.querySelectorAll("#steps li.step")) {
    const selected = Number(item.dataset.id) === id;
    item.classList.toggle("selected", selected);
    if (selected) item.setAttribute("aria-current", "true");
    else item.removeAttribute("aria-current");
  }
  if (changed) emit("selection", selectedStep());
}

function selectRelative(offset) {
  const steps = store.demo?.steps ?? [];
  if (!steps.length) return;
  const at = steps.findIndex((s) => s.id === store.selectedStepId);
  const next = at < 0 ? 0 : Math.max(0, Math.min(steps.length - 1, at + offset));
  select(steps[next].id);
  document.querySelector(`#steps li.step[data-id="${steps[next].id}"]`)?.scrollIntoView({ block: "nearest" });
}

// -- rendering --------------------------------------------------------------------------------

function renderSteps() {
  const demo = store.demo;
  $("#open-demo-name").textContent = demo ? `— ${demo.name}` : "(no demonstration open)";
  $("#open-demo-name").classList.toggle("muted", !demo);
  const list = $("#steps");
  if (!demo) {
    list.replaceChildren();
    return;
  }
  list.replaceChildren(...demo.steps.map(stepItem));
  if (!demo.steps.length) {
    list.append(el("li", { className: "muted", textContent: "No steps yet: jog the robot and record Move, Pick or Place." }));
  }
  emit("steps.rendered", demo);
}

function stepItem(step) {
  const last = step.position === store.demo.steps.length - 1;
  const item = el("li", { className: `step ${step.action}`, draggable: true, dataset: { id: step.id } },
    el("span", { className: "handle", textContent: "⋮⋮", title: "Drag to reorder", ariaHidden: "true" }),
    thumbnail(step),
    el("div", { className: "step-text" },
      el("strong", { className: "action", textContent: `${step.position + 1}. ${step.action}` }),
      el("span", { className: "pose muted", textContent: fmtVector(step.ee_position) }),
      step.action === "pick" && el("span", { className: "muted examples", textContent: plural(step.example_count, "extra example") }),
      step.wants_example && el("span", { className: "warn", textContent: "missed on replay: add an example" })),
    controllerSelect(step),
    el("div", { className: "step-buttons" },
      actionButton("replay-step", "▶ Replay", { args: [step], title: "Replay this step on its own" }),
      actionButton("rerecord", "Re-record", { args: [step], title: "Re-record this step at the robot's pose" }),
      step.action === "pick" && actionButton("add-example", "+ Example", { args: [step],
        title: "Add an example of this pick: the camera frame and pose of the robot now (jog above the object first)" }),
      moveButton(step, -1, step.position === 0),
      moveButton(step, 1, last),
      el("span", { className: "sep" }),
      actionButton("delete-step", "Delete", { className: "small danger", args: [step], title: "Delete this step" })));
  item.addEventListener("click", (event) => {
    if (!event.target.closest("button, select")) select(step.id);
  });
  installDrag(item, step);
  return item;
}

function thumbnail(step) {
  const img = el("img", { className: "thumb", alt: `step ${step.position + 1}`, title: "Click for a larger view" });
  if (step.thumbnail_url) img.src = withToken(step.thumbnail_url);
  img.addEventListener("click", (event) => {
    event.stopPropagation();
    select(step.id);
    showFrame(step);
  });
  return img;
}

async function loadControllers() {
  const list = await attempt("Could not load the controllers", () => get("/api/controllers"));
  if (!list) return;
  controllers = list;
  renderSteps();
  select(store.selectedStepId); // the same step again: its mark on the new items
}

// A larger view of the step's camera frame, with its parameters.
function showFrame(step) {
  if (!step.frame_url) return;
  const dialog = $("#frame-dialog");
  $("#frame-title").textContent = `${stepName(step)}: camera frame`;
  $("#frame-image").src = withToken(step.frame_url);
  $("#frame-details").textContent = `at ${fmtVector(step.ee_position)} m, gripper ${fmt(step.gripper_width * 1000, 1)} mm, ` +
    `replayed with ${controllerName(step)}`;
  dialog.showModal();
}

let defaults = {}; // the controller each action replays with by default (GET /api/controllers/defaults)
const controllerName = (step) => step.controller ?? `${defaults[step.action] ?? "the default"} (the default for a ${step.action})`;

async function loadDefaults() {
  const answer = await get("/api/controllers/defaults").catch(() => null);
  if (!answer) return;
  defaults = answer;
  for (const option of document.querySelectorAll("#steps select.controller option[value=default]")) {
    const action = option.closest("li.step")?.classList.contains("pick") ? "pick"
      : option.closest("li.step")?.classList.contains("place") ? "place" : "move";
    option.textContent = defaults[action] ? `default (${defaults[action]})` : "default";
  }
}

function controllerSelect(step) {
  const named = controllers.map((c) => ({ value: c.name, textContent: c.name, title: c.description }));
  if (step.controller && !controllers.some((c) => c.name === step.controller)) {
    named.push({ value: step.controller, textContent: step.controller }); // until the list is loaded
  }
  const select = el("select", { className: "controller", title: "Controller used to replay this step" },
    el("option", { value: "default",
      textContent: defaults[step.action] ? `default (${defaults[step.action]})` : "default" }),
    ...named.map((option) => el("option", option)));
  select.value = step.controller ?? "default";
  select.addEventListener("change", () => setController(step, select));
  return select;
}

function moveButton(step, direction, disabled) {
  const button = actionButton(direction < 0 ? "step-up" : "step-down", direction < 0 ? "↑" : "↓",
    { args: [step], title: `Move this step ${direction < 0 ? "up" : "down"}` });
  button.disabled = disabled;
  button.setAttribute("aria-label", `Move step ${step.position + 1} ${direction < 0 ? "up" : "down"}`);
  return button;
}

// -- drag and drop ----------------------------------------------------------------------------

let dragged = null; // the step being dragged

function installDrag(item, step) {
  item.addEventListener("dragstart", (event) => {
    dragged = step;
    event.dataTransfer.effectAllowed = "move";
    event.dataTransfer.setData("text/plain", String(step.id));
    item.classList.add("dragging");
  });
  item.addEventListener("dragend", () => {
    dragged = null;
    item.classList.remove("dragging");
    clearDropMarks();
  });
  item.addEventListener("dragover", (event) => {
    if (!dragged || dragged.id === step.id) return;
    event.preventDefault();
    event.dataTransfer.dropEffect = "move";
    clearDropMarks();
    item.classList.add(dropsBefore(item, event) ? "drop-before" : "drop-after");
  });
  item.addEventListener("dragleave", () => item.classList.remove("drop-before", "drop-after"));
  item.addEventListener("drop", (event) => {
    event.preventDefault();
    const moving = dragged;
    clearDropMarks();
    if (!moving || moving.id === step.id) return;
    // Dropped before or after this step: where that is once the dragged step has left its place.
    let position = step.position + (dropsBefore(item, event) ? 0 : 1);
    if (moving.position < position) position -= 1;
    if (position !== moving.position) moveStep(moving, position);
  });
}

function dropsBefore(item, event) {
  const box = item.getBoundingClientRect();
  return event.clientY < box.top + box.height / 2;
}

function clearDropMarks() {
  for (const item of document.querySelectorAll("#steps .drop-before, #steps .drop-after")) {
    item.classList.remove("drop-before", "drop-after");
  }
}

// -- step actions -----------------------------------------------------------------------------

// The step an action is about: the one whose button was pressed, else the selected one.
export function targetStep(step, { pick = false } = {}) {
  const target = step ?? selectedStep();
  if (!target) {
    say(store.demo ? "Select a step first (click it, or , and .)." : "Open a demonstration first.", "error");
    return null;
  }
  if (pick && target.action !== "pick") {
    say(`${stepName(target)} is not a pick step: select a pick step.`, "error");
    return null;
  }
  return target;
}

async function record(action) {
  if (!store.demo) {
    say("Open or create a demonstration first.", "error");
    return;
  }
  const step = await attempt(`Could not record a ${action} step`, () =>
    post(`/api/demonstrations/${store.demo.id}/steps`, { action }));
  if (!step) return;
  let note = `Recorded step ${step.position + 1}: ${action}.`;
  if (step.gripper?.error) say(`The ${action} step is recorded but the gripper failed: ${step.gripper.error}`, "error");
  else if (action === "pick") note += step.gripper?.holding_object ? ` Holding ${step.gripper.holding_object}.` : " The gripper holds nothing.";
  say(note);
  if (store.demo?.id === step.demonstration_id && step.position === store.demo.steps.length) {
    setDemo({ ...store.demo, steps: [...store.demo.steps, step] }, step.id); // appended: no need to reload
  } else {
    await refreshDemo({ select: step.id });
  }
  if (step.training_run_id) emit("training.started", { id: step.training_run_id, step_id: step.id });
}

export async function addExample(given) {
  const step = targetStep(given, { pick: true });
  if (!step) return;
  const running = store.activeTraining(step.id);
  if (running) {
    const done = running.total ? ` (${Math.floor(100 * running.iteration / running.total)} % done)` : "";
    if (await choose(`${stepName(step)} is still training`,
      `Adding an example stops its training${done} and starts it again with the new example.`,
      [{ value: "add", label: "Add the example and restart training" }]) !== "add") return;
  }
  const example = await attempt(`Could not add an example to ${stepName(step)}`, () =>
    post(`${stepsUrl(step)}/examples`));
  if (!example) return;
  say(`Added an example to ${stepName(step)}` + (example.training_run_id ? ": its model retrains." : "."));
  if (store.demo?.id === step.demonstration_id) await refreshDemo();
  if (example.training_run_id) emit("training.started", { id: example.training_run_id, step_id: step.id });
}

// The steps that depend on `step`: a pick learns the object's look from the camera frame of the
// step before it (its hover) and repeats the demonstrated motion from that pose to its grasp.
export function dependents(step) {
  if (step.demonstration_id !== store.demo?.id) return [];
  const next = store.demo.steps.find((s) => s.position === step.position + 1);
  return next?.action === "pick" ? [next] : [];
}

async function robotPosition() {
  const state = await get("/api/robot/state").catch(() => null);
  return state?.ee_pose.position ?? null;
}

const latestRun = async (step) =>
  (await get(`/api/training-runs?step_id=${step.id}&limit=1`).catch(() => null))?.items?.[0] ?? null;

async function rerecord(given) {
  const step = targetStep(given);
  if (!step) return;
  const [pick] = dependents(step);
  let retrain = false;
  let before = null; // the pick's latest training run before the re-recording
  if (pick) {
    const now = await robotPosition();
    const moved = now ? Math.hypot(...now.map((v, i) => v - step.ee_position[i])) : null;
    const by = moved != null ? ` Re-recording it here moves it by ${fmt(moved * 100, 1)} cm.` : "";
    const choice = await choose(`Step ${step.position + 1} is the hover of step ${pick.position + 1}`,
      `${stepName(pick)} depends on this step: it learned the object's look from this step's camera frame, ` +
      `and comes down from this pose to its grasp the way it was shown.${by} After re-recording, step ` +
      `${pick.position + 1} must be retrained from the new frame, and re-recorded too if its grasp should change.`,
      [{ value: "retrain", label: `Re-record and retrain step ${pick.position + 1}` },
        { value: "only", label: "Re-record only", className: "secondary" }]);
    if (!choice) return;
    retrain = choice === "retrain";
    before = await latestRun(pick);
  }
  const updated = await attempt(`Could not re-record ${stepName(step)}`, () => post(`${stepsUrl(step)}/rerecord`));
  if (!updated) return;
  say(`Re-recorded ${stepName(step)} at ${fmtVector(updated.ee_position)}.`);
  await refreshDemo();
  if (!pick) return;
  // The server retrains a pick whose hover changed by itself when it trains automatically.
  const latest = await latestRun(pick);
  let training = ["queued", "running"].includes(latest?.status) && latest.id > (before?.id ?? 0);
  if (retrain && !training) {
    const run = await attempt(`Could not retrain ${stepName(pick)}`, () => post(`${stepsUrl(pick)}/train`, {}));
    if (run) emit("training.started", { id: run.id, step_id: pick.id });
    training = Boolean(run);
  }
  if (training) {
    say(`${stepName(pick)} retrains from the new hover frame. If its grasp should change too, jog there and re-record it (C).`);
  } else {
    say(`${stepName(pick)} still learns from the old hover frame: retrain it (T) before replaying.`, "error");
  }
}

async function moveStep(step, position) {
  // A move button pressed from the keyboard keeps the focus (on the step's new button).
  const focused = document.activeElement?.closest?.("#steps button[data-action^='step-']")?.dataset.action;
  const demo = await attempt(`Could not move ${stepName(step)}`, () =>
    post(`${stepsUrl(step)}/move`, { position }));
  if (!demo) return;
  setDemo(demo, step.id);
  if (focused) document.querySelector(`#steps li.step[data-id="${step.id}"] button[data-action=${focused}]`)?.focus();
}

function moveBy(given, offset) {
  const step = targetStep(given);
  if (!step) return;
  const position = step.position + offset;
  if (position < 0 || position >= store.demo.steps.length) return;
  return moveStep(step, position);
}

async function setController(step, select) {
  const controller = select.value === "default" ? null : select.value;
  const updated = await attempt(`Could not change step ${step.position + 1}'s controller`, () =>
    patch(stepsUrl(step), { controller }));
  if (!updated) {
    select.value = step.controller ?? "default";
    return;
  }
  step.controller = updated.controller;
  say(`Step ${step.position + 1} replays with ${updated.controller ?? "its action's default"}.`);
}

async function deleteStep(given) {
  const step = targetStep(given);
  if (!step) return;
  const [pick] = dependents(step);
  const warning = pick ? ` ${stepName(pick)} uses it as its hover: it would learn from the step before instead.` : "";
  const extra = step.action === "pick" && step.example_count ? ` Its ${plural(step.example_count, "extra example")} go too.` : "";
  if (await choose(`Delete step ${step.position + 1}?`, `Delete ${stepName(step)}?${extra}${warning}`,
    [{ value: "delete", label: `Delete step ${step.position + 1}`, className: "danger" }]) !== "delete") return;
  const done = await attempt(`Could not delete step ${step.position + 1}`, () => del(stepsUrl(step)));
  if (done === undefined) return;
  await refreshDemo();
}

// -- undo (kept by the server: it survives a reload) ------------------------------------------

let undoFor = null; // the demonstration whose undo history is shown

async function loadUndo() {
  const demo = store.demo;
  const button = $("#undo-button");
  undoFor = demo?.id ?? null;
  if (!demo) {
    button.disabled = true;
    return;
  }
  const history = await get(`/api/demonstrations/${demo.id}/undo`).catch(() => null);
  if (undoFor !== demo.id) return;
  const last = history?.items?.[0];
  button.disabled = !last;
  button.dataset.title = last ? `Undo: ${last.label}` : "Nothing to undo";
  button.title = `${button.dataset.title} (U)`;
  button.dataset.count = String(history?.items?.length ?? 0);
}

async function undoLast() {
  if (!store.demo) {
    say("Open a demonstration first.", "error");
    return;
  }
  const id = store.demo.id;
  const answer = await attempt("Could not undo", () => post(`/api/demonstrations/${id}/undo`));
  if (!answer) return;
  say(`Undone: ${answer.undone.label}.` + (answer.remaining ? "" : " Nothing more to undo."));
  if (store.demo?.id === id) setDemo(answer.demonstration, store.selectedStepId);
}

export function installSteps() {
  register({
    "record-move": () => record("move"),
    "record-pick": () => record("pick"),
    "record-place": () => record("place"),
    "select-previous": () => selectRelative(-1),
    "select-next": () => selectRelative(1),
    "step-up": (step) => moveBy(step, -1),
    "step-down": (step) => moveBy(step, 1),
    rerecord,
    "add-example": addExample,
    "delete-step": deleteStep,
    undo: undoLast,
  });
  on("token", () => {
    refreshDemo(); // the thumbnails' URLs carry the token
    if (!controllers.length) loadControllers();
    loadDefaults();
  });
  loadControllers();
  loadDefaults();
  $("#frame-dialog").addEventListener("click", (event) => {
    if (event.target === $("#frame-dialog")) $("#frame-dialog").close();
  });
}
