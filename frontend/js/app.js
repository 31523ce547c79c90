// The operator's page: demonstrations, live camera and state, jog, recording, replay, e-stop.
import { ApiError, del, get, patch, post } from "./api.js";
import { connectEvents } from "./events.js";
import { addTooltips, installShortcuts, renderHelp } from "./shortcuts.js";

const $ = (selector) => document.querySelector(selector);
const CONTROLLERS = ["default", "joint", "cartesian", "smart_grasp"];
const YAW_STEP = 0.1; // radians per jog
const STALE_AFTER_MS = 2000; // no robot state for this long: not live

const ui = {
  demos: [],
  demo: null, // the open demonstration, with its steps
  robot: null, // the last robot state
  robotAt: 0, // when it arrived (performance.now())
  socketLive: false,
  run: null, // the replay shown
  estop: false,
  jogging: false,
  pendingJog: null, // [axis, sign] pressed while a jog ran
};

// -- messages -----------------------------------------------------------------------------------

function say(text, kind = "info") {
  const box = $("#messages");
  const item = document.createElement("div");
  item.className = `message ${kind}`;
  item.dataset.testid = `message-${kind}`;
  const span = document.createElement("span");
  span.textContent = text;
  const close = document.createElement("button");
  close.className = "close";
  close.textContent = "×";
  close.title = "Dismiss";
  close.addEventListener("click", () => item.remove());
  item.append(span, close);
  box.prepend(item);
  while (box.children.length > 4) box.lastElementChild.remove();
  if (kind !== "error") setTimeout(() => item.remove(), 5000);
}

function report(error, what) {
  if (error instanceof ApiError) {
    const status = error.status ? ` (${error.status})` : "";
    say(`${what}: ${error.message}${status}`, "error");
  } else {
    say(`${what}: ${error}`, "error");
    console.warn(error);
  }
}

async function attempt(what, fn) {
  try {
    return await fn();
  } catch (error) {
    report(error, what);
    return undefined;
  }
}

// -- demonstrations -----------------------------------------------------------------------------

async function loadDemos() {
  const page = await attempt("Could not list the demonstrations", () => get("/api/demonstrations?limit=200"));
  if (!page) return;
  ui.demos = page.items;
  renderDemos();
}

function renderDemos() {
  const list = $("#demos");
  list.replaceChildren(...ui.demos.map((demo) => {
    const item = document.createElement("li");
    item.dataset.id = demo.id;
    if (ui.demo?.id === demo.id) item.classList.add("open");
    const open = document.createElement("button");
    open.className = "link";
    open.textContent = demo.name;
    open.title = "Open";
    open.addEventListener("click", () => openDemo(demo.id));
    const count = document.createElement("span");
    count.className = "muted";
    count.textContent = `${demo.step_count} step${demo.step_count === 1 ? "" : "s"}`;
    const rename = document.createElement("button");
    rename.className = "small secondary";
    rename.textContent = "Rename";
    rename.addEventListener("click", () => renameDemo(demo));
    const remove = document.createElement("button");
    remove.className = "small danger";
    remove.textContent = "Delete";
    remove.addEventListener("click", () => deleteDemo(demo));
    item.append(open, count, rename, remove);
    return item;
  }));
  if (!ui.demos.length) {
    const empty = document.createElement("li");
    empty.className = "muted";
    empty.textContent = "None yet: create one above.";
    list.append(empty);
  }
}

async function createDemo(name) {
  const demo = await attempt("Could not create the demonstration", () => post("/api/demonstrations", { name }));
  if (!demo) return;
  say(`Created “${demo.name}”.`);
  await loadDemos();
  await openDemo(demo.id);
}

async function openDemo(id) {
  const demo = await attempt("Could not open the demonstration", () => get(`/api/demonstrations/${id}`));
  if (!demo) return;
  ui.demo = demo;
  renderDemo();
  renderDemos();
}

async function refreshDemo() {
  if (!ui.demo) return;
  await openDemo(ui.demo.id);
  const summary = ui.demos.find((d) => d.id === ui.demo?.id);
  if (summary && ui.demo) {
    summary.step_count = ui.demo.steps.length;
    renderDemos();
  }
}

async function renameDemo(demo) {
  const name = prompt("New name", demo.name);
  if (!name || name === demo.name) return;
  const done = await attempt("Could not rename", () => patch(`/api/demonstrations/${demo.id}`, { name }));
  if (!done) return;
  await loadDemos();
  if (ui.demo?.id === demo.id) await refreshDemo();
}

