// Replays: the whole demonstration or one step, pause / resume, stop; the run's progress and
// per-step outcomes, with a button to add an example to a pick that missed its object.
import { register } from "./actions.js";
import { ApiError, get, post } from "./api.js";
import { $, actionButton, el, fmt } from "./dom.js";
import { attempt, report, say } from "./messages.js";
import { refreshDemo, targetStep } from "./steps.js";
import { on, store } from "./store.js";

const FINISHED = (status) => !["running", "paused", "pending"].includes(status);

let shown = null; // the replay run shown
let announced = null; // the id of the last run whose end was announced

async function start(what, path) {
  const speed = Number($("#replay-speed").value);
  const run = await attempt(`Could not start ${what}`, () => post(path, { speed }));
  if (!run) return;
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
  if (step) return start(`a replay of step ${step.position + 1}`, `/api/demonstrations/${step.demonstration_id}/steps/${step.id}/replay`);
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

function show(run) {
  shown = run;
  renderReplay();
  if (FINISHED(run.status) && announced !== run.id) {
    announced = run.id;
    say(`Replay ${run.id} ${run.status}.`, run.status === "succeeded" ? "info" : "error");
    refreshDemo(); // wants_example flags may have changed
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
  if (!shown || FINISHED(shown.status)) {
    // nothing of ours runs: halt whatever motion there is
    await attempt("Could not stop the robot", () => post("/api/robot/stop"));
    return;
  }
  return control("stop");
}

function renderReplay() {
  const run = shown;
  const pause = $("#pause-button");
  pause.textContent = run?.status === "paused" ? "Resume" : "Pause";
  pause.classList.toggle("go", run?.status === "paused");
  if (!run) return;
  const total = run.step_indices?.length ?? 0;
  const only = total === 1 ? ` (step ${run.step_indices[0] + 1} only)` : "";
  const head = el("p", { className: `run-status ${run.status}`, dataset: { testid: "run-status" },
    textContent: `Run ${run.id}${only}: ${run.status} — ${run.results.length} of ${total} steps` +
      (run.current_index != null && !FINISHED(run.status) ? `, now step ${run.current_index + 1}` : "") });
  const progress = el("progress", { max: total || 1, value: run.results.length });
  const body = el("tbody", {}, ...run.results.map((result) => resultRow(run, result)));
  const table = el("table", { className: "results" }, el("thead", {}, el("tr", {},
    ...["step", "action", "controller", "outcome", "time", ""].map((name) => el("th", { textContent: name })))), body);
  $("#replay").replaceChildren(head, progress, run.error && el("p", { className: "error-text", textContent: run.error }), table);
}

function resultRow(run, result) {
  const note = el("td");
  if (result.wants_example && result.step_id != null) {
    note.className = "wants-example";
    note.append(el("span", { className: "warn", textContent: "missed, add a demonstration: jog above the object, then " }),
      actionButton("add-example", "+ Example", { className: "small",
        args: [{ id: result.step_id, demonstration_id: run.demonstration_id, position: result.index, action: "pick" }],
        title: `Add an example of step ${result.index + 1} (the robot's pose and camera frame now)` }));
  } else {
    note.textContent = result.error ?? (result.holding_object ? `holding ${result.holding_object}` : "");
  }
  return el("tr", { className: `outcome-${result.outcome}`, dataset: { stepId: result.step_id ?? "" } },
    ...[result.index + 1, result.action, result.controller, result.outcome, `${fmt(result.duration, 1)} s`]
      .map((value) => el("td", { textContent: value })), note);
}

function onProgress(data) {
  if (shown?.id !== data.run_id) return;
  shown = { ...shown, status: data.status, current_index: data.current_step, error: data.error };
  renderReplay();
  fetchRun(data.run_id);
}

export function installReplay() {
  register({ replay, "replay-step": replayStep, pause: pauseOrResume, stop });
  on("replay_progress", onProgress);
  on("step_result", (data) => { if (shown?.id === data.run_id) fetchRun(data.run_id); });
}
