// The training panel of the selected pick step: its latest run's status, a progress bar with the
// iteration and loss, the held-out angle error, a grid of training samples, and Retrain. Live
// from the events WebSocket (training.*); polled while the WebSocket is down.
import { register } from "./actions.js";
import { get, getBlob, post } from "./api.js";
import { $, degrees, fmt, plural, showBlob } from "./dom.js";
import { attempt } from "./messages.js";
import { targetStep } from "./steps.js";
import { on, selectedStep, stepName, store } from "./store.js";

const ACTIVE = ["queued", "running"];
const POLL_MS = 2000;
const PREVIEW_SAMPLES = 8;

let step = null; // the pick step shown
let latest = null; // its latest run: {id, status, iteration, total, loss, metrics, error}

const fromRun = (run) => ({ id: run.id, status: run.status, iteration: run.iteration,
  total: run.total_iterations, loss: run.loss_curve?.at(-1) ?? null, metrics: run.metrics, error: run.error });

async function show(selected) {
  step = selected?.action === "pick" ? selected : null;
  latest = null;
  $("#training").hidden = !step;
  $("#training-step").textContent = step ? `— ${stepName(step)}` : "(select a pick step)";
  $("#training-step").classList.toggle("muted", !step);
  if (!step) return;
  renderExamples();
  renderRun();
  await Promise.all([loadRun(), loadPreview()]);
}

async function loadRun() {
  const shown = step;
  if (!shown) return;
  const page = await attempt(`Could not read the training of ${stepName(shown)}`, () =>
    get(`/api/training-runs?step_id=${shown.id}&limit=1`));
  const [run] = page?.items ?? [];
  if (step?.id !== shown.id || !run || (latest && run.id < latest.id)) return; // events told more
  latest = fromRun(run);
  renderRun();
}

async function loadPreview() {
  const shown = step;
  const img = $("#dataset-preview");
  try {
    const { blob } = await getBlob(`/api/demonstrations/${shown.demonstration_id}/steps/${shown.id}/dataset-preview?n=${PREVIEW_SAMPLES}`);
    if (step?.id !== shown.id) return;
    showBlob(img, blob);
    img.hidden = false;
    $("#dataset-note").textContent = `${PREVIEW_SAMPLES} positive samples (green) above ${PREVIEW_SAMPLES} negatives (red)`;
  } catch (error) {
    if (step?.id !== shown.id) return;
    img.hidden = true;
    $("#dataset-note").textContent = `No samples: ${error.message}`;
  }
}

function renderExamples() {
  $("#training-examples").textContent = `learns from ${plural(step.example_count + 1, "example")}`;
}

function renderRun() {
  const status = $("#training-status");
  const bar = $("#training-progress");
  const metrics = $("#training-metrics");
  status.className = `training-status ${latest?.status ?? "none"}`;
  if (!latest) {
    status.textContent = "Not trained yet: press Retrain.";
    bar.value = 0;
    metrics.textContent = "";
    return;
  }
  const loss = latest.loss != null ? `, loss ${fmt(latest.loss, 4)}` : "";
  status.textContent = `Run ${latest.id}: ${latest.status} — iteration ${latest.iteration} of ${latest.total ?? "?"}${loss}`;
  bar.max = latest.total || 1;
  bar.value = latest.iteration;
  const angle = latest.metrics?.angle_error_rad;
  const inRange = latest.metrics?.angle_error_in_range_rad;
  metrics.textContent = latest.error ? latest.error
    : angle != null ? `angle error ${degrees(angle)}` + (inRange != null ? ` (${degrees(inRange)} within ±45°)` : "")
      : "";
}

// A training event about the step shown: queued (the run), progress {iteration, iterations,
// loss}, finished {metrics, error}, cancelled, or started (the page queued it itself).
function onTraining(data) {
  if (!step || data.step_id !== step.id || (latest && data.id < latest.id)) return;
  const before = latest?.id === data.id ? latest
    : { id: data.id, status: "queued", iteration: 0, total: null, loss: null, metrics: null, error: null };
  const given = (key, fallback) => (key in data ? data[key] : fallback);
  latest = {
    id: data.id,
    status: given("status", before.status),
    iteration: given("iteration", before.iteration),
    total: given("iterations", given("total_iterations", before.total)),
    loss: given("loss", before.loss),
    metrics: given("metrics", before.metrics),
    error: given("error", before.error),
  };
  renderRun();
}

async function retrain(given) {
  const target = targetStep(given, { pick: true });
  if (!target) return;
  const run = await attempt(`Could not train ${stepName(target)}`, () =>
    post(`/api/demonstrations/${target.demonstration_id}/steps/${target.id}/train`, {}));
  if (run && step?.id === target.id) {
    latest = fromRun(run);
    renderRun();
  }
}

// Without the WebSocket, poll while a run is active (or its start is awaited).
function poll() {
  if (!store.socketLive && step && (!latest || ACTIVE.includes(latest.status))) loadRun();
}

export function installTraining() {
  register({ retrain });
  on("selection", show);
  on("token", () => show(selectedStep()));
  on("demo", () => {
    const selected = selectedStep();
    if (!selected || selected.id !== step?.id) return;
    const added = selected.example_count !== step.example_count;
    step = selected;
    if (added) {
      renderExamples();
      loadPreview();
    }
  });
  for (const type of ["training.queued", "training.progress", "training.finished", "training.started"]) on(type, onTraining);
  on("training.cancelled", (data) => onTraining({ ...data, status: "cancelled" }));
  setInterval(poll, POLL_MS);
}