async function deleteDemo(demo) {
  if (!confirm(`Delete “${demo.name}” and its ${demo.step_count} steps?`)) return;
  const done = await attempt("Could not delete", () => del(`/api/demonstrations/${demo.id}`));
  if (done === undefined) return;
  if (ui.demo?.id === demo.id) {
    ui.demo = null;
    renderDemo();
  }
  say(`Deleted “${demo.name}”.`);
  await loadDemos();
}

const fmt = (value, digits = 3) => Number(value).toFixed(digits);
const fmtVector = (v) => `(${v.map((x) => fmt(x)).join(", ")})`;

function renderDemo() {
  const demo = ui.demo;
  $("#open-demo-name").textContent = demo ? `— ${demo.name}` : "(no demonstration open)";
  $("#open-demo-name").classList.toggle("muted", !demo);
  const list = $("#steps");
  if (!demo) {
    list.replaceChildren();
    return;
  }
  list.replaceChildren(...demo.steps.map((step) => {
    const item = document.createElement("li");
    item.className = `step ${step.action}`;
    item.dataset.id = step.id;
    const thumb = document.createElement("img");
    thumb.className = "thumb";
    thumb.alt = `step ${step.position + 1}`;
    if (step.thumbnail_url) thumb.src = step.thumbnail_url;
    const text = document.createElement("div");
    text.className = "step-text";
    const action = document.createElement("strong");
    action.className = "action";
    action.textContent = `${step.position + 1}. ${step.action}`;
    const where = document.createElement("span");
    where.className = "pose muted";
    where.textContent = fmtVector(step.ee_position);
    text.append(action, where);
    if (step.wants_example) {
      const wants = document.createElement("span");
      wants.className = "warn";
      wants.textContent = "missed on replay: add an example";
      text.append(wants);
    }
    const select = document.createElement("select");
    select.className = "controller";
    select.title = "Controller used to replay this step";
    for (const name of CONTROLLERS) {
      const option = document.createElement("option");
      option.value = name;
      option.textContent = name;
      select.append(option);
    }
    select.value = step.controller ?? "default";
    select.addEventListener("change", () => setController(step, select));
    const remove = document.createElement("button");
    remove.className = "small danger";
    remove.textContent = "Delete";
    remove.title = "Delete this step";
    remove.addEventListener("click", () => deleteStep(step));
    item.append(thumb, text, select, remove);
    return item;
  }));
  if (!demo.steps.length) {
    const empty = document.createElement("li");
    empty.className = "muted";
    empty.textContent = "No steps yet: jog the robot and record Move, Pick or Place.";
    list.append(empty);
  }
}

async function setController(step, select) {
  const controller = select.value === "default" ? null : select.value;
  const updated = await attempt(`Could not change step ${step.position + 1}'s controller`, () =>
    patch(`/api/demonstrations/${step.demonstration_id}/steps/${step.id}`, { controller }));
  if (!updated) {
    select.value = step.controller ?? "default";
    return;
  }
  step.controller = updated.controller;
  say(`Step ${step.position + 1} replays with ${updated.controller ?? "its action's default"}.`);
}

async function deleteStep(step) {
  const done = await attempt(`Could not delete step ${step.position + 1}`, () =>
    del(`/api/demonstrations/${step.demonstration_id}/steps/${step.id}`));
  if (done === undefined) return;
  await refreshDemo();
}

async function record(action) {
  if (!ui.demo) {
    say("Open or create a demonstration first.", "error");
    return;
  }
  const step = await attempt(`Could not record a ${action} step`, () =>
    post(`/api/demonstrations/${ui.demo.id}/steps`, { action }));
  if (!step) return;
  let note = `Recorded step ${step.position + 1}: ${action}.`;
  if (step.gripper?.error) say(`The ${action} step is recorded but the gripper failed: ${step.gripper.error}`, "error");
  else if (action === "pick") note += step.gripper?.holding_object ? ` Holding ${step.gripper.holding_object}.` : " The gripper holds nothing.";
  say(note);
  await refreshDemo();
}

// -- robot: state, jog, gripper, e-stop ---------------------------------------------------------

