// The live wrist camera: the MJPEG stream (/api/camera/stream) read with fetch, so that the page
// counts the frames it shows (the fps badge) and sends the API token as a header; and the heat
// map of the selected pick step's model over it, refreshed twice a second while it is on (once
// the step's training has a checkpoint to map with: the training status is asked first).
import { register } from "./actions.js";
import { get, getBlob, request } from "./api.js";
import { tokenNeeded } from "./auth.js";
import { $, fmt, showBlob } from "./dom.js";
import { on, selectedStep, stepName } from "./store.js";

const RECONNECT_MS = 2000;
const FPS_WINDOW_MS = 2000; // the fps shown is over the frames of the last 2 s
const HEATMAP_MS = 500; // heat-map refresh while it is on
const HEATMAP_RETRY_MS = 2000; // ... and while it cannot be had (no pick step)
const HEATMAP_WAIT_MS = 2000; // how often the training is asked for its first checkpoint

const HEADER_END = [13, 10, 13, 10]; // \r\n\r\n
const latin1 = new TextDecoder("latin1");

// -- the stream -------------------------------------------------------------------------------

const shownAt = []; // when each frame of the last FPS_WINDOW_MS was put on screen
let streamingSince = null; // when the current stream showed its first frame
let waiting = null; // the newest frame not yet on screen (frames that come in a burst replace it)

function indexOf(bytes, pattern, from = 0) {
  outer: for (let i = from; i <= bytes.length - pattern.length; i++) {
    for (let j = 0; j < pattern.length; j++) if (bytes[i + j] !== pattern[j]) continue outer;
    return i;
  }
  return -1;
}

// The first complete JPEG part of `bytes`: {jpeg, end}, or null until more bytes come.
function nextPart(bytes) {
  const headerEnd = indexOf(bytes, HEADER_END);
  if (headerEnd < 0) return null;
  const length = Number(/content-length:\s*(\d+)/i.exec(latin1.decode(bytes.subarray(0, headerEnd)))?.[1]);
  const start = headerEnd + HEADER_END.length;
  if (!Number.isFinite(length)) return { jpeg: null, end: start }; // not a frame: skip its headers
  if (bytes.length < start + length) return null;
  return { jpeg: bytes.slice(start, start + length), end: start + length };
}

function concat(a, b) {
  const out = new Uint8Array(a.length + b.length);
  out.set(a);
  out.set(b, a.length);
  return out;
}

// Frames go on screen at the next paint: of frames that arrive together only the newest is
// shown, and only frames shown are counted.
function showFrame(img, jpeg) {
  const pending = waiting;
  waiting = jpeg;
  if (pending) return; // a paint is already asked for
  requestAnimationFrame(() => {
    const frame = waiting;
    waiting = null;
    showBlob(img, new Blob([frame], { type: "image/jpeg" }));
    const now = performance.now();
    streamingSince ??= now;
    shownAt.push(now);
    while (shownAt.length && shownAt[0] < now - FPS_WINDOW_MS) shownAt.shift();
  });
}

// Frames shown over the last FPS_WINDOW_MS (or since the stream began, if that is shorter),
// not over the span between the first and last of them: a burst cannot inflate it.
function renderFps() {
  const now = performance.now();
  while (shownAt.length && shownAt[0] < now - FPS_WINDOW_MS) shownAt.shift();
  const span = streamingSince == null ? 0 : Math.min(FPS_WINDOW_MS, now - streamingSince);
  const fps = span >= 500 ? shownAt.length / (span / 1000) : 0;
  const badge = $("#camera-fps");
  badge.dataset.fps = fmt(fps, 2);
  badge.textContent = `${fmt(fps, 1)} fps`;
}

async function stream(img) {
  const response = await request("GET", "/api/camera/stream", { as: "response" });
  const reader = response.body.getReader();
  let buffer = new Uint8Array(0);
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    buffer = concat(buffer, value);
    for (let part = nextPart(buffer); part; part = nextPart(buffer)) {
      if (part.jpeg) showFrame(img, part.jpeg);
      buffer = buffer.subarray(part.end);
    }
  }
}

