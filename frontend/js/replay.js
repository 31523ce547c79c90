// Replays: the whole demonstration or one step, pause / resume, stop; the run's progress and
// per-step outcomes (a button adds an example to a pick that missed its object), the program
// pointer on the step list (the running step, and what a pick's controller is doing), and the
// open demonstration's replay history (kept by the server, so it survives a reload).
import { register } from "./actions.js";
import { ApiError, get, post } from "./api.js";
import { $, actionButton, el, fmt } from "./dom.js";
import { attempt, operatorText, report, say } from "./messages.js";
import { cancelJogs } from "./robot.js";
import { refreshDemo, targetStep } from "./steps.js";
import { emit, on, store } from "./store.js";

const FINISHED = (status) => !["running", "paused", "pending"].includes(status);
const HISTORY = 20; // runs of the open demonstration listed

let shown = null; // the replay run shown
let announced = null; // the id of the last run whose end was announced
let phase = null; // {index, text}: what the running step's controller does, from its events

// The list's number of a step (1, 2, ...) by its place in the demonstration.
const number = (index) => index + 1;

async function start(what, path) {
  const speed = Number($("#replay-speed").value);
  const run = await attempt(`Could not start ${what}`, () => post(path, { speed }));
  if (!run) return;
  phase = null;
  show(run);
  follow(run.id);
}

function replay() {
  if (!store.demo) {
    say("Open a demonstration to replay it.", "error");
    return;
  }
  return start("the replay", `/api/demonstrations/${store.demo.id}/replay`);
}

function replayStep(given) {
  const step = targetStep(given);
  if (step) return start(`a replay of step ${number(step.position)}`, `/api/demonstrations/${step.demonstration_id}/steps/${step.id}/replay`);
}

// Follows the run until it ends (a backstop: the events WebSocket usually says first).
async function follow(id) {
  while (shown?.id === id && !FINISHED(shown.status)) {
    await new Promise((resolve) => setTimeout(resolve, store.socketLive ? 1000 : 300));
    await fetchRun(id);
  }
}

async function fetchRun(id) {
  try {
    const run = await get(`/api/replays/${id}`);
    if (shown?.id === id) show(run);
  } catch (error) {
    if (!(error instanceof ApiError) || error.status !== 0) report(error, "Could not read the replay");
  }
}

function setActive(active) {
  if (store.replayActive === active) return;
  store.replayActive = active;
  emit("replay.active", active);
}

function show(run) {
  shown = run;
  setActive(!FINISHED(run.status) && run.status !== "paused");
  renderReplay();
  renderPointer();
  if (FINISHED(run.status) && announced !== run.id) {
    announced = run.id;
    const failed = run.results.find((r) => r.outcome !== "succeeded");
    const why = failed ? `: step ${number(failed.index)} (${failed.action}) ${failed.outcome}` : "";
    say(`Replay ${run.id} ${run.status}${why}.`, run.status === "succeeded" ? "info" : "error");
    refreshDemo(); // wants_example flags may have changed
    loadHistory();
  }
}

async function control(verb) {
  const run = await attempt(`Could not ${verb} the replay`, () => post(`/api/replays/${shown.id}/${verb}`));
  if (run) show(run);
}

function pauseOrResume() {
  if (!shown || FINISHED(shown.status)) {
    say("No replay is running.", "error");
    return;
  }
  return control(shown.status === "paused" ? "resume" : "pause");
}

async function stop() {
  cancelJogs();
  if (!shown || FINISHED(shown.status)) {
    // nothing of ours runs: halt whatever motion there is
    await attempt("Could not stop the robot", () => post("/api/robot/stop"));
    return;
  }
  return control("stop");
}

// -- the run shown ----------------------------------------------------------------------------

function renderReplay() {
  const run = shown;
  const pause = $("#pause-button");
  const paused = run?.status === "paused";
  pause.textContent = paused ? "Resume" : "Pause";
  pause.classList.toggle("go", paused);
  pause.classList.toggle("secondary", !paused);
  if (!run) {
    $("#replay").replaceChildren(el("p", { className: "muted", textContent: "No replay yet." }));
    return;
  }
  const total = run.step_indices?.length ?? 0;
  const only = total === 1 ? ` (step ${number(run.step_indices[0])} only)` : "";
  const now = run.current_index != null && !FINISHED(run.status) ? `, now step ${number(run.current_index)}` : "";
  const head = el("p", { className: `run-status ${run.status}`, dataset: { testid: "run-status" },
    textContent: `Run ${run.id}${only}: ${run.status} — ${run.results.length} of ${total} steps${now}` });
  const progress = el("progress", { max: total || 1, value: run.results.length });
  const body = el("tbody", {}, ...run.results.map((result) => resultRow(run, result)));
  const table = el("table", { className: "results" }, el("thead", {}, el("tr", {},
    ...["step", "action", "controller", "outcome", "time", ""].map((name) => el("th", { textContent: name })))), body);
  const children = [head, progress];
  if (phase && !FINISHED(run.status)) children.push(el("p", { className: "muted phase", dataset: { testid: "run-phase" }, textContent: `Step ${number(phase.index)}: ${phase.text}` }));
  if (run.error) children.push(el("p", { className: "error-text", textContent: operatorText(run.error) }));
  children.push(table);
  $("#replay").replaceChildren(...children);
}

