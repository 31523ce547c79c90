// The training panel of the selected pick step: its latest run's status, a progress bar with the
// iteration and loss, the live loss curve, elapsed time and ETA, the held-out angle error, a
// grid of training samples, Retrain and Cancel. Live from the events WebSocket (training.*);
// polled while the WebSocket is down. Each pick step in the list carries a badge of its
// training (queued n-th / 37 % / trained / failed).
import { register } from "./actions.js";
import { get, getBlob, post } from "./api.js";
import { tokenNeeded } from "./auth.js";
import { $, degrees, el, fmt, plural, showBlob } from "./dom.js";
import { attempt } from "./messages.js";
import { targetStep } from "./steps.js";
import { on, selectedStep, stepName, store } from "./store.js";

const ACTIVE = ["queued", "running"];
const POLL_MS = 2000;
const PREVIEW_SAMPLES = 8;

let step = null; // the pick step shown
let latest = null; // its latest run: {id, status, iteration, total, loss, curve, metrics, error, started}
const runs = new Map(); // step id -> its latest run as above (for the step badges)

const fromRun = (run) => ({ id: run.id, status: run.status, iteration: run.iteration,
  total: run.total_iterations, loss: run.loss_curve?.at(-1) ?? null, curve: [...(run.loss_curve ?? [])],
  metrics: run.metrics, error: run.error, created: Date.parse(run.created_at),
  started: run.started_at ? Date.parse(run.started_at) : null,
  finished: run.finished_at ? Date.parse(run.finished_at) : null });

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
  remember(shown.id, latest);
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
  $("#training-cancel").hidden = !ACTIVE.includes(latest?.status);
  renderCurve();
  renderClock();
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
  noteBadge(data);
  if (!step || data.step_id !== step.id || (latest && data.id < latest.id)) return;
  const before = latest?.id === data.id ? latest
    : { id: data.id, status: "queued", iteration: 0, total: null, loss: null, metrics: null, error: null };
  const given = (key, fallback) => (key in data ? data[key] : fallback);
  latest = {
    ...before,
    id: data.id,
    status: given("status", before.status),
    iteration: given("iteration", before.iteration),
    total: given("iterations", given("total_iterations", before.total)),
    loss: given("loss", before.loss),
    metrics: given("metrics", before.metrics),
    error: given("error", before.error),
  };
  if (latest.status === "running" && !latest.started) latest.started = Date.now();
  if (!ACTIVE.includes(latest.status) && !latest.finished) latest.finished = Date.now();
  if (latest.loss != null && latest.iteration > (latest.curve?.length ?? 0)) {
    latest.curve = [...(latest.curve ?? [])];
    while (latest.curve.length < latest.iteration) latest.curve.push(latest.loss); // the events give the newest loss only
  }
  remember(step.id, latest);
  renderRun();
}

async function retrain(given) {
  const target = targetStep(given, { pick: true });
  if (!target) return;
  const run = await attempt(`Could not train ${stepName(target)}`, () =>
    post(`/api/demonstrations/${target.demonstration_id}/steps/${target.id}/train`, {}));
  if (run) remember(target.id, fromRun(run));
  if (run && step?.id === target.id) {
    latest = fromRun(run);
    renderRun();
  }
}

async function cancel() {
  if (!latest || !ACTIVE.includes(latest.status)) return;
  const run = await attempt("Could not cancel the training", () => post(`/api/training-runs/${latest.id}/cancel`));
  if (run && step?.id === run.step_id) {
    latest = fromRun(run);
    remember(run.step_id, latest);
    renderRun();
  }
}

// -- the loss curve, elapsed time and ETA -----------------------------------------------------

function renderCurve() {
  const svg = $("#training-curve");
  const curve = (latest?.curve ?? []).filter((v) => v != null && Number.isFinite(v));
  const none = curve.length < 2;
  svg.toggleAttribute("hidden", none); // an SVG element has no hidden property
  if (none) return;
  const total = Math.max(latest.total || curve.length, curve.length);
  const top = Math.max(...curve);
  const bottom = Math.min(0, ...curve);
  const every = Math.max(1, Math.floor(curve.length / 200)); // at most ~200 points
  const points = curve.filter((_, i) => i % every === 0 || i === curve.length - 1).map((v, i, all) => {
    const n = i === all.length - 1 ? curve.length - 1 : i * every;
    return `${fmt((n / Math.max(1, total - 1)) * 300, 1)},${fmt(58 - ((v - bottom) / (top - bottom || 1)) * 54, 1)}`;
  });
  svg.querySelector("polyline").setAttribute("points", points.join(" "));
  svg.querySelector(".top").textContent = `loss ${fmt(top, 3)}`;
  svg.querySelector(".last").textContent = fmt(curve.at(-1), 4);
}

