// The operator's page: wires the modules (each owns a panel and registers its actions), the
// keyboard shortcuts, the help overlay and the events WebSocket.
import { bindButtons, register, run } from "./actions.js";
import { installTokenDialog, onTokenChange } from "./auth.js";
import { installCamera } from "./camera.js";
import { installDemos } from "./demos.js";
import { $ } from "./dom.js";
import { connectEvents } from "./events.js";
import { installReplay } from "./replay.js";
import { installRobot, loadRobot } from "./robot.js";
import { installScene } from "./scene.js";
import { addTooltips, installShortcuts, renderHelp } from "./shortcuts.js";
import { installSteps } from "./steps.js";
import { emit, store } from "./store.js";
import { installTraining } from "./training.js";
import { installViewer } from "./viewer.js";

function toggleHelp() {
  $("#help").hidden = !$("#help").hidden;
}

// The sticky header's height, for what sticks under it (the record and replay bar).
function trackTopHeight() {
  const top = $("#top");
  const set = () => document.documentElement.style.setProperty("--top-height", `${top.offsetHeight}px`);
  new ResizeObserver(set).observe(top);
  set();
}

function start() {
  installTokenDialog();
  onTokenChange(() => emit("token")); // each panel reloads what it could not load
  register({ help: toggleHelp });
  installRobot();
  installSteps();
  installReplay();
  installTraining();
  installCamera();
  installScene();
  installDemos();
  installViewer();
  bindButtons();
  $("#help").addEventListener("click", (event) => {
    if (event.target === $("#help")) $("#help").hidden = true;
  });
  renderHelp($("#help-table tbody"));
  addTooltips();
  installShortcuts((action, ...args) => run(action, ...args)); // step actions then take the selected step
  connectEvents({
    onMessage: ({ type, data }) => emit(type, data),
    onStatus: (live, retryIn) => {
      store.socketLive = live;
      emit("socket", { live, retryIn });
    },
  });
  loadRobot();
  trackTopHeight();
  document.body.dataset.ready = "true";
}

start();
