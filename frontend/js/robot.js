// The robot: live state (with the e-stop), jog (a tap is one step, a held key or button keeps
// going until released), home and retract, gripper, emergency stop and its release. The E-STOP
// says when it cannot reach the robot (server away, API token missing).
import { register } from "./actions.js";
import { get, post } from "./api.js";
import { tokenNeeded } from "./auth.js";
import { $, fmt, fmtVector } from "./dom.js";
import { attempt, clearTopic, report, say } from "./messages.js";
import { on, store } from "./store.js";

const YAW_STEP = 0.1; // radians per jog
const STALE_AFTER_MS = 2000; // no robot state for this long: not live
const LOADED_AT = performance.now();
const HOLD_AFTER_MS = 300; // a key or button held this long keeps jogging until it is released
const HOLD_CHUNK = 0.03; // metres (or HOLD_CHUNK_YAW radians) per jog while held: cut short on release
const HOLD_CHUNK_YAW = 0.25;
const MAX_QUEUED = 10; // jog presses waiting at most
const RETRACT_BY = 0.15; // metres up
const MOVING_JOINT_DELTA = 2e-4; // radians between two states: the arm moves (a servo between twists)

const robot = {
  state: null, // the last robot state
  at: 0, // when it arrived (performance.now())
  retryIn: null, // seconds until the events WebSocket reconnects
  jogging: false,
  jogQueue: [], // presses waiting for the running jog: {axis, sign, hold}, each one step
  activeHold: null, // the held key or button jogging now
  estop: null, // whether the e-stop is engaged, as last shown
  moved: false, // the joints moved between the last two states
  limits: null, // GET /api/robot/limits
};

// Why the E-STOP cannot reach the robot now, or "" when it can.
function estopUnavailable() {
  if (tokenNeeded()) return "API token needed";
  const fresh = robot.state && performance.now() - robot.at < STALE_AFTER_MS;
  const starting = performance.now() - LOADED_AT < STALE_AFTER_MS; // the socket is still opening
  if (!store.reachable || (!store.socketLive && !fresh && !starting)) return "server unreachable";
  return "";
}

function renderEstopButton() {
  const why = estopUnavailable();
  const button = $("#estop");
  button.classList.toggle("unavailable", Boolean(why));
  button.textContent = why ? `E-stop unavailable: ${why}` : "E-STOP";
  button.setAttribute("aria-disabled", String(Boolean(why)));
  button.dataset.unavailable = why;
}

export function renderRobot() {
  const state = robot.state;
  const live = store.socketLive && state && performance.now() - robot.at < STALE_AFTER_MS;
  $("#robot-state").classList.toggle("stale", !live);
  const badge = $("#live");
  badge.classList.toggle("off", !live);
  if (live) badge.textContent = "live";
  else if (!store.socketLive) badge.textContent = robot.retryIn ? `not live — reconnecting (${robot.retryIn} s)` : "not live";
  else badge.textContent = "not live — no state";
  renderEstopButton();
  if (!state) return;
  $("#ee").textContent = fmtVector(state.ee_pose.position);
  $("#yaw").textContent = `${fmt(state.ee_pose.rpy[2] * 180 / Math.PI, 1)}°`;
  $("#gripper").textContent = `${fmt(state.gripper_width * 1000, 1)} mm`;
  $("#holding").textContent = state.holding_object ?? "nothing";
  // A servo (the Smart grasp controller) moves the arm between motions: the joints say so.
  const moving = state.moving || robot.moved || store.replayActive;
  $("#moving").textContent = moving ? "yes" : "no";
}

function setRobot(state) {
  const before = robot.state?.joint_positions;
  robot.moved = Boolean(before) && state.joint_positions.some((q, i) => Math.abs(q - before[i]) > MOVING_JOINT_DELTA);
  robot.state = state;
  robot.at = performance.now();
  renderRobot();
  renderEstop(state.estop_engaged);
}

function renderEstop(engaged) {
  if (engaged === robot.estop) return;
  robot.estop = engaged;
  if (!engaged) clearTopic("estop"); // released, here or elsewhere
  $("#estop-banner").hidden = !engaged;
  $("#estop-clear").hidden = !engaged;
  $("#estop-state").textContent = engaged ? "ENGAGED" : "off";
  $("#estop-state").classList.toggle("engaged", engaged);
  document.body.classList.toggle("estopped", engaged);
}

function jogStep() {
  return Number($("#jog-step").value);
}

function changeStep(direction) {
  const select = $("#jog-step");
  select.selectedIndex = Math.max(0, Math.min(select.options.length - 1, select.selectedIndex + direction));
  say(`Jog step: ${select.options[select.selectedIndex].textContent}.`);
}

function jogSpeed() {
  return Number($("#jog-speed").value);
}

// One press of a jog key or button: one step now, or after the presses before it (quick presses
// each count); held past HOLD_AFTER_MS it goes on until released, and the release stops the arm.
function jog(axis, sign, hold = null) {
  if (robot.jogQueue.length >= MAX_QUEUED) {
    say(`Jog: ${MAX_QUEUED} presses are already waiting; this one was left out.`, "error", { key: "jog-queue" });
    return;
  }
  robot.jogQueue.push({ axis, sign, hold });
  if (!robot.jogging) pumpJogs();
}

async function pumpJogs() {
  robot.jogging = true;
  try {
    while (robot.jogQueue.length) {
      const press = robot.jogQueue.shift();
      if (!await jogOnce(press.axis, press.sign, 1)) {
        robot.jogQueue.length = 0; // refused or failed: the presses after it would fail as well
        break;
      }
      await keepJogging(press);
    }
  } finally {
    robot.jogging = false;
  }
}