const clock = (ms) => {
  const s = Math.max(0, Math.round(ms / 1000));
  return s >= 60 ? `${Math.floor(s / 60)} min ${s % 60} s` : `${s} s`;
};

function renderClock() {
  const out = $("#training-clock");
  if (!latest?.started) {
    out.textContent = latest?.status === "queued" ? queuedText(latest) : "";
    return;
  }
  const end = latest.finished ?? Date.now();
  const elapsed = end - latest.started;
  let text = `${clock(elapsed)} elapsed`;
  if (ACTIVE.includes(latest.status) && latest.iteration > 0 && latest.total) {
    text += `, about ${clock(elapsed / latest.iteration * (latest.total - latest.iteration))} to go`;
  }
  out.textContent = text;
}

// -- the badges on the pick steps -------------------------------------------------------------

function remember(stepId, run) {
  runs.set(stepId, run);
  renderBadges();
}

function noteBadge(data) {
  const known = runs.get(data.step_id);
  if (known && data.id < known.id) return;
  const before = known?.id === data.id ? known : { id: data.id, status: "queued", iteration: 0, total: null, created: Date.now() };
  runs.set(data.step_id, { ...before, ...("status" in data ? { status: data.status } : {}),
    ...("iteration" in data ? { iteration: data.iteration } : {}),
    ...("iterations" in data ? { total: data.iterations } : {}) });
  renderBadges();
}

// Queued runs wait in order of creation: this one is n-th.
function queuedText(run) {
  const queued = [...runs.values()].filter((r) => r.status === "queued").sort((a, b) => a.id - b.id);
  const n = queued.findIndex((r) => r.id === run.id) + 1;
  return n > 0 ? `queued (${n === 1 ? "next" : `${n}th`} in line)` : "queued";
}

function badgeText(run) {
  if (!run) return "not trained";
  if (run.status === "queued") return queuedText(run);
  if (run.status === "running") return `training ${Math.floor(100 * run.iteration / (run.total || 1))} %`;
  if (run.status === "succeeded") return "trained";
  return run.status; // failed, cancelled
}

function renderBadges() {
  for (const item of document.querySelectorAll("#steps li.step.pick")) {
    const id = Number(item.dataset.id);
    const run = runs.get(id);
    let badge = item.querySelector(".training-badge");
    if (!badge) {
      badge = el("span", { className: "training-badge", dataset: { testid: "training-badge" } });
      item.querySelector(".step-text")?.append(badge);
    }
    badge.textContent = badgeText(run);
    badge.dataset.status = run?.status ?? "none";
  }
}

async function loadBadges(demo) {
  const picks = (demo?.steps ?? []).filter((s) => s.action === "pick" && !runs.has(s.id));
  await Promise.all(picks.map(async (pick) => {
    const page = await get(`/api/training-runs?step_id=${pick.id}&limit=1`).catch(() => null);
    const [run] = page?.items ?? [];
    if (run && !(runs.get(pick.id)?.id > run.id)) runs.set(pick.id, fromRun(run));
  }));
  renderBadges();
}

// The step's training run that is still going, if any (adding an example would restart it).
function activeRun(stepId) {
  const run = runs.get(stepId);
  return run && ACTIVE.includes(run.status) ? run : null;
}

// Without the WebSocket, poll while a run is active (or its start is awaited).
function poll() {
  if (tokenNeeded()) return;
  if (!store.socketLive && step && (!latest || ACTIVE.includes(latest.status))) loadRun();
  if (ACTIVE.includes(latest?.status)) renderClock();
}

export function installTraining() {
  register({ retrain, "training-cancel": cancel });
  store.activeTraining = activeRun;
  on("steps.rendered", (demo) => {
    renderBadges();
    loadBadges(demo);
  });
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
  // The events carry the newest loss only: once a run ends, its whole loss curve is read.
  on("training.finished", (data) => { if (data.step_id === step?.id) loadRun(); });
  on("training.cancelled", (data) => onTraining({ ...data, status: "cancelled" }));
  setInterval(poll, POLL_MS);
  setInterval(() => { if (ACTIVE.includes(latest?.status)) renderClock(); }, 1000);
}