function renderRobot() {
  const state = ui.robot;
  const live = ui.socketLive && state && performance.now() - ui.robotAt < STALE_AFTER_MS;
  $("#robot-state").classList.toggle("stale", !live);
  const badge = $("#live");
  badge.classList.toggle("off", !live);
  if (live) badge.textContent = "live";
  else if (!ui.socketLive) badge.textContent = ui.retryIn ? `not live — reconnecting (${ui.retryIn} s)` : "not live";
  else badge.textContent = "not live — no state";
  if (!state) return;
  $("#ee").textContent = fmtVector(state.ee_pose.position);
  $("#yaw").textContent = `${fmt(state.ee_pose.rpy[2] * 180 / Math.PI, 1)}°`;
  $("#gripper").textContent = `${fmt(state.gripper_width * 1000, 1)} mm`;
  $("#holding").textContent = state.holding_object ?? "nothing";
  $("#moving").textContent = state.moving ? "yes" : "no";
}

function setRobot(state) {
  ui.robot = state;
  ui.robotAt = performance.now();
  renderRobot();
}

function jogStep() {
  return Number($("#jog-step").value);
}

function changeStep(direction) {
  const select = $("#jog-step");
  select.selectedIndex = Math.max(0, Math.min(select.options.length - 1, select.selectedIndex + direction));
  say(`Jog step: ${select.options[select.selectedIndex].textContent}.`);
}

async function jog(axis, sign) {
  if (ui.jogging) { // one jog at a time: the newest press waits for the running one (repeats of a held key collapse)
    ui.pendingJog = [axis, sign];
    return;
  }
  const body = axis === "yaw" ? { dyaw: sign * YAW_STEP } : { [`d${axis}`]: sign * jogStep() };
  ui.jogging = true;
  try {
    const motion = await post("/api/robot/jog", body);
    if (motion.state) setRobot(motion.state);
    if (motion.status !== "completed" && motion.error) say(`Jog ${motion.status}: ${motion.error}`, "error");
  } catch (error) {
    report(error, "Could not jog");
  } finally {
    ui.jogging = false;
    const next = ui.pendingJog;
    ui.pendingJog = null;
    if (next) jog(...next);
  }
}

async function toggleGripper() {
  let state = ui.robot;
  if (!state) state = await attempt("Could not read the robot", () => get("/api/robot/state"));
  if (!state) return;
  const action = state.gripper_width > 0.04 ? "close" : "open";
  const motion = await attempt(`Could not ${action} the gripper`, () => post("/api/robot/gripper", { action }));
  if (motion?.state) setRobot(motion.state);
}

function renderEstop() {
  $("#estop-banner").hidden = !ui.estop;
  $("#estop-clear").hidden = !ui.estop;
  document.body.classList.toggle("estopped", ui.estop);
}

async function estop() {
  const answer = await attempt("Could not engage the emergency stop", () => post("/api/robot/estop"));
  if (!answer) return;
  ui.estop = true;
  renderEstop();
  setRobot(answer.state);
  say("Emergency stop engaged.", "error");
}

async function clearEstop() {
  const answer = await attempt("Could not clear the emergency stop", () => post("/api/robot/estop/clear"));
  if (!answer) return;
  ui.estop = false;
  renderEstop();
  say("Emergency stop cleared.");
}

// -- replay -------------------------------------------------------------------------------------

const FINISHED = (status) => !["running", "paused", "pending"].includes(status);

async function replay() {
  if (!ui.demo) {
    say("Open a demonstration to replay it.", "error");
    return;
  }
  const run = await attempt("Could not start the replay", () =>
    post(`/api/demonstrations/${ui.demo.id}/replay`, {}));
  if (!run) return;
  ui.run = run;
  renderReplay();
  followRun(run.id);
}

async function followRun(id) {
  while (ui.run?.id === id && !FINISHED(ui.run.status)) {
    await new Promise((resolve) => setTimeout(resolve, ui.socketLive ? 1000 : 300));
    await fetchRun(id);
  }
}

async function fetchRun(id) {
  try {
    const run = await get(`/api/replays/${id}`);
    if (ui.run?.id !== id) return;
    ui.run = run;
    renderReplay();
    if (FINISHED(run.status) && ui.announced !== run.id) {
      ui.announced = run.id;
      say(`Replay ${run.id} ${run.status}.`, run.status === "succeeded" ? "info" : "error");
      refreshDemo(); // wants_example flags may have changed
    }
  } catch (error) {
    if (!(error instanceof ApiError) || error.status !== 0) report(error, "Could not read the replay");
  }
}

async function stopReplay() {
  const run = ui.run;
  if (!run || FINISHED(run.status)) {
    // nothing of ours runs: halt whatever motion there is
    await attempt("Could not stop the robot", () => post("/api/robot/stop"));
    return;
  }
  const stopped = await attempt("Could not stop the replay", () => post(`/api/replays/${run.id}/stop`));
  if (stopped) {
    ui.run = stopped;
    renderReplay();
  }
}