async function keepJogging({ axis, sign, hold }) {
  if (!hold) return;
  const wait = HOLD_AFTER_MS - (performance.now() - hold.since);
  if (wait > 0) await new Promise((resolve) => setTimeout(resolve, wait));
  if (!hold.held) return;
  robot.activeHold = hold;
  hold.onRelease(() => post("/api/robot/stop").catch((error) => report(error, "Could not stop the jog")));
  const chunks = axis === "yaw" ? HOLD_CHUNK_YAW / YAW_STEP : HOLD_CHUNK / jogStep();
  while (hold.held && await jogOnce(axis, sign, chunks, { quiet: true })) { /* until released */ }
}

// A jog of `steps` jog steps; true if it completed (or was cut short by a release).
async function jogOnce(axis, sign, steps, { quiet = false } = {}) {
  const amount = axis === "yaw" ? Math.min(0.5, sign * YAW_STEP * steps) : sign * Math.min(0.1, jogStep() * steps);
  const body = { [`d${axis}`]: axis === "yaw" ? Math.max(-0.5, amount) : Math.max(-0.1, amount), speed: jogSpeed() };
  try {
    const motion = await post("/api/robot/jog", body);
    if (motion.state) setRobot(motion.state);
    if (motion.status === "stopped" && quiet) return false;
    if (motion.status !== "completed" && motion.error) {
      say(`The jog was ${motion.status}: ${motion.error}`, "error");
      return false;
    }
    return true;
  } catch (error) {
    report(error, "Could not jog");
    return false;
  }
}

// Stop (Space) also drops the jog presses still waiting.
export function cancelJogs() {
  robot.jogQueue.length = 0;
  robot.activeHold?.release();
  robot.activeHold = null;
}

async function home() {
  const motion = await attempt("Could not move the robot home", () => post("/api/robot/home", { speed: jogSpeed() }));
  if (motion?.state) setRobot(motion.state);
  if (motion && motion.status !== "completed") say(`The move home was ${motion.status}.`, "error");
}

async function retract() {
  const state = robot.state ?? await attempt("Could not read the robot", () => get("/api/robot/state"));
  if (!state) return;
  robot.limits ??= await attempt("Could not read the robot's limits", () => get("/api/robot/limits"));
  const top = (robot.limits?.workspace?.upper?.[2] ?? 1) - 0.01;
  const [x, y, z] = state.ee_pose.position;
  if (z >= top - 0.005) {
    say("The gripper is already at the top of the workspace.");
    return;
  }
  const motion = await attempt("Could not retract", () => post("/api/robot/move/pose",
    { position: [x, y, Math.min(z + RETRACT_BY, top)], orientation: state.ee_pose.orientation, speed: jogSpeed() }));
  if (motion?.state) setRobot(motion.state);
}

async function toggleGripper() {
  // the state as it is now, not the last one the events brought (a close may have just ended)
  const state = await attempt("Could not read the robot", () => get("/api/robot/state"));
  if (!state) return;
  const action = state.gripper_width > 0.04 ? "close" : "open";
  const motion = await attempt(`Could not ${action} the gripper`, () => post("/api/robot/gripper", { action }));
  if (motion?.state) setRobot(motion.state);
}

async function estop() {
  cancelJogs();
  let answer;
  try {
    answer = await post("/api/robot/estop");
  } catch (error) {
    const why = estopUnavailable() || (error.status === 401 ? "API token needed" : "server unreachable");
    say(`The emergency stop did not reach the robot (${why}): use the robot's own emergency stop button.`,
      "error", { pin: true, key: "estop-failed", topic: why === "API token needed" ? "auth" : "connection" });
    return;
  }
  clearTopic("estop");
  setRobot(answer.state);
  say("Emergency stop engaged: every motion is refused until you release it.", "error",
    { pin: true, key: "estop", topic: "estop" });
}

async function releaseEstop() {
  const answer = await attempt("Could not release the emergency stop", () => post("/api/robot/estop/clear"));
  if (!answer) return;
  clearTopic("estop");
  setRobot(answer.state);
  say("Emergency stop released.");
}

export async function loadRobot() {
  const state = await attempt("Could not read the robot", () => get("/api/robot/state"));
  if (state) setRobot(state);
}

export function installRobot() {
  register({
    "jog-x+": (hold) => jog("x", 1, hold),
    "jog-x-": (hold) => jog("x", -1, hold),
    "jog-y+": (hold) => jog("y", 1, hold),
    "jog-y-": (hold) => jog("y", -1, hold),
    "jog-z+": (hold) => jog("z", 1, hold),
    "jog-z-": (hold) => jog("z", -1, hold),
    "jog-yaw+": (hold) => jog("yaw", 1, hold),
    "jog-yaw-": (hold) => jog("yaw", -1, hold),
    gripper: toggleGripper,
    home,
    retract,
    "step-larger": () => changeStep(1),
    "step-smaller": () => changeStep(-1),
    estop,
    "estop-clear": releaseEstop,
  });
  on("robot_state", setRobot);
  on("socket", ({ live, retryIn }) => {
    robot.retryIn = retryIn;
    if (live) {
      clearTopic("connection"); // the server is back: what failed while it was away is old news
      loadRobot();
    }
    renderRobot();
  });
  on("reachable", (yes) => {
    if (yes) clearTopic("connection");
    renderRobot();
  });
  on("auth", ({ needed }) => {
    if (!needed) clearTopic("auth");
    renderRobot();
  });
  on("token", loadRobot);
  on("replay.active", renderRobot);
  setInterval(renderRobot, 500); // the badge turns "not live" when state stops coming
}