function resultRow(run, result) {
  const note = el("td");
  const outOfView = /not in view/i.test(result.error ?? "");
  if ((result.wants_example || outOfView) && result.step_id != null) {
    note.className = "wants-example";
    const text = outOfView ? "the object was not visible from the hover pose: move it into view, or jog above it, then "
      : "missed, add a demonstration: jog above the object, then ";
    note.append(el("span", { className: "warn", textContent: text }),
      actionButton("add-example", "+ Example", { className: "small",
        args: [{ id: result.step_id, demonstration_id: run.demonstration_id, position: result.index, action: "pick" }],
        title: `Add an example of step ${number(result.index)} (the robot's pose and camera frame now)` }));
  } else {
    note.textContent = result.error ? operatorText(result.error) : result.holding_object ? `holding ${result.holding_object}` : "";
  }
  return el("tr", { className: `outcome-${result.outcome}`, dataset: { stepId: result.step_id ?? "" } },
    ...[number(result.index), result.action, result.controller, result.outcome, `${fmt(result.duration, 1)} s`]
      .map((value) => el("td", { textContent: value })), note);
}

// The program pointer: the running step is marked in the step list.
function renderPointer() {
  const running = shown && !FINISHED(shown.status) && shown.demonstration_id === store.demo?.id ? shown.current_index : null;
  for (const item of document.querySelectorAll("#steps li.step")) {
    const step = store.demo?.steps.find((s) => s.id === Number(item.dataset.id));
    const here = running != null && step?.position === running;
    item.classList.toggle("running", here);
    item.querySelector(".pointer")?.remove();
    if (here) {
      const text = phase?.index === running ? phase.text : shown.status === "paused" ? "paused here" : "running";
      item.querySelector(".step-text")?.append(el("span", { className: "pointer", dataset: { testid: "step-pointer" }, textContent: `▶ ${text}` }));
    }
  }
}

// What a pick's Smart grasp controller does, from its events (Q of the best grasp, how far the
// object is from the centre of the image).
function onController(data) {
  if (shown?.id !== data.run_id) return;
  let text = null;
  if (data.type === "smart_grasp") {
    const far = Math.hypot(data.x ?? 0, data.y ?? 0);
    text = data.q < 0.3 ? "searching for the object" : far > 8 ? "centring over the object" : "aligning the gripper";
  } else if (data.phase) {
    text = data.phase;
  }
  if (!text) return;
  phase = { index: data.index, text };
  renderPointer();
  renderReplay();
}

function onProgress(data) {
  if (shown?.id !== data.run_id) return;
  if (phase && phase.index !== data.current_step) phase = null;
  shown = { ...shown, status: data.status, current_index: data.current_step, error: data.error };
  setActive(!FINISHED(data.status) && data.status !== "paused");
  renderReplay();
  renderPointer();
  fetchRun(data.run_id);
}

// -- the open demonstration's replays ---------------------------------------------------------

// Another demonstration opened: its own last run is shown (a run of one that is closed or
// deleted is not), and its history.
async function onDemo(demo) {
  if (shown && shown.demonstration_id !== demo?.id) {
    shown = null;
    phase = null;
    renderReplay();
  }
  renderPointer();
  if (!demo) {
    $("#replay-history").replaceChildren();
    return;
  }
  if (!shown) {
    const page = await attempt("Could not read the replays", () => get(`/api/replays?demonstration_id=${demo.id}&limit=1`));
    const [last] = page?.items ?? [];
    if (last && store.demo?.id === demo.id && !shown) {
      announced = FINISHED(last.status) ? last.id : announced;
      show(last);
      if (!FINISHED(last.status)) follow(last.id);
    }
  }
  loadHistory();
}

let historyFor = null;
async function loadHistory() {
  const demo = store.demo;
  if (!demo) return;
  historyFor = demo.id;
  const page = await attempt("Could not read the replay history",
    () => get(`/api/replays?demonstration_id=${demo.id}&limit=${HISTORY}`));
  if (!page || historyFor !== demo.id || store.demo?.id !== demo.id) return;
  renderHistory(page.items.filter((run) => FINISHED(run.status)), page.total);
}

const seconds = (run) => (run.finished_at ? (Date.parse(run.finished_at) - Date.parse(run.created_at)) / 1000 : null);

function renderHistory(runs, total) {
  const box = $("#replay-history");
  if (!runs.length) {
    box.replaceChildren(el("p", { className: "muted", textContent: "No replays of this demonstration yet." }));
    return;
  }
  const whole = runs.filter((run) => run.step_indices.length === store.demo.steps.length);
  const won = whole.filter((run) => run.status === "succeeded");
  const cycles = won.map(seconds).filter((s) => s != null).sort((a, b) => a - b);
  const median = cycles.length ? cycles[Math.floor(cycles.length / 2)] : null;
  const stats = whole.length
    ? `${won.length} of ${whole.length} full replays succeeded` + (median != null ? `; cycle time ${fmt(median, 1)} s (median)` : "")
    : "No full replay yet.";
  const more = total > runs.length ? ` (last ${runs.length} of ${total})` : "";
  box.replaceChildren(el("p", { className: "history-stats", dataset: { testid: "replay-stats" }, textContent: stats + more }),
    el("ol", { className: "history" }, ...runs.map((run) => el("li", { dataset: { runId: run.id } },
      el("span", { className: `run-status ${run.status}`, textContent: `Run ${run.id}: ${run.status}` }),
      el("span", { className: "outcomes" }, ...run.results.map((r) => el("span", {
        className: `dot outcome-${r.outcome}`, title: `step ${number(r.index)} (${r.action}): ${r.outcome}`,
        textContent: number(r.index) }))),
      el("span", { className: "muted", textContent: seconds(run) != null ? `${fmt(seconds(run), 1)} s` : "" })))));
}

export function installReplay() {
  register({ replay, "replay-step": replayStep, pause: pauseOrResume, stop });
  on("replay_progress", onProgress);
  on("step_result", (data) => { if (shown?.id === data.run_id) fetchRun(data.run_id); });
  on("controller", onController);
  on("demo", onDemo);
  on("steps.rendered", renderPointer);
}