// Streams for as long as the page is open; a stream that ends (server restart, renderer stall)
// or fails is tried again shortly.
async function keepStreaming(img) {
  for (;;) {
    if (!tokenNeeded()) {
      try {
        await stream(img);
      } catch { /* the live badge already says the server is away */ }
    }
    streamingSince = null;
    shownAt.length = 0;
    await new Promise((resolve) => setTimeout(resolve, RECONNECT_MS));
  }
}

// -- the heat map -----------------------------------------------------------------------------

let heatmapOn = false;
const checkpointOf = { step: null, iteration: null }; // the selected step's latest checkpoint, as last asked
let heatmapLoop = 0; // the number of the refresh loop that runs: starting another ends it

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

function toggleHeatmap() {
  heatmapOn = !heatmapOn;
  const button = $("#heatmap-toggle");
  button.setAttribute("aria-pressed", String(heatmapOn));
  button.classList.toggle("on", heatmapOn);
  if (heatmapOn) restartHeatmap();
  else {
    heatmapLoop += 1;
    $("#heatmap").hidden = true;
    $("#heatmap-legend").hidden = true;
    $("#heatmap-note").textContent = "";
  }
}

async function restartHeatmap() {
  const loop = ++heatmapLoop;
  const current = () => heatmapOn && loop === heatmapLoop;
  while (current()) await sleep(await refreshHeatmap(current));
}

// Shows the selected pick step's heat map once; returns how long to wait for the next.
async function refreshHeatmap(current) {
  const step = selectedStep();
  const note = $("#heatmap-note");
  const overlay = $("#heatmap");
  if (step?.action !== "pick") {
    overlay.hidden = true;
    $("#heatmap-legend").hidden = true;
    note.textContent = "Select a pick step to see its heat map.";
    return HEATMAP_RETRY_MS;
  }
  if (tokenNeeded()) return HEATMAP_RETRY_MS;
  if (checkpointOf.step !== step.id || checkpointOf.iteration == null) {
    // No model to map with until the step's training has stored a checkpoint: ask for that
    // (cheap) rather than for a heat map the server would refuse.
    const run = (await get(`/api/training-runs?step_id=${step.id}&limit=1`).catch(() => null))?.items?.[0];
    if (!current()) return 0;
    checkpointOf.step = step.id;
    checkpointOf.iteration = run?.checkpoint_iteration ?? null;
    if (checkpointOf.iteration == null) {
      overlay.hidden = true;
    $("#heatmap-legend").hidden = true;
      note.textContent = !run || ["failed", "cancelled"].includes(run.status)
        ? `No heat map: ${stepName(step)} has no trained weights yet (press T to train it).`
        : `No heat map yet: ${stepName(step)} is training; it shows with the first checkpoint.`;
      return HEATMAP_WAIT_MS;
    }
  }
  try {
    const { blob, headers } = await getBlob(
      `/api/demonstrations/${step.demonstration_id}/steps/${step.id}/heatmap?format=png`);
    if (!current()) return 0;
    showBlob(overlay, blob);
    overlay.hidden = false;
    $("#heatmap-legend").hidden = false;
    note.textContent = `Heat map of ${stepName(step)}: run ${headers.get("x-training-run")}, ` +
      `iteration ${headers.get("x-checkpoint-iteration")}`;
    return HEATMAP_MS;
  } catch (error) {
    if (!current()) return 0;
    checkpointOf.iteration = null; // ask the training again before the next try
    overlay.hidden = true;
    $("#heatmap-legend").hidden = true;
    note.textContent = `No heat map: ${error.message}`;
    return HEATMAP_RETRY_MS;
  }
}

export function installCamera() {
  register({ heatmap: toggleHeatmap });
  on("selection", () => { if (heatmapOn) restartHeatmap(); });
  // A checkpoint (or a new run) of the selected step: ask again at once.
  for (const type of ["training.finished", "training.queued"]) {
    on(type, (data) => {
      if (data.step_id !== checkpointOf.step) return;
      checkpointOf.iteration = null;
      if (heatmapOn) restartHeatmap();
    });
  }
  keepStreaming($("#camera"));
  setInterval(renderFps, 500);
}
