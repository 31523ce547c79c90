// The robot: live state (with the e-stop), jog, gripper, emergency stop and its release.
import { register } from "./actions.js";
import { get, post } from "./api.js";
import { $, fmt, fmtVector } from "./dom.js";
import { attempt, report, say } from "./messages.js";
import { on, store } from "./store.js";

const YAW_STEP = 0.1; // radians per jog
const STALE_AFTER_MS = 2000; // no robot state for this long: not live

const robot = {
  state: null, // the last robot state
  at: 0, // when it arrived (performance.now())
  retryIn: null, // seconds until the events WebSocket reconnects
  jogging: false,
  pendingJog: null, // [axis, sign] pressed while a jog ran
  estop: null, // whether the e-stop is engaged, as last shown
};

export function renderRobot() {
  const state = robot.state;
  const live = store.socketLive && state && performance.now() - robot.at < STALE_AFTER_MS;
  $("#robot-state").classList.toggle("stale", !live);
  const badge = $("#live");
  badge.classList.toggle("off", !live);
  if (live) badge.textContent = "live";
  else if (!store.socketLive) badge.textContent = robot.retryIn ? `not live — reconnecting (${robot.retryIn} s)` : "not live";
  else badge.textContent = "not live — no state";
  if (!state) return;
  $("#ee").textContent = fmtVector(state.ee_pose.position);
  $("#yaw").textContent = `${fmt(state.ee_pose.rpy[2] * 180 / Math.PI, 1)}°`;
  $("#gripper").textContent = `${fmt(state.gripper_width * 1000, 1)} mm`;
  $("#holding").textContent = state.holding_object ?? "nothing";
  $("#moving").textContent = state.moving ? "yes" : "no";
}

function setRobot(state) {
  robot.state = state;
  robot.at = performance.now();
  renderRobot();
  renderEstop(state.estop_engaged);
}

function renderEstop(engaged) {
  if (engaged === robot.estop) return;
  robot.estop = engaged;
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

async function jog(axis, sign) {
  if (robot.jogging) { // one jog at a time: the newest press waits for the running one (repeats of a held key collapse)
    robot.pendingJog = [axis, sign];
    return;
  }
  const body = axis === "yaw" ? { dyaw: sign * YAW_STEP } : { [`d${axis}`]: sign * jogStep() };
  robot.jogging = true;
  try {
    const motion = await post("/api/robot/jog", body);
    if (motion.state) setRobot(motion.state);
    if (motion.status !== "completed" && motion.error) say(`Jog ${motion.status}: ${motion.error}`, "error");
  } catch (error) {
    report(error, "Could not jog");
  } finally {
    robot.jogging = false;
    const next = robot.pendingJog;
    robot.pendingJog = null;
    if (next) jog(...next);
  }
}

async function toggleGripper() {
  const state = robot.state ?? await attempt("Could not read the robot", () => get("/api/robot/state"));
  if (!state) return;
  const action = state.gripper_width > 0.04 ? "close" : "open";
  const motion = await attempt(`Could not ${action} the gripper`, () => post("/api/robot/gripper", { action }));
  if (motion?.state) setRobot(motion.state);
}

async function estop() {
  const answer = await attempt("Could not engage the emergency stop", () => post("/api/robot/estop"));
  if (!answer) return;
  setRobot(answer.state);
  say("Emergency stop engaged.", "error");
}

async function releaseEstop() {
  const answer = await attempt("Could not release the emergency stop", () => post("/api/robot/estop/clear"));
  if (!answer) return;
  setRobot(answer.state);
  say("Emergency stop released.");
}

export async function loadRobot() {
  const state = await attempt("Could not read the robot", () => get("/api/robot/state"));
  if (state) setRobot(state);
}

export function installRobot() {
  register({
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
    estop,
    "estop-clear": releaseEstop,
  });
  on("robot_state", setRobot);
  on("socket", ({ retryIn }) => {
    robot.retryIn = retryIn;
    renderRobot();
  });
  on("token", loadRobot);
  setInterval(renderRobot, 500); // the badge turns "not live" when state stops coming
}