function renderReplay() {
  const run = ui.run;
  const box = $("#replay");
  if (!run) return;
  box.replaceChildren();
  const head = document.createElement("p");
  head.className = `run-status ${run.status}`;
  head.dataset.testid = "run-status";
  const total = run.step_indices?.length ?? run.total ?? 0;
  head.textContent = `Run ${run.id}: ${run.status} — ${run.results.length} of ${total} steps` +
    (run.current_index != null && !FINISHED(run.status) ? `, now step ${run.current_index + 1}` : "");
  const progress = document.createElement("progress");
  progress.max = total || 1;
  progress.value = run.results.length;
  box.append(head, progress);
  if (run.error) {
    const error = document.createElement("p");
    error.className = "error-text";
    error.textContent = run.error;
    box.append(error);
  }
  const table = document.createElement("table");
  table.className = "results";
  table.innerHTML = "<thead><tr><th>step</th><th>action</th><th>controller</th><th>outcome</th><th>time</th><th></th></tr></thead>";
  const body = document.createElement("tbody");
  for (const result of run.results) {
    const row = document.createElement("tr");
    row.className = `outcome-${result.outcome}`;
    const note = result.wants_example ? "missed: add a demonstration (example) of this pick"
      : (result.error ?? (result.holding_object ? `holding ${result.holding_object}` : ""));
    for (const value of [result.index + 1, result.action, result.controller, result.outcome,
      `${fmt(result.duration, 1)} s`, note]) {
      const cell = document.createElement("td");
      cell.textContent = value;
      row.append(cell);
    }
    body.append(row);
  }
  table.append(body);
  box.append(table);
}

// -- live events --------------------------------------------------------------------------------

function onEvent(message) {
  const { type, data } = message;
  if (type === "robot_state") setRobot(data);
  else if ((type === "replay_progress" || type === "step_result") && ui.run?.id === data.run_id) {
    if (type === "replay_progress") {
      ui.run = { ...ui.run, status: data.status, current_index: data.current_step, error: data.error };
      renderReplay();
    }
    fetchRun(data.run_id);
  }
}

function onStatus(live, retryIn) {
  ui.socketLive = live;
  ui.retryIn = retryIn;
  renderRobot();
}

// -- wiring -------------------------------------------------------------------------------------

const ACTIONS = {
  "record-move": () => record("move"),
  "record-pick": () => record("pick"),
  "record-place": () => record("place"),
  "jog-x+": () => jog("x", 1),
  "jog-x-": () => jog("x", -1),
  "jog-y+": () => jog("y", 1),
  "jog-y-": () => jog("y", -1),
  "jog-z+": () => jog("z", 1),
  "jog-z-": () => jog("z", -1),
  "jog-yaw+": () => jog("yaw", 1),
  "jog-yaw-": () => jog("yaw", -1),
  gripper: toggleGripper,
  "step-larger": () => changeStep(1),
  "step-smaller": () => changeStep(-1),
  replay,
  stop: stopReplay,
  estop,
  "estop-clear": clearEstop,
  "new-demo": () => $("#new-demo-name").focus(),
  help: () => { $("#help").hidden = !$("#help").hidden; },
};

function run(action) {
  const fn = ACTIONS[action];
  if (fn) fn();
}

function start() {
  for (const button of document.querySelectorAll("button[data-action]")) {
    if (button.form) continue; // the form's submit handler does it
    button.addEventListener("click", () => run(button.dataset.action));
  }
  $("#new-demo").addEventListener("submit", (event) => {
    event.preventDefault();
    const input = $("#new-demo-name");
    const name = input.value.trim();
    if (!name) return;
    input.value = "";
    input.blur(); // back to the shortcuts
    createDemo(name);
  });
  $("#help").addEventListener("click", (event) => {
    if (event.target === $("#help")) $("#help").hidden = true;
  });
  const camera = $("#camera");
  camera.addEventListener("error", () => {
    // the stream ended (server restart, renderer stall): try again shortly
    setTimeout(() => { camera.src = `/api/camera/stream?t=${Date.now()}`; }, 2000);
  });
  renderHelp($("#help-table tbody"));
  addTooltips();
  installShortcuts(run);
  connectEvents({ onMessage: onEvent, onStatus });
  setInterval(renderRobot, 500); // the badge turns "not live" when state stops coming
  get("/api/robot/state").then(setRobot, (error) => report(error, "Could not read the robot"));
  loadDemos();
  document.body.dataset.ready = "true";
}

start();
