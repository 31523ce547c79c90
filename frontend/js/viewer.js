// The 3D view: the server's viser client, on a port of its own (COBOT_VISER_PORT), shown in a
// frame on demand (the choice is kept in this browser) or in a tab of its own. It shows the live
// robot, the open demonstration's steps as labelled frames, the last replay's path, and a gizmo
// on the gripper that moves the robot when dragged. The page tells the server which
// demonstration it has open, so that the view shows that one's steps.
import { register } from "./actions.js";
import { get, request } from "./api.js";
import { $ } from "./dom.js";
import { attempt } from "./messages.js";
import { on, store } from "./store.js";

const SHOWN = "cobot.viewer.shown"; // localStorage: "1" while the operator wants the frame
let viewer = null; // GET /api/viewer
let told; // the demonstration id the server was last told (undefined: none yet)

export const viewerUrl = (port) => `${location.protocol}//${location.hostname}:${port}/`;

async function loadViewer() {
  const status = await attempt("Could not read the 3D view's status", () => get("/api/viewer"));
  if (!status) return;
  viewer = status;
  render();
  await tellDemo();
}

function render() {
  const enabled = Boolean(viewer?.enabled);
  $("#viewer-toggle").disabled = !enabled;
  const link = $("#viewer-link");
  link.hidden = !enabled;
  if (enabled) link.href = viewerUrl(viewer.port);
  $("#viewer-note").textContent = !viewer ? "" : enabled
    ? (viewer.hand_guiding ? "drag the gizmo on the gripper to move the robot" : "view only (the API has a token)")
    : `off: ${viewer.reason}`;
  show(enabled && localStorage.getItem(SHOWN) === "1");
}

function show(visible) {
  const frame = $("#viewer-frame");
  if (visible && !frame.getAttribute("src")) frame.src = viewerUrl(viewer.port);
  if (!visible) frame.removeAttribute("src"); // nothing renders while it is hidden
  frame.hidden = !visible;
  const toggle = $("#viewer-toggle");
  toggle.textContent = visible ? "Hide 3D view" : "Show 3D view";
  toggle.setAttribute("aria-pressed", String(visible));
}

function toggle() {
  if (!viewer?.enabled) return;
  const visible = $("#viewer-frame").hidden;
  localStorage.setItem(SHOWN, visible ? "1" : "0");
  show(visible);
}

async function tellDemo() {
  if (!viewer?.enabled) return;
  const id = store.demo?.id ?? null;
  if (id === told) return;
  told = id;
  const status = await attempt("Could not show the demonstration in the 3D view", () =>
    request("PUT", "/api/viewer/demonstration", { json: { demonstration_id: id } }));
  if (status) viewer = status;
  else told = undefined; // say it again next time
}

export function installViewer() {
  register({ viewer: toggle });
  on("demo", tellDemo);
  on("token", loadViewer);
  let connected = false;
  on("socket", ({ live }) => {
    if (live && connected) { // the server is back, perhaps restarted: it forgot the open demonstration
      told = undefined;
      loadViewer();
    }
    connected = connected || live;
  });
  loadViewer();
}
