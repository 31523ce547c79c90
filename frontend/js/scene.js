// The simulated scene: the objects on the table, kept live (read again while the robot moves or
// a replay runs, when a step ends or the gripper holds something else); put one at a random
// pose, or reset the scene to a preset.
import { register } from "./actions.js";
import { get, post } from "./api.js";
import { tokenNeeded } from "./auth.js";
import { $, degrees, el, fmt } from "./dom.js";
import { attempt, say } from "./messages.js";
import { on, store } from "./store.js";

const IN_VIEW = 0.04; // metres around the demonstrated grasp: inside the camera's view of the hover pose
const TURN = 2.79; // radians either way (±160°, as the paper's placements)
const LIVE_MS = 500; // how often the objects are read again while things move
const QUIET_MS = 5000; // ... and while nothing moves (another client may move them)

const where = (object) => `(${fmt(object.center[0], 2)}, ${fmt(object.center[1], 2)}), yaw ${degrees(object.yaw, 0)}`;

let objects = []; // as last listed

// The open demonstration's own object: the one nearest to where its first pick grasped (the
// object was in the middle of the camera's view of the hover pose there).
function demoGrasp() {
  return store.demo?.steps.find((s) => s.action === "pick")?.ee_position ?? null;
}

function demoObject() {
  const grasp = demoGrasp();
  if (!grasp || !objects.length) return null;
  const distance = (o) => Math.hypot(o.center[0] - grasp[0], o.center[1] - grasp[1]);
  return objects.reduce((best, o) => (distance(o) < distance(best) ? o : best)).name;
}

function renderObjects(listed) {
  objects = listed;
  const select = $("#scene-object");
  const chosen = select.value;
  select.replaceChildren(...listed.map((o) => el("option", { value: o.name, textContent: o.name })));
  if (listed.some((o) => o.name === chosen)) select.value = chosen;
  $("#scene-objects").replaceChildren(...listed.map((o) =>
    el("li", { dataset: { name: o.name }, textContent: `${o.name} at ${where(o)}` })));
  if (!listed.length) $("#scene-objects").append(el("li", { textContent: "The table is empty." }));
  chooseDemoObject();
}

let loadedAt = 0;
let loading = false;
let holding; // what the gripper held in the last robot state

async function loadScene() {
  loading = true;
  loadedAt = performance.now();
  try {
    const objects = await attempt("Could not list the scene's objects", () => get("/api/scene/objects"));
    if (objects) renderObjects(objects);
  } finally {
    loading = false;
  }
}

// Objects move when the robot does (a grasped object rides along, a placed one falls): read
// them again at most every LIVE_MS then, and once more when it stops.
let wasMoving = false;
function onRobotState(state) {
  const moving = state.moving || store.replayActive;
  const changed = state.holding_object !== holding || (wasMoving && !moving);
  holding = state.holding_object;
  wasMoving = moving;
  const due = performance.now() - loadedAt > (moving ? LIVE_MS : QUIET_MS);
  if (!loading && !tokenNeeded() && (changed || due)) loadScene();
}

async function loadPresets() {
  const library = await attempt("Could not read the scene presets", () => get("/api/scene/library"));
  if (!library) return;
  $("#scene-preset").replaceChildren(...library.presets.map((name) => el("option", { value: name, textContent: name })));
  if (library.presets.includes("default")) $("#scene-preset").value = "default";
}

// Z: the chosen object (the open demonstration's own, unless the operator chose another) at a
// random pose; kept inside the camera's view of the demonstration's hover pose unless "in view"
// is unticked (then anywhere on the table).
async function randomise() {
  const name = $("#scene-object").value;
  if (!name) {
    say("There is no object on the table to move: reset the scene first.", "error");
    return;
  }
  const grasp = demoGrasp();
  const inView = $("#scene-in-view").checked && grasp;
  const body = inView ? { x_range: [grasp[0] - IN_VIEW, grasp[0] + IN_VIEW],
    y_range: [grasp[1] - IN_VIEW, grasp[1] + IN_VIEW], yaw_range: [-TURN, TURN] } : undefined;
  const moved = await attempt(`Could not move ${name}`,
    () => post(`/api/scene/objects/${encodeURIComponent(name)}/randomize`, body));
  if (!moved) return;
  say(`Moved ${name} to ${where(moved)}` + (inView ? ", in view of the hover pose." : "."));
  await loadScene();
}

// A demonstration opened: its object is the one Z moves.
let chosenFor = null;
function chooseDemoObject() {
  if (!store.demo || chosenFor === store.demo.id) return;
  const name = demoObject();
  if (!name) return;
  chosenFor = store.demo.id;
  $("#scene-object").value = name;
}

async function reset() {
  const preset = $("#scene-preset").value || "default";
  const objects = await attempt("Could not reset the scene", () => post("/api/scene/reset", { preset }));
  if (!objects) return;
  say(`Scene reset to “${preset}”.`);
  renderObjects(objects);
}

export function installScene() {
  register({ "scene-randomise": randomise, "scene-reset": reset });
  on("token", () => Promise.all([loadScene(), loadPresets()]));
  on("robot_state", onRobotState);
  on("demo", chooseDemoObject);
  on("step_result", () => loadScene());
  loadScene();
  loadPresets();
}
